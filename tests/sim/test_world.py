"""Tests for hybridnav.sim.world: collision detection on hand-made cases, stepping and sensing."""

from __future__ import annotations

import numpy as np
import pytest

from hybridnav.sim import maps
from hybridnav.sim.lidar import LidarConfig
from hybridnav.sim.pedestrians import Pedestrians, PedType, SocialState
from hybridnav.sim.world import Collision, World, WorldConfig, robot_clearance

ROBOT_R = 0.3  # [m] default robot radius
ADULT_R = 0.32  # [m]


def still_peds(pos, kinds=None) -> Pedestrians:
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    kinds = [PedType.ADULT] * len(pos) if kinds is None else kinds
    return Pedestrians.create(pos, [0.3] * len(pos), kinds, [SocialState.WAITING] * len(pos))


def world_at(pose, peds=None, the_map=None, **config) -> World:
    return World(
        the_map or maps.open_room(10.0, 10.0),
        pose,
        peds if peds is not None else Pedestrians.empty(),
        np.random.default_rng(0),
        WorldConfig(**config),
    )


# ------------------------------------------------------------------ collisions
def test_clear_is_none():
    w = world_at((5.0, 5.0, 0.0), still_peds([[6.0, 5.0], [2.0, 2.0]]))
    assert w.collision is None
    ped_gap, ped_i, static_gap, kind, _ = w.clearances()
    assert ped_gap == pytest.approx(1.0 - ROBOT_R - ADULT_R) and ped_i == 0
    assert static_gap == pytest.approx(5.0 - ROBOT_R) and kind == 0


def test_overlapping_a_pedestrian():
    peds = still_peds([[1.0, 1.0], [8.0, 8.0], [5.5, 5.0]], kinds=[PedType.ADULT, PedType.CHILD, PedType.ADULT])
    w = world_at((5.0, 5.0, 0.0), peds)
    assert w.collision == Collision("pedestrian", 2, pytest.approx(0.5 - ROBOT_R - ADULT_R))
    assert w.collision.gap < 0


def test_pedestrian_radius_by_type():
    # A forklift (0.7 m) at 0.9 m overlaps; an adult at the same distance would not.
    w = world_at((5.0, 5.0, 0.0), still_peds([[5.9, 5.0]], kinds=[PedType.FORKLIFT]))
    assert w.collision is not None and w.collision.kind == "pedestrian"
    assert w.collision.gap == pytest.approx(0.9 - ROBOT_R - 0.7)
    assert world_at((5.0, 5.0, 0.0), still_peds([[5.9, 5.0]])).collision is None


def test_touching_a_wall_names_the_segment():
    room = maps.open_room(10.0, 10.0)  # segments: bottom, right, top, left
    cases = [((5.0, 0.25), 0), ((9.8, 5.0), 1), ((5.0, 9.71), 2), ((0.1, 5.0), 3)]
    for (x, y), index in cases:
        c = world_at((x, y, 0.0), the_map=room).collision
        assert c is not None and c.kind == "wall" and c.index == index
        expected = min(x, y, 10.0 - x, 10.0 - y) - ROBOT_R
        assert c.gap == pytest.approx(expected)


def test_in_a_corner_reports_the_nearer_wall():
    c = world_at((0.1, 0.2, 0.0)).collision
    assert c is not None and c.kind == "wall" and c.index == 3 and c.gap == pytest.approx(0.1 - ROBOT_R)


def test_exact_contact_is_not_a_collision():
    assert world_at((ROBOT_R, 5.0, 0.0)).collision is None
    assert world_at((ROBOT_R - 1e-9, 5.0, 0.0)).collision is not None


def test_hitting_a_pillar_is_an_obstacle():
    station = maps.station()
    k = 5
    px, py, pr = station.circles[k]
    c = world_at((px + pr + ROBOT_R - 0.1, py, 0.0), the_map=station).collision
    assert c == Collision("obstacle", k, pytest.approx(-0.1))


def test_hitting_the_office_is_a_wall_segment():
    station = maps.station()
    office_first = len(station.segments) - 4  # the office's edges come last
    np.testing.assert_array_equal(station.segments[office_first], [12.0, 5.0, 16.0, 5.0])
    c = world_at((14.0, 4.8, 0.0), the_map=station).collision
    assert c == Collision("wall", office_first, pytest.approx(0.2 - ROBOT_R))


@pytest.mark.parametrize(
    ("ped_x", "wall_gap", "expected_kind"),
    [(5.0 + 0.52, 0.05, "pedestrian"), (5.0 + 0.6, 0.2, "wall")],
)
def test_both_reports_the_nearer(ped_x, wall_gap, expected_kind):
    # Robot 0.3 - wall_gap from the bottom wall and overlapping a pedestrian on its right.
    y = ROBOT_R - wall_gap
    w = world_at((5.0, y, 0.0), still_peds([[ped_x, y]]))
    ped_gap = ped_x - 5.0 - ROBOT_R - ADULT_R
    assert ped_gap < 0
    assert w.collision is not None and w.collision.kind == expected_kind
    assert w.collision.gap == pytest.approx(min(ped_gap, -wall_gap))


