"""Routes for pedestrians around walls: grid A* on the map's clearance grid, pulled taut into a few waypoints.

A pedestrian whose next destination is not in clear view (a straight walk
to it would brush a wall or pillar) walks a *route* instead: the shortest
8-connected path over the cells whose centre keeps its radius plus a margin
from every wall (on the map's :class:`~hybridnav.sim.clearance.ClearanceGrid`),
string-pulled to the corners it must turn at. On an open
room every destination is in clear view and nothing is routed.

>>> from hybridnav.sim import maps
>>> from hybridnav.sim.routing import router
>>> route = router(maps.station(), 0.32).route((5.0, 5.0), (20.0, 17.0))  # (K, 2), through a door
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hybridnav.sim.clearance import ClearanceGrid, grid_path
from hybridnav.sim.geometry import point_clearance, segment_clear
from hybridnav.sim.maps import Map

__all__ = ["MARGIN", "REPLAN_DISTANCE", "RESOLUTION", "Router", "Waypoints", "clear_views", "in_clear_view", "router"]

RESOLUTION = 0.1  # [m] cell size of the routing grid
MARGIN = 0.1  # [m] routes keep this much more than the body radius from walls
REPLAN_DISTANCE = 1.0  # [m] a moving target is routed again once it is this far from where it was routed to


def in_clear_view(the_map: Map, a: np.ndarray, b: np.ndarray, radius: float) -> bool:
    """Whether a body of ``radius`` [m] can walk straight from ``a`` to ``b``.

    It can where the straight line keeps ``radius + MARGIN`` from every wall
    and pillar, or at least as much as its two ends already keep (a body
    standing by a wall may walk along it). In a convex room the line is
    never closer to a wall than its ends, so this always holds there.
    """
    a = np.asarray(a, dtype=float).reshape(1, 2)
    b = np.asarray(b, dtype=float).reshape(1, 2)
    return bool(clear_views(a, b, np.array([float(radius)]), the_map.segments, the_map.circles)[0])


@njit(cache=True)
def clear_views(a, b, radius, segments, circles):
    """:func:`in_clear_view` for the rows of ``a`` ``(K, 2)``, ``b`` ``(K, 2)`` and ``radius`` ``(K,)`` at once."""
    out = np.empty(a.shape[0], dtype=np.bool_)
    for k in range(a.shape[0]):
        ends = min(
            point_clearance(a[k, 0], a[k, 1], segments, circles), point_clearance(b[k, 0], b[k, 1], segments, circles)
        )
        clearance = min(radius[k] + MARGIN, ends) - 1e-9
        out[k] = clearance > 0 and segment_clear(a[k, 0], a[k, 1], b[k, 0], b[k, 1], clearance, segments, circles)
    return out


class Router:
    """Routes on one map for bodies of one radius.

    Args:
        the_map: the static map.
        radius: body radius [m]; routes keep ``radius + MARGIN`` from walls.
    """

    def __init__(self, the_map: Map, radius: float):
        self.map = the_map
        self.radius = float(radius)
        clearance = self.radius + MARGIN
        self.grid = ClearanceGrid.from_map(the_map, RESOLUTION, clearance + RESOLUTION)
        # Cells whose centre keeps the clearance (not the stricter whole-cell mask): a 1 m door
        # takes a person's route, as it takes the person.
        self.mask = self.grid.distance >= clearance
        self._free_cells = np.argwhere(self.mask)

    def _nearest_cell(self, p: np.ndarray) -> tuple[int, int] | None:
        i, j = self.grid.cells(p)
        if self.mask[i[0], j[0]]:
            return int(i[0]), int(j[0])
        if not len(self._free_cells):
            return None
        centres = self.grid.centres(self._free_cells[:, 0], self._free_cells[:, 1])
        k = int(np.argmin(np.sum((centres - p) ** 2, axis=1)))
        return int(self._free_cells[k, 0]), int(self._free_cells[k, 1])

    def route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """Waypoints ``(K, 2)`` [m] from ``a`` (excluded) to ``b`` (the last row); ``None`` when unreachable.

        ``b`` alone when it is in clear view from ``a``.
        """
        a = np.asarray(a, dtype=float).reshape(2)
        b = np.asarray(b, dtype=float).reshape(2)
        if in_clear_view(self.map, a, b, self.radius):
            return b[None].copy()
        start, goal = self._nearest_cell(a), self._nearest_cell(b)
        if start is None or goal is None:
            return None
        cells = grid_path(self.mask, start[0], start[1], goal[0], goal[1])
        if not len(cells):
            return None
        points = self.grid.centres(cells[:, 0], cells[:, 1])
        points[-1] = b
        keep = _pull_taut(points, a[0], a[1], self.radius + MARGIN, self.map.segments, self.map.circles)
        return points[keep]


@njit(cache=True)
def _pull_taut(points, ax, ay, clearance, segments, circles):
    """Indices of the waypoints of a taut path from ``a`` along ``points`` (the last always kept).

    Greedy: from the current anchor, skip ahead while the next point is in
    clear view with ``clearance``; keep the last one in view as a corner.
    """
    n = points.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[n - 1] = True
    px, py = ax, ay
    k = -1  # the anchor's index (-1: a itself)
    while True:
        j = k + 1
        while j + 1 < n and segment_clear(px, py, points[j + 1, 0], points[j + 1, 1], clearance, segments, circles):
            j += 1
        if j == n - 1:
            break
        keep[j] = True
        px, py = points[j, 0], points[j, 1]
        k = j
    return np.flatnonzero(keep)


class Waypoints:
    """The next point a body heads for on its way to a (possibly moving) target: the target itself where it
    is in clear view, else the farthest corner in clear view of a route to it.

    The route is kept while the target stays within :data:`REPLAN_DISTANCE` of where it was routed to and
    some corner of it is in view; otherwise it is planned again from where the body is. On an open room
    every target is in clear view and the waypoint is the target.

    Args:
        the_map: the static map.
        radius: the body's radius [m].
    """

    def __init__(self, the_map: Map, radius: float):
        self.map = the_map
        self.radius = float(radius)
        self._route: np.ndarray | None = None  # (K, 2), its last row the target it was planned for

    def __call__(self, pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The waypoint ``(2,)`` [m] for a body at ``pos`` heading for ``target`` (``target`` when unreachable)."""
        pos = np.asarray(pos, dtype=float).reshape(2)
        target = np.asarray(target, dtype=float).reshape(2)
        if in_clear_view(self.map, pos, target, self.radius):
            self._route = None
            return target
        fresh = self._route is None or math.dist(self._route[-1], target) > REPLAN_DISTANCE
        if fresh:
            self._route = router(self.map, self.radius).route(pos, target)
        seen = self._in_view(pos)
        if not len(seen) and not fresh:  # strayed from the route: plan again from here
            self._route = router(self.map, self.radius).route(pos, target)
            seen = self._in_view(pos)
        if self._route is None:
            return target
        # A fresh route's first corner is in view but for the grid's rounding: head for it then.
        return self._route[seen[-1] if len(seen) else 0].copy()

    def _in_view(self, pos: np.ndarray) -> np.ndarray:
        """Indices of the route's points in clear view from ``pos`` (none without a route)."""
        route = self._route
        if route is None:
            return np.zeros(0, dtype=np.intp)
        radii = np.full(len(route), self.radius)
        return np.flatnonzero(
            clear_views(np.tile(pos, (len(route), 1)), route, radii, self.map.segments, self.map.circles)
        )


def router(the_map: Map, radius: float) -> Router:
    """The map's router for bodies of ``radius`` [m], built once per map and radius (cached on the map)."""
    key = ("router", round(float(radius), 6))
    cache = the_map.cache
    if key not in cache:
        cache[key] = Router(the_map, radius)
    return cache[key]
