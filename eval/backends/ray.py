"""The ``ray`` backend: one Ray task per episode on a local instance or a cluster (see :mod:`eval.runner`)."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from eval.backends.common import POLL, Pending
from eval.protocol import EpisodeSpec
from eval.worker import HarnessError, Result, error_row, init_worker, limit_reason, register, run_spec

__all__ = ["run_ray"]


class _RayWorker:
    """One episode at a time in its own Ray worker process (an actor), warmed up before any clock runs."""

    def __init__(self, factories: dict[str, Callable[..., Any]]) -> None:
        import eval.metrics  # noqa: F401
        import hybridnav.episode  # noqa: F401

        init_worker()
        register(factories)

    def ready(self) -> bool:
        return True

    def run(self, spec: EpisodeSpec) -> tuple[dict[str, Any], bytes | None]:
        return run_spec(spec)


def run_ray(
    specs: Iterable[EpisodeSpec],
    count: int,
    workers: int,
    limit: float,
    address: str | None,
    factories: dict[str, Callable[..., Any]],
) -> Iterator[Result]:
    """Run the ``count`` ``specs`` on Ray actors, one episode per idle actor; yield each result as it arrives.

    Every actor registers ``factories`` first (the registered planners; Ray pickles them by value).

    The wall-clock limit runs from the moment an idle, warmed-up actor gets
    the episode, so a slow worker start (a replaced actor, a busy machine)
    never counts against an episode. An actor over the limit is killed and
    replaced, like a local worker.
    """
    if not count:
        return
    try:
        import ray
        from ray import exceptions as rx
    except ImportError as err:
        raise ValueError("backend='ray' needs ray (pip install 'hybridnav[eval]')") from err
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            # Like the spawned local workers, the Ray workers of a local instance see this process's sys.path.
            path = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env={"env_vars": {"PYTHONPATH": path}})
        else:
            ray.init(address=address)
    try:
        actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(_RayWorker)
        slots = max(1, min(count, int(ray.cluster_resources().get("CPU", workers))))

        def fresh() -> Any:
            actor = actor_class.remote(factories)
            ray.get(actor.ready.remote())
            return actor

        idle = [fresh() for _ in range(slots)]
        pending = Pending(specs)
        running: dict[Any, tuple[EpisodeSpec, float, Any]] = {}
        while pending or running:
            while pending and idle:
                spec, actor = pending.popleft(), idle.pop()
                running[actor.run.remote(spec)] = (spec, time.monotonic(), actor)
            now = time.monotonic()
            timeout = max(0.0, min([POLL, *(t + limit - now for _, t, _ in running.values())]))
            ready, _ = ray.wait(list(running), num_returns=1, timeout=timeout)
            for ref in ready:
                spec, t0, actor = running.pop(ref)
                try:
                    row, blob = ray.get(ref)
                except rx.RayActorError as err:
                    reason = f"worker process died during the episode ({type(err).__name__})"
                    yield spec, error_row(spec, reason, time.monotonic() - t0), None
                    idle.append(fresh())
                    continue
                except rx.RayTaskError as err:
                    raise HarnessError(f"the benchmark failed on episode {spec.key!r} in a Ray task:\n{err}") from None
                idle.append(actor)
                yield spec, row, blob
            now = time.monotonic()
            for ref, (spec, t0, actor) in list(running.items()):
                if now - t0 > limit:
                    ray.kill(actor, no_restart=True)
                    del running[ref]
                    yield spec, error_row(spec, limit_reason(limit), now - t0), None
                    idle.append(fresh())
    finally:
        if started_here:
            ray.shutdown()
