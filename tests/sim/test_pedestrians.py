"""Tests for hybridnav.sim.pedestrians: type/state tables and social force sanity, run through a World."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridnav.sim import maps
from hybridnav.sim.geometry import point_segment_distances, points_in_polygon
from hybridnav.sim.pedestrians import (
    BODY_RADIUS,
    MOVING_STATES,
    SAFETY_RADIUS,
    STANDING_STATES,
    STATE_FACTOR,
    Pedestrians,
    PedType,
    SocialForceConfig,
    SocialState,
)
from hybridnav.sim.world import World, WorldConfig

DT = 0.1  # [s]
ROOM = maps.open_room(20.0, 10.0)
FAR = (19.0, 1.0, 0.0)  # a robot pose out of everyone's way


def make_world(
    peds: Pedestrians, the_map: maps.Map = ROOM, robot=FAR, seed: int = 0, behaviour: str = "attentive", **sf
) -> World:
    """A world with the crowd model's forces as such: everyone reacts to the robot (awareness: test_awareness.py)."""
    config = WorldConfig(social_force=SocialForceConfig(**sf))
    return World(the_map, robot, peds, np.random.default_rng(seed), config, crowd_behaviour=behaviour)


# ------------------------------------------------------------------ tables (DESIGN §4)
@pytest.mark.parametrize(
    ("kind", "state", "expected"),
    [
        (PedType.ADULT, SocialState.WALKING, 1.0 * 1.1),
        (PedType.CHILD, SocialState.RUNNING, 1.2 * 1.4),
        (PedType.ELDER, SocialState.TALKING, 1.5 * 0.6),
        (PedType.FORKLIFT, SocialState.DRIVING, 1.8 * 1.4),
        (PedType.SERVICEROBOT, SocialState.TALKING_AND_WALKING, 1.6 * 0.9),
        (PedType.RANDOMROBOT, SocialState.CLEARING_GOAL, 1.8 * 2.0),
        (PedType.ADULT, SocialState.REQUESTING_GUIDE, 1.0 * 0.5),
        (PedType.CHILD, SocialState.LISTENING, 1.2 * 0.8),
        (PedType.ELDER, SocialState.TELLING_STORY, 1.5 * 0.8),
        (PedType.ADULT, SocialState.GROUP_TALKING, 1.0 * 0.8),
        (PedType.ADULT, SocialState.FOLLOWING_GUIDE, 1.0 * 2.0),
        (PedType.CHILD, SocialState.REQUESTING_FOLLOWER, 1.2 * 2.0),
        (PedType.ELDER, SocialState.GUIDE_TO_GOAL, 1.5 * 2.0),
    ],
)
def test_safety_distance_is_radius_times_state_factor(kind, state, expected):
    peds = Pedestrians.create([[1.0, 1.0]], [0.3], [kind], [state])
    assert peds.safety_distance[0] == pytest.approx(expected, abs=1e-12)


def test_body_and_safety_radii_from_design():
    radii = {"ADULT": (1.0, 0.32), "CHILD": (1.2, 0.25), "ELDER": (1.5, 0.3)}
    radii |= {"FORKLIFT": (1.8, 0.7), "SERVICEROBOT": (1.6, 0.6), "RANDOMROBOT": (1.8, 0.4)}
    for name, (safety, body) in radii.items():
        assert SAFETY_RADIUS[PedType[name]] == safety
        assert BODY_RADIUS[PedType[name]] == body
    assert len(STATE_FACTOR) == len(SocialState) and len(SAFETY_RADIUS) == len(BODY_RADIUS) == len(PedType)


def test_state_sets_partition_the_states():
    assert STANDING_STATES | MOVING_STATES == set(SocialState)
    assert not STANDING_STATES & MOVING_STATES
    assert SocialState.TALKING in STANDING_STATES and SocialState.RUNNING in MOVING_STATES


