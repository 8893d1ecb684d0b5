"""OMPL baselines: a global path on the static map, the ``ompl`` planner and the ``ompl+<local>`` hybrid.

Three pieces, from the bottom up:

* :class:`~hybridnav.sim.clearance.ClearanceGrid` (in the world package, shared with
  the crowd's routing) — the distance from every cell of a grid over the map to
  its nearest solid, looked up by the validity checks.
* :class:`OMPLPathPlanner` — collision-free 2D paths ``(K, 2)`` on the
  static map with OMPL (a ``RealVectorStateSpace(2)``: a round robot needs no
  heading to plan), robot radius + margin as the clearance, optional
  keep-out discs (pedestrians) on top, configurable planner (RRTConnect,
  RRT*, informed RRT*, PRM, BIT*), a time budget, path simplification and
  seeded, reproducible sampling. ``None`` when there is no path.
* :class:`OMPLPlanner` (``make_planner("ompl")``) — plans from the robot to
  the task's subgoal, replans when pedestrians (inflated discs at their
  predicted positions) block the path, when the subgoal moves, when the robot
  strays or periodically, and follows the path with pure pursuit, slowing
  and stopping for a pedestrian on the path ahead.
  :class:`OMPLGlobalPlanner` (``make_planner("ompl+<local>")``, e.g.
  ``"ompl+mpc"``) — the hybrid stack: an OMPL path on the static map whose
  next waypoint becomes the subgoal handed to any local planner.

Reproducibility: OMPL draws from one process-wide seed generator. Every
:meth:`OMPLPathPlanner.plan` reseeds it from ``(seed, call number)`` and
builds its planner objects afresh, so that a planner's paths depend on its
seed and its own history only. RRTConnect stops at its first solution and
the simplifier runs to convergence (``simplifyMax``), so ``"rrtconnect"``
(the default) is reproducible; the asymptotically optimal planners are when
``max_iterations`` stops them before ``time_limit`` does. ``"prm"`` grows its
roadmap in a second thread and is not reproducible. Planning from several
threads at once is not supported (the seed generator is shared).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from hybridnav.interface import Command, EpisodeInfo, Observation, Planner
from hybridnav.settings import check_names
from hybridnav.sim.clearance import ClearanceGrid, label_components, segment_in_mask
from hybridnav.sim.maps import Map
from hybridnav.sim.robot import RobotConfig, wrap_angle

__all__ = [
    "ALGORITHMS",
    "GlobalPlannerSettings",
    "OMPLGlobalPlanner",
    "OMPLPathPlanner",
    "OMPLPlanner",
    "OMPLPlannerSettings",
    "PathSettings",
]

ALGORITHMS: dict[str, Any] = {
    "rrtconnect": og.RRTConnect,
    "rrtstar": og.RRTstar,
    "informed_rrtstar": og.InformedRRTstar,
    "prm": og.PRM,
    "bitstar": og.BITstar,
}
"""OMPL geometric planners by setting name."""

_MULTITHREADED = frozenset({"prm"})  # planners that run a second thread: no Python termination callback


def _invalid(owner: str, name: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"{owner} setting {name}={value!r} is invalid; allowed: {allowed}")


def _positive(owner: str, obj: Any, names: tuple[str, ...], allow_inf: bool = False) -> None:
    """Check that the fields ``names`` of ``obj`` are numbers > 0 (finite unless ``allow_inf``)."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise _invalid(owner, name, value, "a number > 0" + (" (math.inf allowed)" if allow_inf else ""))
        if not allow_inf and not math.isfinite(value):
            raise _invalid(owner, name, value, "a finite number > 0")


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
            raise _invalid(owner, "planner", self.planner, f"one of {sorted(ALGORITHMS)}")
        _positive(owner, self, ("time_limit", "resolution"))
        if self.max_iterations is not None:
            if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, (int, np.integer)):
                raise _invalid(owner, "max_iterations", self.max_iterations, "None or an integer >= 1")
            if self.max_iterations < 1:
                raise _invalid(owner, "max_iterations", self.max_iterations, "None or an integer >= 1")
            if self.planner in _MULTITHREADED:
                raise _invalid(
                    owner, "max_iterations", self.max_iterations, f"None for planner={self.planner!r} (multithreaded)"
                )
        if isinstance(self.attempts, bool) or not isinstance(self.attempts, (int, np.integer)) or self.attempts < 1:
            raise _invalid(owner, "attempts", self.attempts, "an integer >= 1")
        if not isinstance(self.simplify, bool):
            raise _invalid(owner, "simplify", self.simplify, "True or False")
        for name in ("margin", "snap_distance"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise _invalid(owner, name, value, "a finite distance >= 0 m")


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
            raise _invalid(owner, "path", self.path, "a PathSettings")
        _positive(owner, self, ("lookahead", "turn_gain", "turn_in_place", "obstacle_range", "check_distance"))
        _positive(owner, self, ("min_replan_interval", "retry_period", "subgoal_tolerance", "wait_tolerance"))
        _positive(owner, self, ("replan_period", "stray_distance", "max_detour"), allow_inf=True)
        _positive(owner, self, ("stop_distance", "slow_distance"))
        if not self.max_detour >= 1:
            raise _invalid(owner, "max_detour", self.max_detour, "a ratio >= 1")
        for name in ("prediction_time", "ped_margin", "safety_margin"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise _invalid(owner, name, value, "a finite number >= 0")
        if not self.slow_distance > self.stop_distance:
            raise _invalid(owner, "slow_distance", self.slow_distance, f"> stop_distance={self.stop_distance} m")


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
            raise _invalid(owner, "path", self.path, "a PathSettings")
        _positive(owner, self, ("lookahead", "subgoal_tolerance", "retry_period", "wait_tolerance"))
        _positive(owner, self, ("stray_distance", "replan_period"), allow_inf=True)


def _build_settings(owner: str, cls: type, settings: Any, overrides: dict[str, Any]) -> Any:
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
        raise _invalid(cls.__name__, "path", path, "a PathSettings")
    flat = {k: v for k, v in overrides.items() if k in path_names and k not in own}
    return dataclasses.replace(settings, path=dataclasses.replace(path, **flat) if flat else path, **mine)


# ---------------------------------------------------------------------------------------------- paths
class _MaskMotionValidator(ob.MotionValidator):
    """OMPL motion check: one compiled call per motion instead of a Python callback per intermediate state."""

    def __init__(self, si: Any, grid: ClearanceGrid, mask: np.ndarray, step: float):
        super().__init__(si)
        self._args = (mask, grid.origin[0], grid.origin[1], 1.0 / grid.resolution)
        self._step = step

    def checkMotion(self, s1: Any, s2: Any, *last_valid: Any) -> bool:  # OMPL names it
        if last_valid:
            return False  # the (s1, s2, lastValid) form: none of ALGORITHMS uses it; refuse conservatively
        return segment_in_mask(*self._args, s1[0], s1[1], s2[0], s2[1], self._step, 0.0)


@contextlib.contextmanager
def _log_level(level: Any) -> Iterator[None]:
    """OMPL's log level set to ``level`` (if that is quieter) for a ``with`` block."""
    before = ou.getLogLevel()
    if level.value > before.value:
        ou.setLogLevel(level)
    try:
        yield
    finally:
        ou.setLogLevel(before)


def _seed_ompl(seed: int) -> None:
    """Reseed OMPL's process-wide seed generator (the RNGs of planner objects made afterwards)."""
    # OMPL logs an error when reseeding after its first draw; the new seed is used all the same.
    with _log_level(ou.LogLevel.LOG_NONE):
        ou.RNG.setSeed(seed)


class OMPLPathPlanner:
    """Collision-free 2D paths on a static map with OMPL.

    The robot centre plans in a ``RealVectorStateSpace(2)`` over the map's
    bounds; a state is valid where every point of its grid cell keeps
    ``robot_radius + settings.margin`` from every solid (a lookup in a
    :class:`ClearanceGrid` mask), and motions are checked every
    ``settings.resolution``. Before OMPL runs, the start and goal are
    snapped to free cells (``snap_distance``), a goal in another connected
    region of the free space gives ``None`` at once, and a straight line of
    free cells is returned without sampling.

    Args:
        the_map: the static map.
        robot_radius: [m].
        settings: how to plan.
        seed: seed of the sampling; plan ``k`` of this object uses ``(seed, k)``.
    """

    def __init__(self, the_map: Map, robot_radius: float, settings: PathSettings | None = None, seed: int = 0):
        if not robot_radius > 0:
            raise ValueError(f"OMPLPathPlanner: robot_radius must be > 0 m, got {robot_radius}")
        self.map = the_map
        self.settings = settings or PathSettings()
        self.clearance = float(robot_radius) + self.settings.margin  # [m]
        res = self.settings.resolution
        self.grid = ClearanceGrid.from_map(the_map, res, self.clearance + 2.0 * res)
        self.mask = self.grid.free_mask(self.clearance)  # (ny, nx) cells the robot centre may occupy
        self._labels = label_components(self.mask)
        self.seed = int(seed)
        self.calls = 0
        self.times: list[float] = []  # [s] wall-clock time of each plan()
        self.last_status = ""  # why the last plan() ended as it did
        if ou.getLogLevel().value < ou.LogLevel.LOG_WARN.value:
            ou.setLogLevel(ou.LogLevel.LOG_WARN)  # OMPL logs every solve at its default level

    def plan(self, start: np.ndarray, goal: np.ndarray, discs: np.ndarray | None = None) -> np.ndarray | None:
        """A path ``(K, 2)`` [m] from ``start`` towards ``goal``, or ``None`` when there is none.

        ``discs`` ``(M, 3)`` are extra keep-out discs ``(x, y, r)`` for the
        robot *centre* (e.g. a pedestrian's radius + the robot's + a margin);
        discs that cover the start or the goal are left out (the robot is
        already there, or wants to get there). The path begins at ``start``
        and ends at ``goal`` or, where the goal lacks the clearance, at the
        nearest cell centre that has it (``snap_distance``).
        """
        t0 = time.perf_counter()
        try:
            return self._plan(np.asarray(start, dtype=float)[:2], np.asarray(goal, dtype=float)[:2], discs)
        finally:
            self.calls += 1
            self.times.append(time.perf_counter() - t0)

    def _plan(self, start: np.ndarray, goal: np.ndarray, discs: np.ndarray | None) -> np.ndarray | None:
        grid, mask, labels = self.grid, self.mask, self._labels
        if discs is not None and len(discs):
            d = np.asarray(discs, dtype=float).reshape(-1, 3)
            reach = d[:, 2] + 2.0 * grid.half_diagonal  # a disc that reaches the start's or goal's cell
            keep = (np.hypot(*(d[:, :2] - start).T) >= reach) & (np.hypot(*(d[:, :2] - goal).T) >= reach)
            if keep.any():
                mask = grid.stamp_discs(mask, d[keep])
                labels = label_components(mask)
        s = self._snap(start, mask, labels, None)
        if s is None:
            self.last_status = "start has no free cell within snap_distance"
            return None
        g = self._snap(goal, mask, labels, int(labels[tuple(c[0] for c in grid.cells(s))]))
        if g is None:
            self.last_status = "goal unreachable: no free cell connected to the start within snap_distance"
            return None
        head = [start] if np.hypot(*(s - start)) > 1e-9 else []
        if grid.line_free(mask, s, g):
            self.last_status = "straight line"
            return np.array([*head, s, g])
        path = None
        for attempt in range(self.settings.attempts):
            found = self._solve(s, g, mask, attempt)
            if found is None:
                break  # the free space is connected (checked above): more attempts would fail alike
            if path is None or _length(found) < _length(path):
                path = found
        if path is None:
            return None
        return np.vstack([np.array(head).reshape(-1, 2), path])

    def _snap(self, p: np.ndarray, mask: np.ndarray, labels: np.ndarray, label: int | None) -> np.ndarray | None:
        """``p`` if its cell is free (and in region ``label``), else the nearest such cell centre within reach."""
        grid = self.grid
        i, j = (int(c[0]) for c in grid.cells(p))
        inside = self.map.bounds[0] <= p[0] <= self.map.bounds[2] and self.map.bounds[1] <= p[1] <= self.map.bounds[3]
        if inside and mask[i, j] and (label is None or labels[i, j] == label):
            return p.copy()
        n = math.ceil(self.settings.snap_distance / grid.resolution) + 1
        ny, nx = grid.shape
        i0, i1, j0, j1 = max(0, i - n), min(ny, i + n + 1), max(0, j - n), min(nx, j + n + 1)
        ok = mask[i0:i1, j0:j1] if label is None else (labels[i0:i1, j0:j1] == label) & mask[i0:i1, j0:j1]
        ii, jj = np.nonzero(ok)
        if len(ii) == 0:
            return None
        c = grid.centres(ii + i0, jj + j0)
        d = np.hypot(*(c - p).T)
        k = int(np.argmin(d))
        return c[k] if d[k] <= self.settings.snap_distance else None

    def _solve(self, start: np.ndarray, goal: np.ndarray, mask: np.ndarray, attempt: int) -> np.ndarray | None:
        st = self.settings
        seed = np.random.SeedSequence([self.seed, self.calls, attempt]).generate_state(1)[0]
        _seed_ompl(int(seed) % (2**31 - 2) + 1)  # OMPL: seed 0 means "pick one"
        xmin, ymin, xmax, ymax = self.map.bounds
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, xmin)
        bounds.setLow(1, ymin)
        bounds.setHigh(0, xmax)
        bounds.setHigh(1, ymax)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        cells = mask.tobytes()  # one byte per cell: indexing bytes is the cheapest lookup from Python
        ny, nx = mask.shape
        (x0, y0), inv = self.grid.origin, 1.0 / self.grid.resolution
        xm, ym = nx - 1, ny - 1

        def valid(state: Any) -> bool:
            j = int((state[0] - x0) * inv)
            i = int((state[1] - y0) * inv)
            return cells[(i if i < ym else ym) * nx + (j if j < xm else xm)] != 0

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(st.resolution / space.getMaximumExtent())
        motions = _MaskMotionValidator(si, self.grid, mask, st.resolution)
        si.setMotionValidator(motions)
        ss.setPlanner(ALGORITHMS[st.planner](si))
        a, b = space.allocState(), space.allocState()
        a[0], a[1] = float(start[0]), float(start[1])
        b[0], b[1] = float(goal[0]), float(goal[1])
        ss.setStartAndGoalStates(a, b)
        ptc = ob.timedPlannerTerminationCondition(st.time_limit)
        if st.max_iterations is not None:
            count = [0]

            def enough() -> bool:
                count[0] += 1
                return count[0] > st.max_iterations

            ptc = ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(enough))
        status = ss.solve(ptc)
        self.last_status = str(status)
        if not ss.haveExactSolutionPath():
            return None
        # getSolutionPath() is a reference into the problem definition: copy it before anything else.
        path = og.PathGeometric(ss.getSolutionPath())
        if not st.simplify:
            return _states(path)
        # simplifyMax runs to convergence (no clock: reproducible); its final B-spline smoothing
        # may cut into the margin ("may slightly touch ..."): then only the shortcuts are kept.
        smooth = og.PathGeometric(path)
        with _log_level(ou.LogLevel.LOG_ERROR):
            og.PathSimplifier(si).simplifyMax(smooth)
        if smooth.check():
            return _states(smooth)
        simplifier = og.PathSimplifier(si)
        simplifier.reduceVertices(path)
        simplifier.collapseCloseVertices(path)
        for _ in range(5):
            if not simplifier.partialShortcutPath(path):
                break
        return _states(path)


