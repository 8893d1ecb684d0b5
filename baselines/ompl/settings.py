"""The OMPL baselines' settings: :class:`PathSettings`, :class:`OMPLPlannerSettings`, :class:`GlobalPlannerSettings`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ompl import geometric as og

from hybridnav.settings import check_names

__all__ = [
    "ALGORITHMS",
    "MULTITHREADED",
    "GlobalPlannerSettings",
    "OMPLPlannerSettings",
    "PathSettings",
    "build_settings",
    "check_positive",
    "invalid",
]

ALGORITHMS: dict[str, Any] = {
    "rrtconnect": og.RRTConnect,
    "rrtstar": og.RRTstar,
    "informed_rrtstar": og.InformedRRTstar,
    "prm": og.PRM,
    "bitstar": og.BITstar,
}
"""OMPL geometric planners by setting name."""

MULTITHREADED = frozenset({"prm"})  # planners that run a second thread: no Python termination callback


def invalid(owner: str, name: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"{owner} setting {name}={value!r} is invalid; allowed: {allowed}")


def check_positive(owner: str, obj: Any, names: tuple[str, ...], allow_inf: bool = False) -> None:
    """Check that the fields ``names`` of ``obj`` are numbers > 0 (finite unless ``allow_inf``)."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise invalid(owner, name, value, "a number > 0" + (" (math.inf allowed)" if allow_inf else ""))
        if not allow_inf and not math.isfinite(value):
            raise invalid(owner, name, value, "a finite number > 0")


