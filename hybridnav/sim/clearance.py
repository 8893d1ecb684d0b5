"""Clearance grids over a map: the distance from every cell to the nearest solid, paths and components on it.

* :class:`ClearanceGrid` — the distance [m] from the centre of every cell of
  a regular grid over a map to its nearest solid (wall segment, bound,
  pillar, solid polygon or grid cell), computed once per map; the same
  notion of free space as :meth:`hybridnav.sim.maps.Map.is_free`, in a form
  that a validity check can look up in about a microsecond. Its
  :meth:`~ClearanceGrid.free_mask` for a body's clearance is where that
  body's centre may be.
* :func:`segment_in_mask` — whether a straight motion stays in such a mask.
* :func:`grid_path` — shortest 8-connected path between two cells of a mask
  (A*), and :func:`label_components` — its 8-connected components. The
  crowd's routing (:mod:`hybridnav.sim.routing`), the indoor map generator
  (:mod:`hybridnav.sim.indoor`) and the OMPL baseline build on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybridnav.sim.geometry import points_in_polygon
from hybridnav.sim.maps import Map

__all__ = ["ClearanceGrid", "grid_path", "label_components", "segment_in_mask"]

_SQRT_HALF = math.sqrt(0.5)


@dataclass(frozen=True, eq=False)
class ClearanceGrid:
    """Distance [m] from each cell centre of a grid over a map's bounds to the nearest solid, capped.

    ``distance[i, j]`` belongs to the cell centred at ``origin + ((j + ½) res,
    (i + ½) res)``. The distance is the one :meth:`Map.is_free` tests: to the
    bounds, wall segments and circle rims; zero inside solid polygons and
    solid grid cells; at most ``max_distance``. So a cell centre ``p`` is
    free with clearance ``c <= max_distance`` exactly when
    ``map.is_free(p, c)``.
    """

    distance: np.ndarray  # (ny, nx) [m]
    origin: tuple[float, float]  # [m] lower-left corner of cell (0, 0)
    resolution: float  # [m/cell]
    max_distance: float  # [m]

    @classmethod
    def from_map(cls, the_map: Map, resolution: float, max_distance: float) -> ClearanceGrid:
        """The grid of ``the_map`` at ``resolution`` [m], distances computed up to ``max_distance`` [m]."""
        if not (resolution > 0 and max_distance > 0):
            raise ValueError(
                f"ClearanceGrid: resolution and max_distance must be > 0 m, got {resolution}, {max_distance}"
            )
        xmin, ymin, xmax, ymax = the_map.bounds
        nx, ny = math.ceil((xmax - xmin) / resolution - 1e-9), math.ceil((ymax - ymin) / resolution - 1e-9)
        xs = xmin + (np.arange(nx) + 0.5) * resolution
        ys = ymin + (np.arange(ny) + 0.5) * resolution
        dist = np.minimum.outer(np.minimum(ys - ymin, ymax - ys), np.minimum(xs - xmin, xmax - xs))
        np.minimum(dist, max_distance, out=dist)

        def window(x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice] | None:
            """Rows and columns of the cells whose centres lie within max_distance of a box."""
            j0 = max(0, math.floor((x0 - max_distance - xmin) / resolution))
            j1 = min(nx, math.ceil((x1 + max_distance - xmin) / resolution) + 1)
            i0 = max(0, math.floor((y0 - max_distance - ymin) / resolution))
            i1 = min(ny, math.ceil((y1 + max_distance - ymin) / resolution) + 1)
            return (slice(i0, i1), slice(j0, j1)) if i0 < i1 and j0 < j1 else None

        for x0, y0, x1, y1 in the_map.segments:
            win = window(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
            if win is None:
                continue
            px, py = xs[win[1]][None, :] - x0, ys[win[0]][:, None] - y0
            ex, ey = x1 - x0, y1 - y0
            ll = ex * ex + ey * ey
            u = np.clip((px * ex + py * ey) / ll, 0.0, 1.0) if ll > 0 else np.zeros_like(px * py)
            np.minimum(dist[win], np.hypot(px - u * ex, py - u * ey), out=dist[win])
        for cx, cy, r in the_map.circles:
            win = window(cx - r, cy - r, cx + r, cy + r)
            if win is not None:
                d = np.hypot(xs[win[1]][None, :] - cx, ys[win[0]][:, None] - cy) - r
                np.minimum(dist[win], np.maximum(d, 0.0), out=dist[win])
        for poly in the_map.polygons:
            (x0, y0), (x1, y1) = poly.min(axis=0), poly.max(axis=0)
            win = window(x0, y0, x1, y1)
            if win is not None:
                gx, gy = np.meshgrid(xs[win[1]], ys[win[0]])
                inside = points_in_polygon(np.column_stack([gx.ravel(), gy.ravel()]), poly).reshape(gx.shape)
                dist[win][inside] = 0.0
        if the_map.grid is not None:
            gx, gy = np.meshgrid(xs, ys)
            solid = the_map.grid.contains_solid(np.column_stack([gx.ravel(), gy.ravel()])).reshape(ny, nx)
            dist[solid] = 0.0
        return cls(dist, (xmin, ymin), float(resolution), float(max_distance))

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)`` cells."""
        return self.distance.shape

    @property
    def half_diagonal(self) -> float:
        """Farthest distance of a cell's point from its centre [m]."""
        return self.resolution * _SQRT_HALF

    def free_mask(self, clearance: float) -> np.ndarray:
        """Cells all of whose points are free with ``clearance`` [m] (the distance is 1-Lipschitz)."""
        need = clearance + self.half_diagonal
        if need > self.max_distance + 1e-12:
            raise ValueError(
                f"ClearanceGrid.free_mask: clearance {clearance} m + half a cell diagonal exceeds "
                f"max_distance={self.max_distance} m of this grid"
            )
        return self.distance >= need

    def cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices ``(P,)`` of the cells holding ``points`` ``(P, 2)``, clipped to the grid."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        ny, nx = self.shape
        j = np.clip(np.floor((p[:, 0] - self.origin[0]) / self.resolution).astype(np.int64), 0, nx - 1)
        i = np.clip(np.floor((p[:, 1] - self.origin[1]) / self.resolution).astype(np.int64), 0, ny - 1)
        return i, j

    def centres(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Cell centres ``(P, 2)`` [m] of rows ``i`` and columns ``j``."""
        return np.column_stack(
            [
                self.origin[0] + (np.asarray(j) + 0.5) * self.resolution,
                self.origin[1] + (np.asarray(i) + 0.5) * self.resolution,
            ]
        )

    def line_free(self, mask: np.ndarray, a: np.ndarray, b: np.ndarray, skip: float = 0.0) -> bool:
        """Whether the segment ``a``→``b`` runs through ``mask`` cells only, but for its first ``skip`` [m].

        Checked every half cell.
        """
        res = self.resolution
        return segment_in_mask(
            mask, self.origin[0], self.origin[1], 1.0 / res, a[0], a[1], b[0], b[1], 0.5 * res, float(skip)
        )

    def stamp_discs(self, mask: np.ndarray, discs: np.ndarray) -> np.ndarray:
        """A copy of ``mask`` without the cells that reach into any disc ``(x, y, r)`` ``(M, 3)`` [m]."""
        out = mask.copy()
        ny, nx = self.shape
        res, (x0, y0), h = self.resolution, self.origin, self.half_diagonal
        for cx, cy, r in np.asarray(discs, dtype=float).reshape(-1, 3):
            reach = r + h
            j0, j1 = max(0, math.floor((cx - reach - x0) / res)), min(nx, math.ceil((cx + reach - x0) / res) + 1)
            i0, i1 = max(0, math.floor((cy - reach - y0) / res)), min(ny, math.ceil((cy + reach - y0) / res) + 1)
            if i0 >= i1 or j0 >= j1:
                continue
            xs = x0 + (np.arange(j0, j1) + 0.5) * res
            ys = y0 + (np.arange(i0, i1) + 0.5) * res
            out[i0:i1, j0:j1] &= np.hypot(xs[None, :] - cx, ys[:, None] - cy) >= reach
        return out


@njit(cache=True)
def segment_in_mask(mask, x0, y0, inv_res, ax, ay, bx, by, step, skip):
    """Whether the points of segment a→b, every ``step`` [m] or closer and farther than ``skip`` from a, lie in mask."""
    ny, nx = mask.shape
    length = math.hypot(bx - ax, by - ay)
    n = int(length / step) + 1
    for k in range(n + 1):
        t = k / n
        if t * length < skip:
            continue
        j = min(max(int((ax + t * (bx - ax) - x0) * inv_res), 0), nx - 1)
        i = min(max(int((ay + t * (by - ay) - y0) * inv_res), 0), ny - 1)
        if not mask[i, j]:
            return False
    return True


# Neighbour offsets of the 8-connected grid and their step lengths [cells].
_DI = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
_DJ = np.array([-1, 0, 1, -1, 1, -1, 0, 1])
_COST = np.array([math.sqrt(2.0), 1.0, math.sqrt(2.0), 1.0, 1.0, math.sqrt(2.0), 1.0, math.sqrt(2.0)])


@njit(cache=True)
def label_components(mask):
    """8-connected components of the True cells of ``mask`` ``(ny, nx)``: labels 1..K, 0 for False cells."""
    ny, nx = mask.shape
    labels = np.zeros((ny, nx), dtype=np.int64)
    stack = np.empty(ny * nx, dtype=np.int64)
    current = 0
    for i0 in range(ny):
        for j0 in range(nx):
            if not mask[i0, j0] or labels[i0, j0] != 0:
                continue
            current += 1
            labels[i0, j0] = current
            top = 0
            stack[0] = i0 * nx + j0
            while top >= 0:
                c = stack[top]
                top -= 1
                i, j = c // nx, c % nx
                for k in range(8):
                    ii, jj = i + _DI[k], j + _DJ[k]
                    if 0 <= ii < ny and 0 <= jj < nx and mask[ii, jj] and labels[ii, jj] == 0:
                        labels[ii, jj] = current
                        top += 1
                        stack[top] = ii * nx + jj
    return labels


@njit(cache=True)
def grid_path(mask, si, sj, gi, gj):
    """Shortest 8-connected path of ``mask`` cells from ``(si, sj)`` to ``(gi, gj)`` (A*, octile heuristic).

    Returns the cells ``(K, 2)`` (row, column) from start to goal, both
    included; an empty ``(0, 2)`` array when either end is not a mask cell or
    no path exists. A diagonal step needs both cells beside it free (no
    corner cutting).
    """
    ny, nx = mask.shape
    none = np.zeros((0, 2), dtype=np.int64)
    if not (mask[si, sj] and mask[gi, gj]):
        return none
    n = ny * nx
    cost = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    # Binary heap of (f, cell); a cell may be pushed several times (lazy deletion).
    heap_f = np.empty(8 * n + 1)
    heap_c = np.empty(8 * n + 1, dtype=np.int64)
    size = 0
    start, goal = si * nx + sj, gi * nx + gj
    cost[start] = 0.0
    heap_f[0], heap_c[0], size = 0.0, start, 1
    sqrt2m1 = math.sqrt(2.0) - 1.0
    while size > 0:
        c = heap_c[0]
        size -= 1
        # pop: move the last item to the root and sift it down
        f_last, c_last = heap_f[size], heap_c[size]
        k = 0
        while True:
            child = 2 * k + 1
            if child >= size:
                break
            if child + 1 < size and heap_f[child + 1] < heap_f[child]:
                child += 1
            if heap_f[child] >= f_last:
                break
            heap_f[k], heap_c[k] = heap_f[child], heap_c[child]
            k = child
        heap_f[k], heap_c[k] = f_last, c_last
        if closed[c]:
            continue
        closed[c] = True
        if c == goal:
            break
        i, j = c // nx, c % nx
        for m in range(8):
            ii, jj = i + _DI[m], j + _DJ[m]
            if not (0 <= ii < ny and 0 <= jj < nx) or not mask[ii, jj]:
                continue
            if _DI[m] != 0 and _DJ[m] != 0 and not (mask[i, jj] and mask[ii, j]):
                continue
            nc = ii * nx + jj
            g = cost[c] + _COST[m]
            if g < cost[nc]:
                cost[nc] = g
                parent[nc] = c
                di, dj = abs(ii - gi), abs(jj - gj)
                f = g + max(di, dj) + sqrt2m1 * min(di, dj)
                # push and sift up
                k = size
                size += 1
                while k > 0:
                    up = (k - 1) // 2
                    if heap_f[up] <= f:
                        break
                    heap_f[k], heap_c[k] = heap_f[up], heap_c[up]
                    k = up
                heap_f[k], heap_c[k] = f, nc
    if not closed[goal]:
        return none
    length = 1
    c = goal
    while c != start:
        c = parent[c]
        length += 1
    out = np.empty((length, 2), dtype=np.int64)
    c = goal
    for k in range(length - 1, -1, -1):
        out[k, 0], out[k, 1] = c // nx, c % nx
        c = parent[c]
    return out
