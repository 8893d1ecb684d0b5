"""Planners that misbehave, for the benchmark runner's tests (importable by worker processes).

Name them ``"dummy_planners:Raises"`` etc.: pytest puts this folder on
``sys.path``, worker processes inherit it (``spawn`` passes ``sys.path``; the
tests hand it to subprocesses and Ray through ``PYTHONPATH``).
"""

from __future__ import annotations

import os
import time

from hybridnav.planners import Command, EpisodeInfo, Observation, ReferencePlanner


class Raises(ReferencePlanner):
    """Drives like the reference planner, then raises after a few steps."""

    def act(self, obs: Observation) -> Command:
        if obs.step >= 3:
            raise RuntimeError("dummy planner failure")
        return super().act(obs)


class Hangs(ReferencePlanner):
    """Never returns from ``act`` (the wall-clock limit must stop it)."""

    def act(self, obs: Observation) -> Command:
        while True:
            time.sleep(0.05)


class Dies(ReferencePlanner):
    """Ends its worker process at once, as a segfault would."""

    def reset(self, info: EpisodeInfo) -> None:
        os._exit(3)


class Slow(ReferencePlanner):
    """The reference planner, 5 ms slower per step (so that a test can kill a run in the middle)."""

    def act(self, obs: Observation) -> Command:
        time.sleep(0.005)
        return super().act(obs)


class NeedsWeights(ReferencePlanner):
    """A planner whose weights are not installed: cannot be made."""

    def __init__(self) -> None:
        raise FileNotFoundError("dummy planner: no weights installed")


class ReturnsNaN(ReferencePlanner):
    """Drives like the reference planner, then returns a NaN command after a few steps."""

    def act(self, obs: Observation) -> Command:
        if obs.step >= 3:
            return Command(float("nan"), 0.0)
        return super().act(obs)


class TellsAndHangs(Hangs):
    """Writes its process id to the file named by ``$HYBRIDNAV_TEST_PIDFILE`` at reset, then hangs in ``act``."""

    def reset(self, info: EpisodeInfo) -> None:
        super().reset(info)
        with open(os.environ["HYBRIDNAV_TEST_PIDFILE"], "w") as f:
            f.write(str(os.getpid()))


class Still(ReferencePlanner):
    """Stands still for the whole episode (a long episode for rendering tests)."""

    def act(self, obs: Observation) -> Command:
        return Command(0.0, 0.0)
