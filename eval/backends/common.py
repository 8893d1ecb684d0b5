"""What both backends share: the wall-clock poll period and the lazily drawn specs."""

from __future__ import annotations

from collections.abc import Iterable

from eval.protocol import EpisodeSpec

__all__ = ["POLL", "Pending"]

POLL = 0.5  # [s] longest wait between checks of the wall-clock limits


class Pending:
    """The specs not handed out yet, drawn from an iterator one at a time (a protocol is never built whole)."""

    def __init__(self, specs: Iterable[EpisodeSpec]):
        self._specs = iter(specs)
        self._next = next(self._specs, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self) -> EpisodeSpec:
        spec, self._next = self._next, next(self._specs, None)
        if spec is None:
            raise IndexError("no spec left")
        return spec
