"""The OMPL baselines' settings: :class:`PathSettings`, :class:`OMPLPlannerSettings`, :class:`GlobalPlannerSettings`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ompl import geometric as og

from hybridnav.settings import (
    Rule,
    SettingError,
    boolean,
    check_names,
    checked_init,
    config,
    instance,
    integer,
    number,
    one_of,
    optional,
    setting,
    shown,
    validate,
)

__all__ = [
    "ALGORITHMS",
    "MULTITHREADED",
    "RENAMED",
    "GlobalPlannerSettings",
    "OMPLPlannerSettings",
    "PathSettings",
    "build_settings",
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


def _positive(default: float, unit: str, doc: str, inf: bool = False) -> float:
    """A setting that is a number > 0 (finite, unless ``inf``: ``math.inf`` turns it off)."""
    return setting(default, unit=unit, check=number(gt=0, inf=inf), doc=doc)


def _non_negative(default: float, unit: str, doc: str) -> float:
    """A setting that is a finite number >= 0."""
    return setting(default, unit=unit, check=number(ge=0), doc=doc)


# ---------------------------------------------------------------------------------------------- settings
@checked_init
@dataclass(frozen=True)
class PathSettings:
    """How :class:`OMPLPathPlanner` plans; every field is validated at construction."""

    planner: str = setting("rrtconnect", check=one_of(sorted(ALGORITHMS)), doc="the OMPL planner")
    time_limit: float = _positive(
        2.0,
        "s",
        "wall-clock limit of one solve, a safety net: ``max_iterations`` ends a solve of the single-threaded "
        "planners long before it on this machine (50,000 iterations of RRTConnect take about 0.3 s), so that "
        'their paths do not depend on the machine\'s speed or load. ``"prm"`` stops on it alone',
    )
    max_iterations: int | None = setting(
        50_000,
        check=optional(integer(ge=1)),
        doc="budget of one solve in planner iterations (calls of its termination check), which makes paths "
        "reproducible on any machine: RRTConnect stops at its first solution (at most 21,192 iterations over "
        "1,622 solves of station and indoor episodes), RRT*, informed RRT* and BIT* refine until the budget or "
        '``time_limit``. None: the time limit alone. ``"prm"`` iterates in a second thread and ignores it',
    )
    attempts: int = setting(
        3,
        check=integer(ge=1),
        doc="independent solves (seeds) per plan, the shortest path kept: sampling planners find paths of different "
        "homotopy (which door, which side of a pillar)",
    )
    simplify: bool = setting(
        True,
        check=boolean(),
        doc="shorten and smooth the path with OMPL's ``PathSimplifier`` (``simplifyMax``, which runs to "
        "convergence, not against a clock; where its B-spline smoothing leaves the free space, shortcuts only)",
    )
    margin: float = _non_negative(0.15, "m", "clearance kept over the robot radius")
    resolution: float = _positive(0.05, "m", "cell size of the clearance grid and step of the motion checks")
    snap_distance: float = _non_negative(
        0.5,
        "m",
        "a start or goal without the clearance is replaced by the nearest cell centre that has it, up to this far; "
        "farther: no path",
    )


@checked_init(rules=[Rule("slow_distance", "> stop_distance", lambda s: s.slow_distance > s.stop_distance)])
@dataclass(frozen=True)
class OMPLPlannerSettings:
    """Settings of :class:`OMPLPlanner` (path planning in ``path``); validated at construction."""

    path: PathSettings = setting(default_factory=PathSettings, check=config(PathSettings), doc="how paths are planned")
    waypoint_distance: float = _positive(
        0.6, "m", "pure pursuit steers to the path's point this far ahead (nearer where a corner hides it)"
    )
    turn_gain: float = _positive(2.0, "1/s", "turn rate per radian of heading error when turning on the spot")
    turn_in_place: float = _positive(1.0, "rad", "heading error beyond which the robot turns on the spot")
    replan_period: float = _positive(
        5.0, "s", "replan at least this often (``math.inf``: never just for the time)", inf=True
    )
    min_replan_interval: float = _positive(0.5, "s", "a blocked path is replanned at most this often")
    retry_period: float = _positive(1.0, "s", 'after "no path found", wait this long before trying again')
    subgoal_tolerance: float = _positive(
        0.5, "m", "replan when the subgoal moved farther than this from the path's end"
    )
    stray_distance: float = _positive(0.75, "m", "replan when the robot is farther than this from its path", inf=True)
    prediction_time: float = _non_negative(
        1.5, "s", "pedestrians are extrapolated at constant velocity up to this far ahead"
    )
    ped_margin: float = _non_negative(
        0.2, "m", "keep-out disc of a pedestrian for planning = its radius + robot radius + this"
    )
    obstacle_range: float = _positive(
        5.0, "m", "pedestrians farther than this from the robot are ignored when planning"
    )
    max_detour: float = setting(
        1.3,
        check=number(ge=1, inf=True),
        doc="a path around the pedestrians is taken if at most this many times as long as the path on the static "
        "map; otherwise the robot follows the latter and waits for them to pass",
    )
    check_distance: float = _positive(3.0, "m", "how far along the path ahead a blocking pedestrian triggers a replan")
    safety_margin: float = _non_negative(
        0.1, "m", 'a pedestrian "on the path" for the speed limit is within its radius + robot radius + this'
    )
    stop_distance: float = _positive(0.4, "m", "stop while a pedestrian is on the path closer than this ahead")
    slow_distance: float = _positive(
        1.2, "m", "slow down linearly while a pedestrian is on the path closer than this ahead"
    )
    wait_tolerance: float = _positive(0.05, "m", 'a subgoal this close to the robot means "wait": stop')


@checked_init
@dataclass(frozen=True)
class GlobalPlannerSettings:
    """Settings of :class:`OMPLGlobalPlanner` (path planning in ``path``); validated at construction."""

    path: PathSettings = setting(default_factory=PathSettings, check=config(PathSettings), doc="how paths are planned")
    waypoint_distance: float = _positive(
        1.75,
        "m",
        "the local planner's subgoal lies this far ahead along the path (nearer where a corner hides the point at "
        "the full distance)",
    )
    subgoal_tolerance: float = _positive(
        0.5, "m", "replan when the task's subgoal moved farther than this from the path's end"
    )
    stray_distance: float = _positive(1.0, "m", "replan when the robot is farther than this from its path", inf=True)
    replan_period: float = _positive(
        math.inf, "s", "replan at least this often (``math.inf``: never just for the time)", inf=True
    )
    retry_period: float = _positive(1.0, "s", 'after "no path found", wait this long before trying again')
    wait_tolerance: float = _positive(0.05, "m", 'a subgoal this close to the robot means "wait": passed on unchanged')


RENAMED = {"lookahead": "waypoint_distance"}
"""Old setting names and their new ones: ``lookahead`` names the agents' check (:mod:`hybridnav.agents.lookahead`)."""


def build_settings(owner: str, cls: type, settings: Any, overrides: dict[str, Any]) -> Any:
    """``settings`` (or the defaults of ``cls``) with ``overrides``; path fields may be given flat.

    An old name (:data:`RENAMED`) is refused with its new one.
    """
    for old, new in RENAMED.items():
        if old in overrides:
            raise SettingError(
                f"{owner} setting {old!r} was renamed {new!r} (the distance [m] along the path to its next "
                f"waypoint; {old!r} names the agents' check); give {new}={shown(overrides[old])}"
            )
    settings = validate(f"{owner}.settings", settings, optional(instance(cls)))
    if settings is None:
        settings = cls()
    own = {f.name for f in dataclasses.fields(cls)}
    path_names = {f.name for f in dataclasses.fields(PathSettings)}
    check_names(owner, sorted(overrides), own | path_names)
    mine = {k: v for k, v in overrides.items() if k in own}
    path = validate(f"{cls.__name__}.path", mine.pop("path", settings.path), config(PathSettings))
    flat = {k: v for k, v in overrides.items() if k in path_names and k not in own}
    return dataclasses.replace(settings, path=dataclasses.replace(path, **flat) if flat else path, **mine)


# ---------------------------------------------------------------------------------------------- paths
