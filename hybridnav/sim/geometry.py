"""Planar geometry primitives: segments, circles, polygons and ray casting.

Conventions used throughout :mod:`hybridnav.sim`:

* a *segment* is a row ``(x0, y0, x1, y1)`` [m] of an ``(M, 4)`` array;
* a *circle* is a row ``(x, y, r)`` [m] of a ``(K, 3)`` array;
* a *polygon* is an ``(V, 2)`` array of vertices [m], implicitly closed;
* ray casts return the distance along the ray to the first hit, or ``inf``.

The scalar kernels are numba-compiled so that the lidar and the social force
model can call them in their inner loops; they are plain callables from
Python as well, which is how the tests hold them against analytic answers.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "EMPTY_CIRCLES",
    "EMPTY_SEGMENTS",
    "as_circles",
    "as_segments",
    "point_clearance",
    "point_segment_distances",
    "points_in_polygon",
    "polygon_segments",
    "ray_circle",
    "ray_segment",
    "segment_clear",
    "segment_closest_point",
    "visible_points",
]

EMPTY_SEGMENTS = np.zeros((0, 4))
EMPTY_CIRCLES = np.zeros((0, 3))


@njit(cache=True, inline="always")
def ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, r: float) -> float:
    """Distance along the unit ray ``o + t d`` (``t >= 0``) to a circle, ``inf`` if missed.

    A ray starting inside the circle hits its boundary on the way out.
    """
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    if disc < 0.0:
        return np.inf
    s = np.sqrt(disc)
    t = -b - s
    if t >= 0.0:
        return t
    t = -b + s
    if t >= 0.0:
        return t
    return np.inf


@njit(cache=True, inline="always")
def ray_segment(ox: float, oy: float, dx: float, dy: float, x0: float, y0: float, x1: float, y1: float) -> float:
    """Distance along the unit ray ``o + t d`` (``t >= 0``) to a segment, ``inf`` if missed.

    A ray parallel to the segment never hits it (a zero-thickness wall seen
    edge-on is invisible, as it is to a real laser).
    """
    ex = x1 - x0
    ey = y1 - y0
    denom = dx * ey - dy * ex
    if denom == 0.0:
        return np.inf
    wx = x0 - ox
    wy = y0 - oy
    t = (wx * ey - wy * ex) / denom
    u = (wx * dy - wy * dx) / denom
    if t >= 0.0 and 0.0 <= u <= 1.0:
        return t
    return np.inf


@njit(cache=True, inline="always")
def segment_closest_point(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> tuple[float, float]:
    """The point of segment ``(x0, y0)-(x1, y1)`` closest to ``(px, py)``."""
    ex = x1 - x0
    ey = y1 - y0
    ll = ex * ex + ey * ey
    if ll == 0.0:
        return x0, y0
    u = ((px - x0) * ex + (py - y0) * ey) / ll
    u = min(1.0, max(0.0, u))
    return x0 + u * ex, y0 + u * ey


@njit(cache=True, inline="always")
def _point_segment_distance(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> float:
    qx, qy = segment_closest_point(px, py, x0, y0, x1, y1)
    return np.sqrt((px - qx) ** 2 + (py - qy) ** 2)


@njit(cache=True, inline="always")
def _segments_distance(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float) -> float:
    """Shortest distance between segments a–b and c–d (0 where they cross)."""
    # Proper crossing: the end points of each lie on opposite sides of the other.
    d1 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d2 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    d3 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d4 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    if ((d1 > 0.0) != (d2 > 0.0)) and ((d3 > 0.0) != (d4 > 0.0)):
        return 0.0
    return min(
        _point_segment_distance(ax, ay, cx, cy, dx, dy),
        _point_segment_distance(bx, by, cx, cy, dx, dy),
        _point_segment_distance(cx, cy, ax, ay, bx, by),
        _point_segment_distance(dx, dy, ax, ay, bx, by),
    )


@njit(cache=True)
def segment_clear(
    ax: float, ay: float, bx: float, by: float, clearance: float, segments: np.ndarray, circles: np.ndarray
) -> bool:
    """Whether the straight line a→b keeps at least ``clearance`` [m] from every wall segment and circle rim.

    With ``clearance = 0`` this is line of sight: walls and pillars occlude,
    people do not. A disc of radius ``clearance`` moving along a→b touches
    nothing exactly when this holds.
    """
    for m in range(segments.shape[0]):
        d = _segments_distance(ax, ay, bx, by, segments[m, 0], segments[m, 1], segments[m, 2], segments[m, 3])
        if d < clearance or d <= 0.0:  # touching a wall blocks the view too
            return False
    for m in range(circles.shape[0]):
        qx, qy = segment_closest_point(circles[m, 0], circles[m, 1], ax, ay, bx, by)
        if np.sqrt((qx - circles[m, 0]) ** 2 + (qy - circles[m, 1]) ** 2) < circles[m, 2] + clearance:
            return False
    return True


@njit(cache=True)
def point_clearance(x: float, y: float, segments: np.ndarray, circles: np.ndarray) -> float:
    """Distance [m] from ``(x, y)`` to the nearest wall segment or circle rim (negative inside a circle)."""
    best = np.inf
    for m in range(segments.shape[0]):
        best = min(best, _point_segment_distance(x, y, segments[m, 0], segments[m, 1], segments[m, 2], segments[m, 3]))
    for m in range(circles.shape[0]):
        best = min(best, np.sqrt((x - circles[m, 0]) ** 2 + (y - circles[m, 1]) ** 2) - circles[m, 2])
    return best


@njit(cache=True)
def visible_points(
    x: float, y: float, points: np.ndarray, max_range: float, segments: np.ndarray, circles: np.ndarray
) -> np.ndarray:
    """Rows of ``points`` ``(P, 2)`` within ``max_range`` [m] of ``(x, y)`` and in its line of sight, in row order.

    Line of sight is :func:`segment_clear` with no clearance (walls and
    pillars occlude, people do not).
    """
    out = np.empty(points.shape[0], dtype=np.int64)
    k = 0
    for j in range(points.shape[0]):
        if math.hypot(points[j, 0] - x, points[j, 1] - y) <= max_range and segment_clear(
            x, y, points[j, 0], points[j, 1], 0.0, segments, circles
        ):
            out[k] = j
            k += 1
    return out[:k]


def as_segments(segments: np.ndarray | list, name: str = "segments") -> np.ndarray:
    """Validate and return a float ``(M, 4)`` segment array."""
    arr = np.asarray(segments, dtype=float).reshape(-1, 4) if len(segments) else EMPTY_SEGMENTS
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: all coordinates must be finite")
    return np.ascontiguousarray(arr)


def as_circles(circles: np.ndarray | list, name: str = "circles") -> np.ndarray:
    """Validate and return a float ``(K, 3)`` circle array with positive radii."""
    arr = np.asarray(circles, dtype=float).reshape(-1, 3) if len(circles) else EMPTY_CIRCLES
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: all values must be finite")
    if np.any(arr[:, 2] <= 0):
        raise ValueError(f"{name}: radius must be > 0, got {arr[:, 2].min()}")
    return np.ascontiguousarray(arr)


def point_segment_distances(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Euclidean distances ``(P, M)`` from each point ``(P, 2)`` to each segment ``(M, 4)``."""
    p = np.asarray(points, dtype=float).reshape(-1, 1, 2)
    a = segments[None, :, 0:2]
    e = segments[None, :, 2:4] - a
    ll = np.einsum("ijk,ijk->ij", e, e)
    u = np.einsum("ijk,ijk->ij", p - a, e) / np.where(ll > 0, ll, 1.0)
    u = np.clip(u, 0.0, 1.0)
    closest = a + u[..., None] * e
    return np.linalg.norm(p - closest, axis=-1)


def polygon_segments(polygon: np.ndarray) -> np.ndarray:
    """The closed boundary of a polygon ``(V, 2)`` as segments ``(V, 4)``."""
    v = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if len(v) < 3:
        raise ValueError(f"polygon: needs at least 3 vertices, got {len(v)}")
    return np.hstack([v, np.roll(v, -1, axis=0)])


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of the points ``(P, 2)`` lie strictly inside the polygon."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    v = np.asarray(polygon, dtype=float).reshape(-1, 2)
    x, y = p[:, 0:1], p[:, 1:2]
    x0, y0 = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    straddles = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    crossings = straddles & (x < x_cross)
    return (np.count_nonzero(crossings, axis=1) % 2) == 1