def test_pedestrian_and_pillar_the_nearer_wins():
    station = maps.station()
    px, py, pr = station.circles[0]
    x = px + pr + ROBOT_R - 0.05  # 0.05 into the pillar
    w = world_at((x, py, 0.0), still_peds([[x + 0.5, py]]), the_map=station)  # 0.12 into the pedestrian
    assert w.collision == Collision("pedestrian", 0, pytest.approx(0.5 - ROBOT_R - ADULT_R))
    w = world_at((x, py, 0.0), still_peds([[x + 0.6, py]]), the_map=station)  # 0.02 into the pedestrian
    assert w.collision == Collision("obstacle", 0, pytest.approx(-0.05))


def test_robot_clearance_on_empty_inputs():
    empty2, empty3, empty4 = np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, 4))
    ped_gap, ped_i, static_gap, kind, static_i = robot_clearance(0.0, 0.0, 0.3, empty2, np.zeros(0), empty3, empty4)
    assert ped_gap == np.inf and ped_i == -1 and static_gap == np.inf and kind == -1 and static_i == -1


def test_step_returns_the_collision():
    w = world_at((5.0, 0.5, -np.pi / 2))
    assert w.step(0.22, 0.0) is None  # 0.478 m to the wall: clear
    for _ in range(20):
        c = w.step(0.22, 0.0)
        if c is not None:
            break
    assert c is not None and c.kind == "wall" and c.index == 0 and w.collision is c


# ------------------------------------------------------------------ stepping and sensing
def test_time_and_steps():
    w = world_at((5.0, 5.0, 0.0))
    for _ in range(7):
        w.step(0.0, 0.0)
    assert w.steps == 7 and w.time == pytest.approx(0.7)


def test_scan_is_recomputed_each_step():
    w = world_at((5.0, 5.0, 0.0))
    first = w.scan()
    assert first[0] == pytest.approx(5.0)
    w.step(0.22, 0.0)
    assert w.scan()[0] == pytest.approx(5.0 - 0.022)


def test_pedestrians_do_not_push_the_robot():
    w = world_at((5.0, 5.0, 0.0), still_peds([[5.7, 5.0]]))
    w.step(0.0, 0.0)
    np.testing.assert_array_equal(w.robot.pose, [5.0, 5.0, 0.0])


def test_extra_acc_moves_the_pedestrian():
    w = world_at((1.0, 1.0, 0.0), still_peds([[5.0, 5.0]]))
    w.step(0.0, 0.0, extra_acc=np.array([[1.0, 0.0]]))
    assert w.peds.pos[0, 0] > 5.0 and w.peds.pos[0, 1] == pytest.approx(5.0)


def crowd_world(noise_std: float) -> World:
    rng = np.random.default_rng(7)
    room = maps.open_room(8.0, 8.0)
    pos = np.array([[2.0, 2.0], [6.0, 2.0], [2.0, 6.0], [6.0, 6.0], [4.0, 6.5]])
    goals = rng.uniform(1.0, 7.0, (5, 2))
    peds = Pedestrians.create(pos, [0.6] * 5, [0] * 5, [SocialState.WALKING] * 5, goal=goals)
    return World(
        room, (4.0, 4.0, 0.0), peds, np.random.default_rng(3), WorldConfig(lidar=LidarConfig(noise_std=noise_std))
    )


@pytest.mark.parametrize("noise_std", [0.0, 0.05])
def test_scanning_does_not_change_the_crowd(noise_std):
    """The lidar is an observation: scanning at some steps and not others leaves the episode unchanged."""
    watched, unwatched = crowd_world(noise_std), crowd_world(noise_std)
    arrivals = 0
    for k in range(600):
        if k % 3 == 0:
            watched.scan()
        goals = watched.peds.goal.copy()
        watched.step(0.0, 0.0)
        unwatched.step(0.0, 0.0)
        arrivals += int(np.any(watched.peds.goal != goals))
        np.testing.assert_array_equal(watched.peds.pos, unwatched.peds.pos)
    assert arrivals >= 3  # new waypoints were drawn while scanning


def test_noisy_scans_are_reproducible():
    a, b = crowd_world(0.05), crowd_world(0.05)
    for _ in range(20):
        a.step(0.1, 0.1)
        b.step(0.1, 0.1)
        np.testing.assert_array_equal(a.scan(), b.scan())
    clean = crowd_world(0.0)
    for _ in range(20):
        clean.step(0.1, 0.1)
    assert not np.array_equal(a.scan(), clean.scan())
    assert np.abs(a.scan() - clean.scan()).max() < 0.5