def test_vectorised_safety_distance():
    kinds = [PedType.ADULT, PedType.CHILD, PedType.FORKLIFT]
    states = [SocialState.WALKING, SocialState.RUNNING, SocialState.DRIVING]
    peds = Pedestrians.create(np.zeros((3, 2)), [0.3] * 3, kinds, states)
    np.testing.assert_allclose(peds.safety_distance, [1.1, 1.2 * 1.4, 1.8 * 1.4])
    np.testing.assert_array_equal(peds.radius, [0.32, 0.25, 0.70])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"speed": [-0.1]}, "speed"),
        ({"kind": [6]}, "kind"),
        ({"state": [15]}, "state"),
        ({"group": [1]}, "group"),
    ],
)
def test_pedestrians_validation_names_the_field(kwargs, field):
    args = {"pos": [[0.0, 0.0]], "speed": [0.3], "kind": [0], "state": [0]} | kwargs
    with pytest.raises(ValueError, match=field):
        Pedestrians.create(**args)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"tau": 0.0}, "tau"), ({"out_of_view_weight": 1.5}, "out_of_view_weight"), ({"v_max_factor": 0.9}, "v_max")],
)
def test_social_force_config_validation(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SocialForceConfig(**kwargs)


# ------------------------------------------------------------------ a lone walker
@pytest.mark.parametrize(("speed", "kind"), [(0.3, PedType.ADULT), (1.0, PedType.CHILD), (1.34, PedType.ELDER)])
def test_lone_pedestrian_walks_to_its_goal_at_its_desired_speed(speed, kind):
    start, goal = np.array([3.0, 5.0]), np.array([17.0, 5.0])
    peds = Pedestrians.create([start], [speed], [kind], [SocialState.WALKING], goal=[goal])
    w = make_world(peds)
    track, arrived_at = [start.copy()], None
    for k in range(int(2.0 * 14.0 / speed / DT)):
        w.step(0.0, 0.0)
        track.append(w.peds.pos[0].copy())
        if not np.array_equal(w.peds.goal[0], goal):  # the world gives a new waypoint on arrival
            arrived_at = k + 1
            break
    assert arrived_at is not None, "never reached its waypoint"
    track = np.array(track)
    assert np.linalg.norm(track[-1] - goal) < SocialForceConfig().goal_radius
    # Straight line: no sideways drift in an empty room.
    assert np.abs(track[:, 1] - 5.0).max() < 1e-9
    # Mean speed on the straight part (after the relaxation, before the slow-down) is the desired speed.
    speeds = np.linalg.norm(np.diff(track, axis=0), axis=1) / DT
    x = track[1:, 0]
    straight = (x > start[0] + 1.0) & (x < goal[0] - 1.0)
    assert speeds[straight].mean() == pytest.approx(speed, rel=0.1)
    assert speeds.max() <= SocialForceConfig().v_max_factor * max(speed, 0.5) + 1e-9
    # Arrival time: the distance to the goal circle at the desired speed, plus a few relaxation times.
    sf = SocialForceConfig()
    assert (14.0 - sf.goal_radius) / speed <= arrived_at * DT <= (14.0 - sf.goal_radius) / speed + 6 * sf.tau


def test_controlled_pedestrian_keeps_its_waypoint_and_stops_there():
    peds = Pedestrians.create([[3.0, 5.0]], [0.5], [0], [SocialState.WALKING], goal=[[8.0, 5.0]])
    peds.controlled[:] = True
    w = make_world(peds)
    for _ in range(300):
        w.step(0.0, 0.0)
    np.testing.assert_array_equal(w.peds.goal[0], [8.0, 5.0])
    assert np.linalg.norm(w.peds.pos[0] - [8.0, 5.0]) < 1e-3
    assert np.linalg.norm(w.peds.vel[0]) < 1e-3


# ------------------------------------------------------------------ two walkers head-on
@pytest.mark.parametrize("speed", [0.3, 0.6, 1.0])
@pytest.mark.parametrize("kinds", [(PedType.ADULT, PedType.ADULT), (PedType.CHILD, PedType.FORKLIFT)])
@pytest.mark.parametrize("offset", [0.01, -0.003])
def test_head_on_walkers_never_overlap_and_pass(speed, kinds, offset):
    a, b = np.array([4.0, 5.0]), np.array([16.0, 5.0 + offset])
    peds = Pedestrians.create([a, b], [speed, speed], kinds, [SocialState.WALKING] * 2, goal=[b, a])
    peds.controlled[:] = True  # keep their waypoints: each walks to the other's start
    w = make_world(peds)
    rsum = w.peds.radius.sum()
    gaps = []
    # A symmetric social force model stalls face to face until the tiny offset
    # grows into a sidestep (no fluctuation term): allow 4.5 times the free walking time.
    for _ in range(int(4.5 * 12.0 / speed / DT)):
        w.step(0.0, 0.0)
        p = w.peds.pos
        gaps.append(np.linalg.norm(p[0] - p[1]) - rsum)
    assert min(gaps) > 0.0
    p = w.peds.pos
    assert p[0, 0] > p[1, 0] + 5.0  # they got past each other
    assert np.linalg.norm(p[0] - b) < 0.5 and np.linalg.norm(p[1] - a) < 0.5


# ------------------------------------------------------------------ walls hold
def wedge_map(angle_deg: float) -> tuple[maps.Map, np.ndarray]:
    """A room with an acute V (a concave corner of ``angle_deg``) opening upwards from (10, 1)."""
    a = math.radians(angle_deg)
    apex = np.array([10.0, 1.0])
    ends = [
        apex + 8.0 * np.array([math.cos(math.pi / 2 + s * a / 2), math.sin(math.pi / 2 + s * a / 2)]) for s in (-1, 1)
    ]
    segs = np.vstack([maps.open_room(20.0, 10.0).segments, [[*apex, *ends[0]], [*apex, *ends[1]]]])
    return maps.Map(f"wedge {angle_deg:g}", (0.0, 0.0, 20.0, 10.0), segs), apex


def l_room() -> maps.Map:
    """An L-shaped room: a reflex (inner) corner at (6, 4) and five convex ones."""
    v = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [6.0, 4.0], [6.0, 8.0], [0.0, 8.0]])
    solid = np.array([[6.0, 4.0], [10.0, 4.0], [10.0, 8.0], [6.0, 8.0]])
    from hybridnav.sim.geometry import polygon_segments

    return maps.Map("L", (0.0, 0.0, 10.0, 8.0), polygon_segments(v), polygons=(solid,))