def _length(points: np.ndarray) -> float:
    """Length [m] of a polyline ``(K, 2)``."""
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T)))


def _states(path: Any) -> np.ndarray:
    """The states of an OMPL ``PathGeometric`` in ``RealVectorStateSpace(2)`` as ``(K, 2)`` [m]."""
    return np.array([(s[0], s[1]) for s in path.getStates()], dtype=float).reshape(-1, 2)


class _Polyline:
    """A path ``(K, 2)`` with arc lengths: closest points and points at a distance along it."""

    def __init__(self, points: np.ndarray):
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        seg = np.diff(self.points, axis=0)
        self._seg = seg
        self._len2 = np.einsum("ij,ij->i", seg, seg)
        self.s = np.concatenate([[0.0], np.cumsum(np.sqrt(self._len2))])  # [m] arc length at each vertex
        self.length = float(self.s[-1])

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]

    def project(self, p: np.ndarray, s_lo: float = 0.0, s_hi: float = math.inf) -> tuple[float, float]:
        """Arc length and distance [m] of the point of the path nearest to ``p`` with arc length in [s_lo, s_hi]."""
        if len(self._seg) == 0:
            return 0.0, float(np.hypot(*(p - self.points[0])))
        u = np.einsum("ij,ij->i", p - self.points[:-1], self._seg) / np.where(self._len2 > 0, self._len2, 1.0)
        u = np.clip(u, 0.0, 1.0)
        s = self.s[:-1] + u * np.sqrt(self._len2)
        s = np.clip(s, s_lo, max(s_lo, s_hi))
        # Points at the clipped arc lengths, and their distances to p.
        q = np.column_stack([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])])
        d = np.hypot(*(q - p).T)
        k = int(np.argmin(d))
        return float(s[k]), float(d[k])

    def at(self, s: np.ndarray | float) -> np.ndarray:
        """Points [m] at arc lengths ``s`` (clamped to the path)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return np.stack([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])], axis=-1)


class _Route:
    """The path a planner follows, its goal and the robot's progress along it."""

    def __init__(self, points: np.ndarray, goal: np.ndarray, time: float):
        self.line = _Polyline(points)
        self.goal = np.asarray(goal, dtype=float).copy()  # [m] the subgoal it was planned for
        self.time = time  # [s] when it was planned
        self.s = 0.0  # [m] the robot's progress

    def update(self, p: np.ndarray) -> float:
        """Advance the progress to the robot at ``p``; returns the robot's distance from the path [m]."""
        self.s, dist = self.line.project(p, self.s - 0.5, self.s + 2.5)
        return dist

    @property
    def remaining(self) -> float:
        """Path length still ahead of the robot [m]."""
        return self.line.length - self.s

    def target(self, grid: ClearanceGrid, mask: np.ndarray, p: np.ndarray, lookahead: float, skip: float) -> np.ndarray:
        """The farthest path point up to ``lookahead`` [m] ahead that ``p`` sees along ``mask`` cells.

        The first ``skip`` [m] of the sight line is not checked (the robot may be inside the margin).
        """
        line = self.line
        for ahead in np.linspace(lookahead, 0.25 * lookahead, 4):
            q = line.at(self.s + ahead)
            if grid.line_free(mask, p, q, skip=skip):
                return q
        return line.at(self.s + 0.25 * lookahead)


