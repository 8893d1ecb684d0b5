"""Tests for hybridnav.sim.robot: unicycle kinematics, command limits and their report through the World."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.sim import maps
from hybridnav.sim.pedestrians import Pedestrians
from hybridnav.sim.robot import Robot, RobotConfig, unicycle_step, wrap_angle
from hybridnav.sim.world import World, WorldConfig

DT = 0.1  # [s]


def exact_arc(x, y, theta, v, w, t):
    """Closed-form unicycle pose after ``t`` [s] at constant ``v``, ``w != 0``."""
    return (
        x + v / w * (math.sin(theta + w * t) - math.sin(theta)),
        y - v / w * (math.cos(theta + w * t) - math.cos(theta)),
        theta + w * t,
    )


# ------------------------------------------------------------------ kinematics
@pytest.mark.parametrize("theta", [0.0, 0.7, -2.0, math.pi])
def test_straight_line_moves_v_dt(theta):
    x, y, th = unicycle_step(1.0, 2.0, theta, 0.22, 0.0, DT)
    assert math.hypot(x - 1.0, y - 2.0) == pytest.approx(0.022, abs=1e-15)
    assert (x - 1.0, y - 2.0) == pytest.approx((0.022 * math.cos(theta), 0.022 * math.sin(theta)), abs=1e-15)
    assert th == theta


def test_turning_on_the_spot():
    x, y, th = unicycle_step(1.0, 2.0, 0.3, 0.0, 1.5, DT)
    assert (x, y) == (1.0, 2.0)
    assert th == pytest.approx(0.3 + 0.15, abs=1e-15)


def test_reversing():
    x, y, _ = unicycle_step(0.0, 0.0, 0.0, -0.1, 0.0, 1.0)
    assert (x, y) == pytest.approx((-0.1, 0.0))


@pytest.mark.parametrize(("v", "w"), [(0.22, 0.5), (0.7, -0.524), (0.2, 2.84), (0.1, -1.0)])
def test_arc_error_is_second_order(v, w):
    # One step: the midpoint rule walks the straight chord length v dt instead of
    # 2 (v / w) sin(w dt / 2); the error is v dt (w dt)² / 24 + O(dt^5).
    theta = 0.4
    errors = []
    for dt in (0.2, 0.1, 0.05):
        got = np.array(unicycle_step(1.0, -1.0, theta, v, w, dt))
        want = np.array(exact_arc(1.0, -1.0, theta, v, w, dt))
        assert got[2] == pytest.approx(want[2], abs=1e-15)  # heading is exact
        err = float(np.hypot(*(got[:2] - want[:2])))
        assert err <= v * dt * (w * dt) ** 2 / 24.0 * 1.05 + 1e-15
        errors.append(err)
    # Halving dt divides the local error by about 8 (third power of dt, second of w dt).
    assert errors[0] / errors[1] == pytest.approx(8.0, rel=0.05)
    assert errors[1] / errors[2] == pytest.approx(8.0, rel=0.05)


def test_full_circle_closes():
    # 0.5 m/s at 0.5 rad/s for 4 pi s: a full circle of radius 1 m, back at the start.
    v, w, n = 0.5, 0.5, 1000
    dt = 4.0 * math.pi / n
    x, y, th = 0.0, 0.0, 0.0
    for _ in range(n):
        x, y, th = unicycle_step(x, y, th, v, w, dt)
    assert th == pytest.approx(2.0 * math.pi, abs=1e-12)
    # Midpoint integration is exact in direction, only the chord is too long by (w dt)²/24.
    assert math.hypot(x, y) < 1e-9
    # Half way round: the inscribed polygon's vertex is (w dt)²/24 of the radius too far out.
    x, y, th = 0.0, 0.0, 0.0
    for _ in range(n // 2):
        x, y, th = unicycle_step(x, y, th, v, w, dt)
    assert x == pytest.approx(0.0, abs=1e-12)
    assert y - 2.0 == pytest.approx(2.0 * (w * dt) ** 2 / 24.0, rel=1e-3)


def test_unicycle_step_works_on_arrays():
    xs, ys, _ = unicycle_step(np.zeros(3), np.zeros(3), np.array([0.0, 1.0, 2.0]), 1.0, 0.0, 1.0, np.sin, np.cos)
    np.testing.assert_allclose(xs, np.cos([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(ys, np.sin([0.0, 1.0, 2.0]))


def test_wrap_angle():
    np.testing.assert_allclose(
        wrap_angle(np.array([0.0, math.pi, -math.pi, 3 * math.pi, 7.0])),
        [0.0, -math.pi, -math.pi, -math.pi, 7.0 - 2 * math.pi],
        atol=1e-12,
    )
    assert -math.pi <= wrap_angle(1e6) < math.pi


# ------------------------------------------------------------------ limits
def test_clip_limits_and_reports():
    c = RobotConfig()
    assert c.clip(0.1, 0.5) == (0.1, 0.5, False)
    assert c.clip(0.22, -2.84) == (0.22, -2.84, False)
    assert c.clip(1.0, 0.0) == (0.22, 0.0, True)
    assert c.clip(-0.1, 0.0) == (0.0, 0.0, True)  # no reversing by default
    assert c.clip(0.1, 5.0) == (0.1, 2.84, True)
    assert c.clip(0.1, -5.0) == (0.1, -2.84, True)
    assert RobotConfig(v_min=-0.1).clip(-0.5, 0.0) == (-0.1, 0.0, True)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"radius": 0.0}, "radius"), ({"v_max": 0.0}, "v_max"), ({"v_min": 0.1}, "v_min"), ({"w_max": -1.0}, "w_max")],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RobotConfig(**kwargs)


def test_robot_step_applies_the_clipped_command():
    r = Robot(RobotConfig(), (0.0, 0.0, 0.0))
    assert r.step(5.0, 0.0, DT) is True
    assert r.x == pytest.approx(0.022) and r.v == 0.22
    np.testing.assert_allclose(r.velocity, [0.22, 0.0])
    assert r.step(0.1, 0.0, DT) is False
    assert r.x == pytest.approx(0.032)


def test_robot_heading_is_wrapped():
    r = Robot(RobotConfig(), (0.0, 0.0, 3.1))
    r.step(0.0, 2.0, DT)
    assert r.theta == pytest.approx(3.3 - 2 * math.pi)


@pytest.mark.parametrize(("v", "w"), [(math.nan, 0.0), (0.1, math.inf), (-math.inf, 0.0), (0.0, math.nan)])
def test_non_finite_command_raises(v, w):
    r = Robot(RobotConfig(), (1.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        r.step(v, w, DT)
    np.testing.assert_array_equal(r.pose, [1.0, 1.0, 0.0])  # untouched


def test_world_reports_clipping():
    w = World(maps.open_room(10.0, 10.0), (5.0, 5.0, 0.0), Pedestrians.empty(), np.random.default_rng(0))
    w.step(0.1, 0.2)
    assert w.last_clipped is False
    w.step(0.5, 0.0)
    assert w.last_clipped is True
    assert w.robot.v == WorldConfig().robot.v_max
    w.step(0.1, -9.0)
    assert w.last_clipped is True and w.robot.w == -WorldConfig().robot.w_max
    w.step(0.0, 0.0)
    assert w.last_clipped is False
    with pytest.raises(ValueError, match="finite"):
        w.step(math.nan, 0.0)


def test_world_robot_drives_a_straight_line():
    w = World(maps.open_room(10.0, 10.0), (2.0, 5.0, 0.0), Pedestrians.empty(), np.random.default_rng(0))
    for _ in range(100):
        w.step(0.22, 0.0)
    np.testing.assert_allclose(w.robot.pose, [2.0 + 100 * 0.022, 5.0, 0.0], atol=1e-12)
    assert w.time == pytest.approx(10.0) and w.steps == 100