# ---------------------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class PathSettings:
    """How :class:`OMPLPathPlanner` plans; every field is validated at construction.

    Attributes:
        planner: the OMPL planner, one of :data:`ALGORITHMS`.
        time_limit: wall-clock budget of one solve [s]. RRTConnect and PRM
            stop at their first solution; RRT*, informed RRT* and BIT* use
            all of it unless ``max_iterations`` stops them first.
        attempts: independent solves (seeds) per plan, the shortest path kept: sampling
            planners find paths of different homotopy (which door, which side of a pillar).
        max_iterations: stop after this many planner iterations (None: the
            time limit alone); makes the optimising planners reproducible.
            Not available for ``"prm"`` (it iterates in a second thread).
        simplify: shorten and smooth the path with OMPL's ``PathSimplifier``
            (``simplifyMax``, which runs to convergence, not against a clock; where
            its B-spline smoothing leaves the free space, shortcuts only).
        margin: clearance kept over the robot radius [m].
        resolution: cell size of the clearance grid and step of the motion
            checks [m].
        snap_distance: a start or goal without the clearance is replaced by
            the nearest cell centre that has it, up to this far [m];
            farther: no path.
    """

    planner: str = "rrtconnect"
    time_limit: float = 0.2  # [s]
    max_iterations: int | None = None
    attempts: int = 3
    simplify: bool = True
    margin: float = 0.15  # [m]
    resolution: float = 0.05  # [m]
    snap_distance: float = 0.5  # [m]

    def __post_init__(self) -> None:
        owner = "PathSettings"
        if self.planner not in ALGORITHMS:
            raise invalid(owner, "planner", self.planner, f"one of {sorted(ALGORITHMS)}")
        check_positive(owner, self, ("time_limit", "resolution"))
        if self.max_iterations is not None:
            if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, (int, np.integer)):
                raise invalid(owner, "max_iterations", self.max_iterations, "None or an integer >= 1")
            if self.max_iterations < 1:
                raise invalid(owner, "max_iterations", self.max_iterations, "None or an integer >= 1")
            if self.planner in MULTITHREADED:
                raise invalid(
                    owner, "max_iterations", self.max_iterations, f"None for planner={self.planner!r} (multithreaded)"
                )
        if isinstance(self.attempts, bool) or not isinstance(self.attempts, (int, np.integer)) or self.attempts < 1:
            raise invalid(owner, "attempts", self.attempts, "an integer >= 1")
        if not isinstance(self.simplify, bool):
            raise invalid(owner, "simplify", self.simplify, "True or False")
        for name in ("margin", "snap_distance"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise invalid(owner, name, value, "a finite distance >= 0 m")


@dataclass(frozen=True)
class OMPLPlannerSettings:
    """Settings of :class:`OMPLPlanner` (path planning in ``path``); validated at construction.

    Attributes:
        path: how paths are planned.
        lookahead: pure-pursuit lookahead distance along the path [m].
        turn_gain: turn rate per radian of heading error when turning on the spot [1/s].
        turn_in_place: heading error beyond which the robot turns on the spot [rad].
        replan_period: replan at least this often [s] (``math.inf``: never just for the time).
        min_replan_interval: a blocked path is replanned at most this often [s].
        retry_period: after "no path found", wait this long before trying again [s].
        subgoal_tolerance: replan when the subgoal moved farther than this from the path's end [m].
        stray_distance: replan when the robot is farther than this from its path [m].
        prediction_time: pedestrians are extrapolated at constant velocity up to this far ahead [s].
        ped_margin: keep-out disc of a pedestrian for planning = its radius + robot radius + this [m].
        obstacle_range: pedestrians farther than this from the robot are ignored when planning [m].
        max_detour: a path around the pedestrians is taken if at most this many times as long as the
            path on the static map; otherwise the robot follows the latter and waits for them to pass.
        check_distance: how far along the path ahead a blocking pedestrian triggers a replan [m].
        safety_margin: a pedestrian "on the path" for the speed limit is within its radius + robot radius + this [m].
        stop_distance: stop while a pedestrian is on the path closer than this ahead [m].
        slow_distance: slow down linearly while a pedestrian is on the path closer than this ahead [m].
        wait_tolerance: a subgoal this close to the robot means "wait": stop [m].
    """

    path: PathSettings = field(default_factory=PathSettings)
    lookahead: float = 0.6  # [m]
    turn_gain: float = 2.0  # [1/s]
    turn_in_place: float = 1.0  # [rad]
    replan_period: float = 5.0  # [s]
    min_replan_interval: float = 0.5  # [s]
    retry_period: float = 1.0  # [s]
    subgoal_tolerance: float = 0.5  # [m]
    stray_distance: float = 0.75  # [m]
    prediction_time: float = 1.5  # [s]
    ped_margin: float = 0.2  # [m]
    obstacle_range: float = 5.0  # [m]
    max_detour: float = 1.3  # [-]
    check_distance: float = 3.0  # [m]
    safety_margin: float = 0.1  # [m]
    stop_distance: float = 0.4  # [m]
    slow_distance: float = 1.2  # [m]
    wait_tolerance: float = 0.05  # [m]

    def __post_init__(self) -> None:
        owner = "OMPLPlannerSettings"
        if not isinstance(self.path, PathSettings):
            raise invalid(owner, "path", self.path, "a PathSettings")
        check_positive(owner, self, ("lookahead", "turn_gain", "turn_in_place", "obstacle_range", "check_distance"))
        check_positive(owner, self, ("min_replan_interval", "retry_period", "subgoal_tolerance", "wait_tolerance"))
        check_positive(owner, self, ("replan_period", "stray_distance", "max_detour"), allow_inf=True)
        check_positive(owner, self, ("stop_distance", "slow_distance"))
        if not self.max_detour >= 1:
            raise invalid(owner, "max_detour", self.max_detour, "a ratio >= 1")
        for name in ("prediction_time", "ped_margin", "safety_margin"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise invalid(owner, name, value, "a finite number >= 0")
        if not self.slow_distance > self.stop_distance:
            raise invalid(owner, "slow_distance", self.slow_distance, f"> stop_distance={self.stop_distance} m")


@dataclass(frozen=True)
class GlobalPlannerSettings:
    """Settings of :class:`OMPLGlobalPlanner` (path planning in ``path``); validated at construction.

    Attributes:
        path: how paths are planned.
        lookahead: the local planner's subgoal lies this far ahead along the path [m] (nearer where a
            corner hides the point at the full distance).
        subgoal_tolerance: replan when the task's subgoal moved farther than this from the path's end [m].
        stray_distance: replan when the robot is farther than this from its path [m].
        replan_period: replan at least this often [s] (``math.inf``: never just for the time).
        retry_period: after "no path found", wait this long before trying again [s].
        wait_tolerance: a subgoal this close to the robot means "wait": passed on unchanged [m].
    """

    path: PathSettings = field(default_factory=PathSettings)
    lookahead: float = 1.75  # [m]
    subgoal_tolerance: float = 0.5  # [m]
    stray_distance: float = 1.0  # [m]
    replan_period: float = math.inf  # [s]
    retry_period: float = 1.0  # [s]
    wait_tolerance: float = 0.05  # [m]

    def __post_init__(self) -> None:
        owner = "GlobalPlannerSettings"
        if not isinstance(self.path, PathSettings):
            raise invalid(owner, "path", self.path, "a PathSettings")
        check_positive(owner, self, ("lookahead", "subgoal_tolerance", "retry_period", "wait_tolerance"))
        check_positive(owner, self, ("stray_distance", "replan_period"), allow_inf=True)


def build_settings(owner: str, cls: type, settings: Any, overrides: dict[str, Any]) -> Any:
    """``settings`` (or the defaults of ``cls``) with ``overrides``; path fields may be given flat."""
    if settings is None:
        settings = cls()
    elif not isinstance(settings, cls):
        raise ValueError(f"{owner} setting settings={settings!r} is invalid; allowed: a {cls.__name__} or None")
    own = {f.name for f in dataclasses.fields(cls)}
    path_names = {f.name for f in dataclasses.fields(PathSettings)}
    check_names(owner, sorted(overrides), own | path_names)
    mine = {k: v for k, v in overrides.items() if k in own}
    path = mine.pop("path", settings.path)
    if not isinstance(path, PathSettings):
        raise invalid(cls.__name__, "path", path, "a PathSettings")
    flat = {k: v for k, v in overrides.items() if k in path_names and k not in own}
    return dataclasses.replace(settings, path=dataclasses.replace(path, **flat) if flat else path, **mine)


# ---------------------------------------------------------------------------------------------- paths