WALL_MAPS = {
    "open": maps.open_room(6.0, 4.0),
    "station": maps.station(),
    "L": l_room(),
    "wedge20": wedge_map(20.0)[0],
    "wedge60": wedge_map(60.0)[0],
}


def assert_outside_everything(the_map: maps.Map, pos: np.ndarray, radius: np.ndarray) -> None:
    if len(the_map.segments):
        d = point_segment_distances(pos, the_map.segments)
        assert np.all(d >= radius[:, None] - 1e-9), f"wall penetration {np.min(d - radius[:, None])}"
    if len(the_map.circles):
        d = np.linalg.norm(pos[:, None] - the_map.circles[None, :, :2], axis=-1)
        assert np.all(d >= the_map.circles[None, :, 2] + radius[:, None] - 1e-9), "inside a pillar"
    for poly in the_map.polygons:
        assert not points_in_polygon(pos, poly).any(), "inside a solid polygon"
    xmin, ymin, xmax, ymax = the_map.bounds
    assert np.all((pos >= [xmin, ymin]) & (pos <= [xmax, ymax])), "left the map"


def targets(the_map: maps.Map) -> np.ndarray:
    """Points to push towards: pillar centres, polygon centroids, wall midpoints and corners."""
    pts = [the_map.circles[:, :2]] + [poly.mean(axis=0)[None] for poly in the_map.polygons]
    pts += [0.5 * (the_map.segments[:, :2] + the_map.segments[:, 2:]), the_map.segments[:, :2]]
    return np.vstack(pts)


@settings(max_examples=150, deadline=None)
@given(
    map_name=st.sampled_from(sorted(WALL_MAPS)),
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(list(PedType)),
    push=st.sampled_from([5.0, 50.0, 500.0, 1e4]),
    jitter=st.floats(-1.2, 1.2),
)
def test_pedestrian_pushed_into_walls_stays_outside(map_name, seed, kind, push, jitter):
    the_map = WALL_MAPS[map_name]
    rng = np.random.default_rng(seed)
    r = BODY_RADIUS[kind]
    target = targets(the_map)[rng.integers(len(targets(the_map)))]
    # Start on free ground near the target (or anywhere free, if there is no room near it).
    cand = target + rng.uniform(-2.5, 2.5, (400, 2))
    cand = cand[the_map.is_free(cand, r + 1e-6)]
    start = cand[0] if len(cand) else the_map.sample_free(rng, 1, r + 1e-6)[0]
    peds = Pedestrians.create([start], [rng.choice([0.3, 1.0])], [kind], [SocialState.WAITING])
    w = make_world(peds, the_map, robot=(-50.0, -50.0, 0.0))
    base = math.atan2(*(target - start)[::-1]) + jitter
    for _ in range(40):
        ang = base + rng.normal(0.0, 0.2)
        w.step(0.0, 0.0, extra_acc=push * np.array([[math.cos(ang), math.sin(ang)]]))
        assert_outside_everything(the_map, w.peds.pos, w.peds.radius)


