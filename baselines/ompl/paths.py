"""Collision-free paths on the static map with OMPL: :class:`OMPLPathPlanner` (see :mod:`baselines.ompl`)."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from baselines.ompl.settings import ALGORITHMS, MULTITHREADED, PathSettings
from hybridnav.sim.clearance import ClearanceGrid, label_components, segment_in_mask
from hybridnav.sim.maps import Map

__all__ = ["OMPLPathPlanner", "path_length"]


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
            if path is None or path_length(found) < path_length(path):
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
        if st.max_iterations is not None and st.planner not in MULTITHREADED:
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


def path_length(points: np.ndarray) -> float:
    """Length [m] of a polyline ``(K, 2)``."""
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T)))


def _states(path: Any) -> np.ndarray:
    """The states of an OMPL ``PathGeometric`` in ``RealVectorStateSpace(2)`` as ``(K, 2)`` [m]."""
    return np.array([(s[0], s[1]) for s in path.getStates()], dtype=float).reshape(-1, 2)