def _keeps(route: _Route | None, path: np.ndarray, reason: str) -> bool:
    """Whether a periodic replan should keep following ``route`` rather than the new ``path``."""
    return reason == "periodic" and route is not None and _length(path) >= route.remaining - 0.05


# ---------------------------------------------------------------------------------------------- ompl
def _replan_reason(route, time: float, retry_at: float, pos: np.ndarray, sub: np.ndarray, cfg) -> str | None:
    """Why a route must be planned again now (``None``: keep it); ``route.update`` runs only when reached."""
    if route is None:
        return "first" if time >= retry_at else None
    if np.hypot(*(sub - route.goal)) > cfg.subgoal_tolerance:
        return "subgoal_moved"
    if time - route.time >= cfg.replan_period:
        return "periodic"
    if route.update(pos) > cfg.stray_distance:
        return "strayed"
    return None


class OMPLPlanner:
    """The ``ompl`` baseline: an OMPL path to the subgoal, replanned around pedestrians, followed by pure pursuit.

    Each step: stop if the subgoal is the robot's own position (the task
    says wait); replan when there is no path yet (after ``retry_period``
    once planning failed), when the subgoal moved more than
    ``subgoal_tolerance`` from the path's end, every ``replan_period``, when
    the robot strayed from the path, or when a pedestrian disc (radius +
    robot radius + ``ped_margin``, at its position now and extrapolated up to
    ``prediction_time``) lies on the next ``check_distance`` of the path.
    A new path keeps clear of those discs where that makes it at most
    ``max_detour`` times as long as the path on the static map; otherwise
    the static path is followed and the speed limit waits for the
    pedestrians. A periodic replan keeps the current path unless the new one
    is shorter. Driving: pure pursuit to the farthest visible path point
    within ``lookahead``, turning on the spot beyond ``turn_in_place``, at
    full speed unless a pedestrian is on the path within ``slow_distance``
    (stop within ``stop_distance``). No path → zero command.

    :attr:`stats` counts, since the last ``reset``, the plans and why they
    were made, ``no_path`` failures, ``static_fallback`` (pedestrians not
    avoided by the path) and ``stops`` (steps stopped for a pedestrian);
    ``paths.times`` holds the time of every plan [s].

    ``OMPLPlanner(**settings)`` takes the fields of
    :class:`OMPLPlannerSettings` and of :class:`PathSettings` by name, or a
    ready ``settings=OMPLPlannerSettings(...)``.
    """

    def __init__(self, settings: OMPLPlannerSettings | None = None, **overrides: Any):
        self.settings: OMPLPlannerSettings = _build_settings("OMPLPlanner", OMPLPlannerSettings, settings, overrides)
        self.paths: OMPLPathPlanner | None = None
        self.stats: dict[str, int] = {}
        self._limits = RobotConfig()
        self._route: _Route | None = None
        self._retry_at = 0.0
        self._last_plan = -math.inf
        self._drive_mask: np.ndarray | None = None

    def reset(self, info: EpisodeInfo) -> None:
        self._limits = info.robot
        self.paths = OMPLPathPlanner(info.map, info.robot.radius, self.settings.path, seed=info.seed)
        # Lookahead points need a line of sight with half the margin (the robot itself may sit in the margin).
        self._drive_mask = self.paths.grid.free_mask(info.robot.radius + 0.5 * self.settings.path.margin)
        self.stats = dict.fromkeys(
            ("plans", "no_path", "blocked", "subgoal_moved", "strayed", "periodic", "static_fallback", "stops"), 0
        )
        self._route = None
        self._retry_at = 0.0
        self._last_plan = -math.inf

    def act(self, obs: Observation) -> Command:
        if self.paths is None:
            raise RuntimeError("OMPLPlanner.act called before reset(info)")
        cfg = self.settings
        pos, theta = np.asarray(obs.robot_pose[:2], dtype=float), float(obs.robot_pose[2])
        sub = np.asarray(obs.subgoal, dtype=float)
        if np.hypot(*(sub - pos)) < cfg.wait_tolerance:
            return Command(0.0, 0.0)
        plan_discs, hard_discs = self._discs(obs, pos)
        route = self._route
        reason = _replan_reason(route, obs.time, self._retry_at, pos, sub, cfg)
        if (
            reason is None
            and obs.time - self._last_plan >= cfg.min_replan_interval
            and self._blocked(route, plan_discs)
        ):
            reason = "blocked"
        if reason is not None:
            self._replan(obs.time, pos, sub, plan_discs, reason)
        route = self._route
        if route is None:
            return Command(0.0, 0.0)
        route.update(pos)
        return self._pursue(route, pos, theta, hard_discs)

    # -------------------------------------------------------------------------------- internals
    def _discs(self, obs: Observation, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keep-out discs for the robot centre: for planning (predicted) and for the speed limit (now)."""
        cfg, h = self.settings, obs.humans
        r_robot = obs.robot_radius
        if len(h) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        near = np.hypot(*(h.pos - pos).T) <= cfg.obstacle_range
        p, v, r = h.pos[near], h.vel[near], h.radius[near]
        taus = np.linspace(0.0, cfg.prediction_time, 3) if cfg.prediction_time > 0 else np.zeros(1)
        centres = (p[None, :, :] + taus[:, None, None] * v[None, :, :]).reshape(-1, 2)
        plan = np.column_stack([centres, np.tile(r + r_robot + cfg.ped_margin, len(taus))])
        # The speed limit looks at where pedestrians are and will be in half a second.
        soon = np.vstack([h.pos, h.pos + 0.5 * h.vel])
        hard = np.column_stack([soon, np.tile(h.radius + r_robot + cfg.safety_margin, 2)])
        return plan, hard

    def _blocked(self, route: _Route, discs: np.ndarray) -> bool:
        if len(discs) == 0:
            return False
        ahead = route.line.at(route.s + np.arange(0.1, self.settings.check_distance, 0.1))
        if len(ahead) == 0:
            return False
        d = np.hypot(ahead[:, None, 0] - discs[None, :, 0], ahead[:, None, 1] - discs[None, :, 1])
        return bool(np.any(d < discs[None, :, 2]))

    def _replan(self, t: float, pos: np.ndarray, sub: np.ndarray, discs: np.ndarray, reason: str) -> None:
        assert self.paths is not None
        self.stats["plans"] += 1
        if reason != "first":
            self.stats[reason] += 1
        self._last_plan = t
        path = self.paths.plan(pos, sub)
        if path is not None and len(discs):
            # Around the pedestrians where that is not a long detour; else wait for them on the static path.
            around = self.paths.plan(pos, sub, discs)
            if around is not None and _length(around) <= self.settings.max_detour * _length(path):
                path = around
            else:
                self.stats["static_fallback"] += 1
        if path is None:
            self.stats["no_path"] += 1
            self._route = None
            self._retry_at = t + self.settings.retry_period
        elif _keeps(self._route, path, reason):
            assert self._route is not None
            self._route.time = t
        else:
            self._route = _Route(path, sub, t)

    def _pursue(self, route: _Route, pos: np.ndarray, theta: float, discs: np.ndarray) -> Command:
        cfg, lim = self.settings, self._limits
        assert self.paths is not None and self._drive_mask is not None
        target = route.target(self.paths.grid, self._drive_mask, pos, cfg.lookahead, 2.0 * cfg.path.resolution)
        dx, dy = target - pos
        dist = math.hypot(dx, dy)
        if dist < 1e-6:
            return Command(0.0, 0.0)
        alpha = float(wrap_angle(math.atan2(dy, dx) - theta))
        if abs(alpha) > cfg.turn_in_place:
            return Command(0.0, math.copysign(min(lim.w_max, cfg.turn_gain * abs(alpha)), alpha))
        v = lim.v_max * self._speed_factor(route, discs)
        if v <= 0:
            self.stats["stops"] += 1
            return Command(0.0, float(np.clip(cfg.turn_gain * alpha, -lim.w_max, lim.w_max)))
        kappa = 2.0 * math.sin(alpha) / dist  # [1/m] pure pursuit: the arc through the target
        w = v * kappa
        if abs(w) > lim.w_max:
            w = math.copysign(lim.w_max, w)
            v = lim.w_max / abs(kappa)
        return Command(v, w)

    def _speed_factor(self, route: _Route, discs: np.ndarray) -> float:
        """1 on a clear path; down to 0 as a pedestrian on the path ahead gets within stop_distance."""
        cfg = self.settings
        if len(discs) == 0:
            return 1.0
        steps = np.arange(0.1, cfg.slow_distance + 1e-9, 0.05)
        ahead = route.line.at(route.s + steps)
        # Past the path's end the robot has arrived: only the path up to it counts.
        steps = np.minimum(steps, route.line.length - route.s)
        d = np.hypot(ahead[:, None, 0] - discs[None, :, 0], ahead[:, None, 1] - discs[None, :, 1])
        hit = np.any(d < discs[None, :, 2], axis=1)
        if not hit.any():
            return 1.0
        first = float(steps[int(np.argmax(hit))])
        return float(np.clip((first - cfg.stop_distance) / (cfg.slow_distance - cfg.stop_distance), 0.0, 1.0))


# ---------------------------------------------------------------------------------------------- ompl+<local>
class OMPLGlobalPlanner:
    """``ompl+<local>``: an OMPL path on the static map whose next waypoint is the local planner's subgoal.

    Each step the local planner gets the observation with ``subgoal``
    replaced by the farthest point of the path within ``lookahead`` that
    the robot sees along free space. The task's subgoal is passed on
    unchanged when the robot is to wait (it is the robot's position), when
    the straight line to it is free with the planning clearance, when the
    rest of the path is within ``lookahead``, or while no path is found
    (counted in :attr:`stats`; retried after ``retry_period``). Replans when
    the task's subgoal moved more than ``subgoal_tolerance``, when the robot
    strayed more than ``stray_distance`` from the path, and every
    ``replan_period``. Pedestrians are the local planner's business.
    :attr:`stats` counts, since the last ``reset``, plans and why, ``no_path``
    failures and ``direct`` steps (subgoal in sight, passed on unchanged).

    ``OMPLGlobalPlanner(local, **settings)`` takes the fields of
    :class:`GlobalPlannerSettings` and of :class:`PathSettings` by name, or a
    ready ``settings=GlobalPlannerSettings(...)``.
    """

    def __init__(self, local: Planner, settings: GlobalPlannerSettings | None = None, **overrides: Any):
        if not isinstance(local, Planner):
            raise ValueError(f"OMPLGlobalPlanner setting local={local!r} is invalid; allowed: a Planner")
        self.local = local
        self.settings: GlobalPlannerSettings = _build_settings(
            "OMPLGlobalPlanner", GlobalPlannerSettings, settings, overrides
        )
        self.paths: OMPLPathPlanner | None = None
        self.stats: dict[str, int] = {}
        self._route: _Route | None = None
        self._retry_at = 0.0

    def reset(self, info: EpisodeInfo) -> None:
        self.paths = OMPLPathPlanner(info.map, info.robot.radius, self.settings.path, seed=info.seed)
        self.stats = dict.fromkeys(("plans", "no_path", "subgoal_moved", "strayed", "periodic", "direct"), 0)
        self._route = None
        self._retry_at = 0.0
        self.local.reset(info)

    def act(self, obs: Observation) -> Command:
        return self.local.act(self.local_observation(obs))

    def local_observation(self, obs: Observation) -> Observation:
        """The observation handed to the local planner (its ``subgoal`` the next waypoint)."""
        if self.paths is None:
            raise RuntimeError("OMPLGlobalPlanner.act called before reset(info)")
        cfg, grid = self.settings, self.paths.grid
        pos = np.asarray(obs.robot_pose[:2], dtype=float)
        sub = np.asarray(obs.subgoal, dtype=float)
        if np.hypot(*(sub - pos)) < cfg.wait_tolerance:
            return obs
        if grid.line_free(self.paths.mask, pos, sub, skip=cfg.path.margin + grid.resolution):
            self.stats["direct"] += 1
            return obs
        route = self._route
        reason = _replan_reason(route, obs.time, self._retry_at, pos, sub, cfg)
        if reason is not None:
            self.stats["plans"] += 1
            if reason != "first":
                self.stats[reason] += 1
            path = self.paths.plan(pos, sub)
            if path is None:
                self.stats["no_path"] += 1
                self._route = None
                self._retry_at = obs.time + cfg.retry_period
            elif _keeps(route, path, reason):
                assert route is not None
                route.time = obs.time
            else:
                self._route = _Route(path, sub, obs.time)
        route = self._route
        if route is None:
            return obs
        route.update(pos)
        if route.line.length - route.s <= cfg.lookahead and np.hypot(*(route.line.end - sub)) < 1e-9:
            return obs
        waypoint = route.target(grid, self.paths.mask, pos, cfg.lookahead, cfg.path.margin + grid.resolution)
        return dataclasses.replace(obs, subgoal=waypoint)