@pytest.mark.parametrize("angle_deg", [15.0, 30.0, 60.0, 90.0])
def test_crowd_squeezed_into_an_acute_corner_stays_outside(angle_deg):
    the_map, apex = wedge_map(angle_deg)
    rng = np.random.default_rng(int(angle_deg))
    a = math.radians(angle_deg)
    # Six bodies stacked up the V's axis, each with room, pushed hard into the apex.
    kinds = rng.choice(list(PedType), 6)
    h = np.cumsum(BODY_RADIUS[kinds] / math.sin(a / 2) + 0.3 + 2 * BODY_RADIUS[kinds])
    pos = apex + np.column_stack([np.zeros(6), h])
    pos = pos[pos[:, 1] < 9.0]
    peds = Pedestrians.create(pos, [0.3] * len(pos), kinds[: len(pos)], [SocialState.WAITING] * len(pos))
    w = make_world(peds, the_map, robot=(1.0, 9.0, 0.0))
    for _ in range(100):
        w.step(0.0, 0.0, extra_acc=np.tile([0.0, -300.0], (len(pos), 1)) + rng.normal(0, 50, (len(pos), 2)))
        assert_outside_everything(the_map, w.peds.pos, w.peds.radius)


def test_pedestrians_pushed_into_the_station_corner_and_office():
    st_map = maps.station()
    office = st_map.polygons[0]
    pos = np.array([[11.0, 6.0], [17.0, 6.2], [14.0, 4.0], [14.0, 8.3], [1.0, 1.0], [1.5, 13.0], [4.0, 3.0]])
    kinds = [0, 3, 4, 1, 3, 2, 0]
    peds = Pedestrians.create(pos, [0.3] * 7, kinds, [SocialState.WAITING] * 7)
    w = make_world(peds, st_map, robot=(28.0, 2.0, 0.0))
    towards = np.vstack([np.tile(office.mean(axis=0), (4, 1)), [[0.0, 0.0], [0.0, 14.0], [4.0, 4.0]]])
    for _ in range(80):
        d = towards - w.peds.pos
        acc = 1000.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
        w.step(0.0, 0.0, extra_acc=acc)
        assert_outside_everything(st_map, w.peds.pos, w.peds.radius)


def test_pedestrian_pressed_against_a_slanted_wall_slides_along_it():
    # Contact must not freeze a body: pushed obliquely, it slides along the wall.
    a = np.array([2.0, 2.0])
    t = np.array([math.cos(0.6), math.sin(0.6)])
    n = np.array([t[1], -t[0]])
    segs = np.vstack([maps.open_room(20.0, 20.0).segments, [[*a, *(a + 15.0 * t)]]])
    the_map = maps.Map("slant", (0.0, 0.0, 20.0, 20.0), segs)
    peds = Pedestrians.create([a + 3.0 * t + 0.33 * n], [0.3], [0], [SocialState.WAITING])
    w = make_world(peds, the_map)
    acc = (30.0 * (0.8 * t - 0.6 * n))[None]
    for _ in range(30):
        w.step(0.0, 0.0, extra_acc=acc)
        assert_outside_everything(the_map, w.peds.pos, w.peds.radius)
    along = float(np.dot(w.peds.pos[0] - a, t))
    assert along > 3.0 + 1.0
    assert point_segment_distances(w.peds.pos, segs[-1:])[0, 0] == pytest.approx(0.32, abs=1e-6)


# ------------------------------------------------------------------ groups, standing, the robot
def test_group_stays_together():
    pos = [[3.0, 3.0], [3.0, 4.0], [4.0, 3.0], [4.0, 4.0]]
    speeds = [0.25, 0.3, 0.35, 0.4]  # different desired speeds would spread them out without cohesion

    def max_spread(group_strength: float) -> float:
        peds = Pedestrians.create(
            pos, speeds, [0, 0, 0, 1], [SocialState.GROUP_WALKING] * 4, goal=[[17.0, 8.0]] * 4, group=[0] * 4
        )
        w = make_world(peds, group_strength=group_strength)
        spread = 0.0
        for _ in range(800):
            w.step(0.0, 0.0)
            p = w.peds.pos
            spread = max(spread, float(np.linalg.norm(p - p.mean(axis=0), axis=1).max()))
        return spread

    together = max_spread(1.0)
    assert together < 2.0
    assert max_spread(0.0) > together + 1.0


def test_group_members_get_one_new_waypoint():
    pos = [[3.0, 3.0], [3.0, 4.0], [4.0, 3.5]]
    peds = Pedestrians.create(
        pos, [0.5] * 3, [0] * 3, [SocialState.GROUP_WALKING] * 3, goal=[[6.0, 3.5]] * 3, group=[0] * 3
    )
    w = make_world(peds)
    for _ in range(300):
        w.step(0.0, 0.0)
        if not np.array_equal(w.peds.goal[0], [6.0, 3.5]):
            break
    assert not np.array_equal(w.peds.goal[0], [6.0, 3.5])
    assert np.all(w.peds.goal == w.peds.goal[0])


