"""Tests for hybridnav.sim.geometry against analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridnav.sim.geometry import (
    as_circles,
    as_segments,
    point_segment_distances,
    points_in_polygon,
    polygon_segments,
    ray_circle,
    ray_segment,
    segment_closest_point,
)

coord = st.floats(-10.0, 10.0, allow_nan=False)


# ------------------------------------------------------------------ ray–circle
def test_ray_circle_hit_from_outside():
    # Ray along +x from the origin, unit circle centred at (5, 0): enters at x = 4.
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 5.0, 0.0, 1.0) == pytest.approx(4.0, abs=1e-12)


def test_ray_circle_offset_chord():
    # Circle r = 2 at (6, 1): the x axis enters where (x - 6)² + 1 = 4, x = 6 - sqrt(3).
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 6.0, 1.0, 2.0) == pytest.approx(6.0 - math.sqrt(3.0), abs=1e-12)


def test_ray_circle_diagonal():
    d = 1.0 / math.sqrt(2.0)
    assert ray_circle(0.0, 0.0, d, d, 3.0, 3.0, 0.5) == pytest.approx(3.0 * math.sqrt(2.0) - 0.5, abs=1e-12)


def test_ray_circle_tangent():
    # The line y = 1 touches the unit circle at (5, 1).
    assert ray_circle(0.0, 1.0, 1.0, 0.0, 5.0, 0.0, 1.0) == pytest.approx(5.0, abs=1e-9)


def test_ray_circle_miss():
    assert ray_circle(0.0, 1.0 + 1e-6, 1.0, 0.0, 5.0, 0.0, 1.0) == math.inf
    assert ray_circle(0.0, 0.0, 0.0, 1.0, 5.0, 0.0, 1.0) == math.inf


def test_ray_circle_start_inside_exits():
    # From the centre of a circle of radius 2 every ray leaves at distance 2.
    for a in np.linspace(0, 2 * np.pi, 13):
        assert ray_circle(1.0, -1.0, math.cos(a), math.sin(a), 1.0, -1.0, 2.0) == pytest.approx(2.0, abs=1e-12)
    # Off-centre: from (0.5, 0) inside the unit circle along +x, the exit is at x = 1.
    assert ray_circle(0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) == pytest.approx(0.5, abs=1e-12)
    assert ray_circle(0.5, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0) == pytest.approx(1.5, abs=1e-12)


def test_ray_circle_behind_the_ray():
    assert ray_circle(0.0, 0.0, 1.0, 0.0, -5.0, 0.0, 1.0) == math.inf
    assert ray_circle(0.0, 0.0, 0.0, -1.0, 0.0, 3.0, 1.0) == math.inf


@settings(max_examples=200, deadline=None)
@given(coord, coord, st.floats(0, 2 * np.pi), coord, coord, st.floats(0.05, 3.0))
def test_ray_circle_hit_lies_on_circle(ox, oy, a, cx, cy, r):
    dx, dy = math.cos(a), math.sin(a)
    t = ray_circle(ox, oy, dx, dy, cx, cy, r)
    if math.isfinite(t):
        assert t >= 0.0
        assert math.hypot(ox + t * dx - cx, oy + t * dy - cy) == pytest.approx(r, abs=1e-7)
    else:
        # A miss: the ray's closest approach (for t >= 0) stays outside the circle.
        s = max(0.0, (cx - ox) * dx + (cy - oy) * dy)
        assert math.hypot(ox + s * dx - cx, oy + s * dy - cy) >= r - 1e-9


# ------------------------------------------------------------------ ray–segment
def test_ray_segment_perpendicular_hit():
    # Wall x = 3 from y = -1 to y = 1; ray along +x from (0, 0.25).
    assert ray_segment(0.0, 0.25, 1.0, 0.0, 3.0, -1.0, 3.0, 1.0) == pytest.approx(3.0, abs=1e-12)
    # Same wall, endpoints swapped: orientation does not matter.
    assert ray_segment(0.0, 0.25, 1.0, 0.0, 3.0, 1.0, 3.0, -1.0) == pytest.approx(3.0, abs=1e-12)


def test_ray_segment_oblique_hit():
    d = 1.0 / math.sqrt(2.0)
    # 45° ray from the origin meets the wall y = 2 at (2, 2).
    assert ray_segment(0.0, 0.0, d, d, -5.0, 2.0, 5.0, 2.0) == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)


def test_ray_segment_hit_at_endpoint():
    assert ray_segment(0.0, 1.0, 1.0, 0.0, 3.0, -1.0, 3.0, 1.0) == pytest.approx(3.0, abs=1e-12)
    assert ray_segment(0.0, -1.0, 1.0, 0.0, 3.0, -1.0, 3.0, 1.0) == pytest.approx(3.0, abs=1e-12)
    assert ray_segment(0.0, 1.0 + 1e-9, 1.0, 0.0, 3.0, -1.0, 3.0, 1.0) == math.inf


def test_ray_segment_parallel_misses():
    assert ray_segment(0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 5.0, 1.0) == math.inf
    # Collinear, seen edge-on: invisible as documented.
    assert ray_segment(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 5.0, 0.0) == math.inf


def test_ray_segment_behind():
    assert ray_segment(0.0, 0.0, 1.0, 0.0, -3.0, -1.0, -3.0, 1.0) == math.inf
    assert ray_segment(0.0, 0.0, 0.0, 1.0, -1.0, -2.0, 1.0, -2.0) == math.inf


def test_ray_segment_beside():
    assert ray_segment(0.0, 0.0, 1.0, 0.0, 3.0, 0.5, 3.0, 2.0) == math.inf


@settings(max_examples=200, deadline=None)
@given(coord, coord, st.floats(0, 2 * np.pi), coord, coord, coord, coord)
def test_ray_segment_hit_lies_on_segment(ox, oy, a, x0, y0, x1, y1):
    dx, dy = math.cos(a), math.sin(a)
    t = ray_segment(ox, oy, dx, dy, x0, y0, x1, y1)
    if math.isfinite(t):
        assert t >= 0.0
        d = point_segment_distances(np.array([[ox + t * dx, oy + t * dy]]), np.array([[x0, y0, x1, y1]]))[0, 0]
        assert d < 1e-6


# ------------------------------------------------------------------ distances
def test_segment_closest_point():
    assert segment_closest_point(1.0, 5.0, 0.0, 0.0, 4.0, 0.0) == pytest.approx((1.0, 0.0))
    assert segment_closest_point(-2.0, 1.0, 0.0, 0.0, 4.0, 0.0) == pytest.approx((0.0, 0.0))
    assert segment_closest_point(9.0, -1.0, 0.0, 0.0, 4.0, 0.0) == pytest.approx((4.0, 0.0))
    # Degenerate (zero-length) segment: its only point.
    assert segment_closest_point(3.0, 3.0, 1.0, 2.0, 1.0, 2.0) == pytest.approx((1.0, 2.0))


def test_point_segment_distances():
    segs = np.array([[0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0], [1.0, 1.0, 1.0, 1.0]])
    pts = np.array([[2.0, 3.0], [-3.0, -4.0], [6.0, 0.0], [1.0, 1.0]])
    expected = np.array(
        [
            [3.0, 2.0, math.hypot(1.0, 2.0)],  # above the middle of the first segment
            [5.0, 5.0, math.hypot(4.0, 5.0)],  # nearest to the shared endpoint (0, 0)
            [2.0, math.hypot(6.0, 0.0), math.hypot(5.0, 1.0)],  # beyond the end (4, 0)
            [1.0, 1.0, 0.0],  # on the degenerate segment
        ]
    )
    np.testing.assert_allclose(point_segment_distances(pts, segs), expected, atol=1e-12)


def test_point_segment_distance_diagonal():
    # The line x + y = 2 is sqrt(2) from the origin; closest point (1, 1) lies inside the segment.
    d = point_segment_distances(np.zeros((1, 2)), np.array([[2.0, 0.0, 0.0, 2.0]]))
    assert d[0, 0] == pytest.approx(math.sqrt(2.0), abs=1e-12)


# ------------------------------------------------------------------ polygons
SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
# An L (concave at (1, 1)): the unit square (1..2, 1..2) is cut out of the 2 x 2 square.
L_SHAPE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])


def test_points_in_convex_polygon():
    pts = np.array([[1.0, 1.0], [0.1, 1.9], [3.0, 1.0], [-0.5, 1.0], [1.0, 2.5], [1.0, -1e-6]])
    np.testing.assert_array_equal(points_in_polygon(pts, SQUARE), [True, True, False, False, False, False])


def test_points_in_concave_polygon():
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [1.5, 1.5], [1.01, 1.01], [0.99, 0.99], [3.0, 0.5]])
    np.testing.assert_array_equal(points_in_polygon(pts, L_SHAPE), [True, True, True, False, False, True, False])


def test_points_in_polygon_orientation_independent():
    pts = np.random.default_rng(0).uniform(-1, 3, (200, 2))
    np.testing.assert_array_equal(points_in_polygon(pts, L_SHAPE), points_in_polygon(pts, L_SHAPE[::-1]))


def test_polygon_segments_closes_the_boundary():
    segs = polygon_segments(SQUARE)
    expected = np.array([[0, 0, 2, 0], [2, 0, 2, 2], [2, 2, 0, 2], [0, 2, 0, 0]], dtype=float)
    np.testing.assert_array_equal(segs, expected)
    assert polygon_segments(L_SHAPE).shape == (6, 4)
    # Each segment ends where the next starts.
    s = polygon_segments(L_SHAPE)
    np.testing.assert_array_equal(s[:, 2:], np.roll(s[:, :2], -1, axis=0))


def test_polygon_segments_needs_three_vertices():
    with pytest.raises(ValueError, match="at least 3"):
        polygon_segments(np.array([[0.0, 0.0], [1.0, 0.0]]))


def test_as_segments_and_circles_validate():
    assert as_segments([]).shape == (0, 4)
    assert as_circles([]).shape == (0, 3)
    assert as_segments([[0, 0, 1, 1]]).dtype == float
    with pytest.raises(ValueError, match="finite"):
        as_segments([[0, 0, np.nan, 1]])
    with pytest.raises(ValueError, match="radius"):
        as_circles([[0, 0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        as_circles([[0, np.inf, 1.0]])