def test_standing_talkers_hold_their_spots():
    ang = np.arange(5) * 2 * np.pi / 5
    spots = np.column_stack([10.0 + 1.2 * np.cos(ang), 5.0 + 1.2 * np.sin(ang)])
    peds = Pedestrians.create(spots, [0.3] * 5, [0, 1, 2, 0, 0], [SocialState.GROUP_TALKING] * 5, group=[0] * 5)
    w = make_world(peds)
    for _ in range(300):
        w.step(0.0, 0.0)
    settled = w.peds.pos.copy()
    for _ in range(300):
        w.step(0.0, 0.0)
    # They lean a little apart (the ring is tighter than their comfort), then stand still.
    assert np.linalg.norm(w.peds.pos - spots, axis=1).max() < 0.3
    assert np.linalg.norm(w.peds.pos - settled, axis=1).max() < 1e-3
    np.testing.assert_array_equal(w.peds.goal, spots)
    assert np.all(w.peds.state == SocialState.GROUP_TALKING)


def test_lone_standing_pedestrian_does_not_move():
    peds = Pedestrians.create([[5.0, 5.0]], [0.3], [0], [SocialState.TALKING])
    w = make_world(peds)
    for _ in range(100):
        w.step(0.0, 0.0)
    np.testing.assert_array_equal(w.peds.pos, [[5.0, 5.0]])


def test_talk_timer_ends_and_they_walk_on():
    peds = Pedestrians.create(
        [[5.0, 5.0], [6.2, 5.0]], [0.3] * 2, [0] * 2, [SocialState.GROUP_TALKING] * 2, group=[0, 0], timer=[1.0, 1.0]
    )
    w = make_world(peds)
    for _ in range(9):
        w.step(0.0, 0.0)
    assert np.all(w.peds.state == SocialState.GROUP_TALKING)
    for _ in range(2):
        w.step(0.0, 0.0)
    assert np.all(w.peds.state == SocialState.GROUP_WALKING)
    assert np.all(np.isinf(w.peds.timer))
    assert np.all(w.peds.goal == w.peds.goal[0]) and not np.allclose(w.peds.goal[0], [5.0, 5.0])


def robot_pass(robot_factor: float) -> tuple[np.ndarray, float]:
    """A robot drives along y = 5 past a pedestrian waiting 0.8 m from its path."""
    peds = Pedestrians.create([[5.0, 5.8]], [0.3], [PedType.ADULT], [SocialState.WAITING])
    w = make_world(peds, robot=(2.0, 5.0, 0.0), robot_factor=robot_factor)
    track, min_gap = [], np.inf
    for _ in range(200):
        w.step(0.22, 0.0)
        track.append(w.peds.pos[0].copy())
        min_gap = min(min_gap, w.clearances()[0])
    return np.array(track), min_gap


def test_pedestrians_avoid_the_robot():
    track, min_gap = robot_pass(SocialForceConfig().robot_factor)
    assert track[:, 1].max() > 5.8 + 0.3  # pushed away from the robot's path
    assert np.all(track[:, 1] >= 5.8 - 1e-6)  # never towards it
    assert min_gap > 0.18 + 0.2  # kept more than its standing distance
    # Without the robot force the robot is invisible to it.
    track0, min_gap0 = robot_pass(0.0)
    np.testing.assert_array_equal(track0, np.tile([5.0, 5.8], (len(track0), 1)))
    assert min_gap0 == pytest.approx(0.8 - 0.62, abs=1e-3)


def test_robot_repels_more_than_a_pedestrian():
    # The same standing bodies at the same centre distance: the robot pushes robot_factor times harder.
    dist = 1.2  # [m]

    def first_step_push(by_robot: bool) -> float:
        pos = [[5.0, 5.0]] + ([] if by_robot else [[5.0, 5.0 - dist]])
        peds = Pedestrians.create(pos, [0.3] * len(pos), [PedType.ADULT] * len(pos), [SocialState.WAITING] * len(pos))
        w = make_world(peds, robot=(5.0, 5.0 - dist, 0.0) if by_robot else FAR)
        w.step(0.0, 0.0)
        return float(w.peds.vel[0, 1])

    by_robot, by_ped = first_step_push(True), first_step_push(False)
    assert by_robot > 0 and by_ped > 0
    # Radii sums: 0.32 + 0.3 (robot) against 0.32 + 0.32 (pedestrian), decay 0.3 m.
    expected = SocialForceConfig().robot_factor * math.exp((0.62 - 0.64) / 0.3)
    assert by_robot / by_ped == pytest.approx(expected, rel=0.02)
