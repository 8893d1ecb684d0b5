"""Generated indoor maps (hybridnav.sim.indoor) and routes through their doors (hybridnav.sim.routing)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.sim import catalog, maps
from hybridnav.sim.clearance import ClearanceGrid, label_components
from hybridnav.sim.geometry import point_segment_distances
from hybridnav.sim.indoor import ROBOT_CLEARANCE, indoor
from hybridnav.sim.pedestrians import Pedestrians, PedType, SocialState
from hybridnav.sim.routing import Waypoints, in_clear_view, router
from hybridnav.sim.world import World


def components(the_map: maps.Map, clearance: float) -> int:
    grid = ClearanceGrid.from_map(the_map, 0.1, clearance + 0.1)
    return int(label_components(grid.free_mask(clearance)).max())


@pytest.mark.parametrize("seed", range(40))
def test_generated_maps_are_connected_for_the_robot_and_have_walls_inside(seed):
    m = indoor(seed)
    assert components(m, ROBOT_CLEARANCE) == 1
    assert len(m.segments) > 4  # more than the outer box
    assert m.name == f"indoor 20x20 #{seed}"
    # Deterministic per seed, different across seeds.
    np.testing.assert_array_equal(indoor(seed).segments, m.segments)
    assert not np.array_equal(indoor(seed + 1000).segments, m.segments)


def test_doors_are_one_to_two_metres_wide():
    # Gaps along straight interior walls: measure on 30 maps the free widths where walls leave an opening.
    widths = []
    for seed in range(30):
        m = indoor(seed)
        inner = m.segments[4 : len(m.segments) - 4 * len(m.polygons)]
        for horizontal in (True, False):
            a, b = (1, 0) if horizontal else (0, 1)  # a: the fixed coordinate, b: along the wall
            rows = inner[np.isclose(inner[:, a], inner[:, a + 2])]
            for level in np.unique(np.round(rows[:, a], 9)):
                on = rows[np.isclose(rows[:, a], level)]
                spans = sorted((min(s[b], s[b + 2]), max(s[b], s[b + 2])) for s in on)
                for (_, end), (start, _) in itertools.pairwise(spans):
                    if start - end > 1e-6:
                        widths.append(start - end)
    widths = np.array(widths)
    assert len(widths) > 30
    # Crossing walls can leave larger openings (a corridor end); every door itself is 1–2 m.
    assert widths.min() >= 1.0 - 1e-9
    assert np.mean((widths >= 1.0) & (widths <= 2.0 + 1e-9)) > 0.8


def test_sizes_and_seeds_are_validated():
    with pytest.raises(ValueError, match=r"indoor map width=5.0 is invalid; allowed: a size in \[8, 60\] m"):
        indoor(0, 5.0, 20.0)
    with pytest.raises(ValueError, match=r"height=1000"):
        indoor(0, 20.0, 1000)
    with pytest.raises(ValueError, match=r"seed=-1"):
        indoor(-1)
    assert catalog.get("indoor 12x30", seed=3).bounds == (0.0, 0.0, 12.0, 30.0)


def test_scenarios_draw_a_new_layout_per_seed_with_free_start_and_goal():
    names = set()
    for seed in range(20):
        sc = scenarios.make("crowd", seed=seed, n_pedestrians=15, map="indoor")
        names.add(sc.map.name)
        assert sc.map.is_free(sc.start[:2], 0.3)[0] and sc.map.is_free(sc.goal, 0.3)[0]
        # Start and goal are joined: both in the robot's one free region.
        grid = ClearanceGrid.from_map(sc.map, 0.1, ROBOT_CLEARANCE + 0.1)
        labels = label_components(grid.free_mask(ROBOT_CLEARANCE))
        i, j = grid.cells(np.array([sc.start[:2], sc.goal]))
        assert labels[i[0], j[0]] == labels[i[1], j[1]] == 1
        # The same seed gives the same layout.
        assert scenarios.make("crowd", seed=seed, n_pedestrians=15, map="indoor").map.name == sc.map.name
    assert len(names) == 20


def test_routes_go_through_doors_and_keep_the_body_clear_of_walls():
    m = maps.station()
    r = router(m, 0.32)
    a, b = np.array([5.0, 5.0]), np.array([25.0, 18.0])  # hall to the platform, behind the wall at y = 14
    assert not in_clear_view(m, a, b, 0.32)
    route = r.route(a, b)
    assert route is not None and np.allclose(route[-1], b)
    points = np.vstack([a, route])
    dense = np.vstack([p + np.linspace(0, 1, 2000)[:, None] * (q - p) for p, q in itertools.pairwise(points)])
    assert np.min(point_segment_distances(dense, m.segments)) >= 0.32 - 1e-9
    crossing = dense[np.abs(dense[:, 1] - 14.0) < 0.05]
    assert len(crossing) and np.all(np.min(np.abs(crossing[:, :1] - [5.0, 15.0, 25.0]), axis=1) < 0.8)
    # No way into a closed box.
    box = maps.Map("box", m.bounds, np.vstack([m.segments, [[0, 18, 3, 18], [3, 18, 3, 20]]]))
    assert router(box, 0.32).route(a, np.array([1.5, 19.0])) is None


def walk_home(the_map: maps.Map, start, destination, steps=3000, seed=0) -> float:
    """One walker sent to ``destination``; returns its final distance from it (it stops there)."""
    peds = Pedestrians.create([start], [0.3], [PedType.ADULT], [SocialState.WALKING], goal=[destination])
    w = World(the_map, (0.5, 0.5, 0.0), peds, np.random.default_rng(seed), crowd_behaviour="oblivious")
    best = np.inf
    for _ in range(steps):
        w.step(0.0, 0.0)
        best = min(best, float(np.linalg.norm(w.peds.pos[0] - destination)))
    return best


def test_walkers_reach_destinations_behind_walls():
    assert walk_home(maps.station(), [5.0, 5.0], np.array([25.0, 18.0])) < 0.5
    m = indoor(7)
    rng = np.random.default_rng(1)
    reached = 0
    for _ in range(5):
        a, b = m.sample_free(rng, 2, 0.5)
        reached += walk_home(m, a, b, steps=1500) < 0.5
    assert reached >= 4


def test_guiding_vip_walks_around_a_wall_to_its_robot():
    # The robot waits behind the station's wall; its VIP, following it, finds the door instead of the wall.
    sc = scenarios.make(
        "random", seed=0, task="guiding", map="station", n_pedestrians=1, start=(12.0, 17.0, 0.0), goal=(27.0, 17.0)
    )
    from hybridnav.episode import Episode

    e = Episode(sc)
    vip = e.task.vip
    e.world.peds.pos[vip] = (15.0, 11.0)
    e.world.peds.state[vip] = SocialState.FOLLOWING_GUIDE
    e.task.started = True
    e.task._base_speed = 0.3
    for _ in range(600):
        e.task.update(e.world)
        e.world.step(0.0, 0.0, e.task.update(e.world))
    assert e.world.peds.pos[vip, 1] > 14.0  # through the door, on the robot's side


def crowd_stays_out_of_walls(seed: int, steps: int) -> None:
    """A crowd of 15 on the indoor floor of a scenario seed: no body ends a step inside a wall or pillar."""
    sc = scenarios.make("crowd", seed=seed, n_pedestrians=15, map="indoor")
    w = sc.build_world()
    m, r = w.map, w.peds.radius
    for _ in range(steps):
        w.step(0.15, 0.3)
        assert m.is_free(w.peds.pos, 0.0).all(), seed
        if len(m.segments):
            gap = point_segment_distances(w.peds.pos, m.segments).min(axis=1) - r
            assert gap.min() >= -1e-9, (seed, gap.min())
        if len(m.circles):
            d = (
                np.linalg.norm(w.peds.pos[:, None] - m.circles[None, :, :2], axis=-1)
                - m.circles[None, :, 2]
                - r[:, None]
            )
            assert d.min() >= -1e-9, (seed, d.min())


def test_no_pedestrian_ends_a_step_inside_a_wall_on_generated_floors():
    for seed in range(40):
        crowd_stays_out_of_walls(seed, 100)


@pytest.mark.slow
def test_no_pedestrian_ends_a_step_inside_a_wall_on_10000_generated_floors():
    for seed in range(10_000):
        crowd_stays_out_of_walls(seed, 50)


class PursuitPlanner:
    """Turn towards the target, drive when facing it: the target a :class:`Waypoints` gives, or the task's own."""

    def __init__(self, waypoints: bool):
        self.waypoints = waypoints

    def reset(self, info):
        self.route = Waypoints(info.map, info.robot.radius) if self.waypoints else None
        self.v_max, self.w_max = info.robot.v_max, info.robot.w_max

    def act(self, obs):
        from hybridnav.interface import Command

        x, y, th = obs.robot_pose
        target = obs.subgoal if self.route is None else self.route(obs.robot_pose[:2], obs.subgoal)
        err = (np.arctan2(target[1] - y, target[0] - x) - th + np.pi) % (2 * np.pi) - np.pi
        return Command(self.v_max * max(0.0, np.cos(err)) ** 4, float(np.clip(2.0 * err, -self.w_max, self.w_max)))


def test_waypoints_lead_a_robot_through_the_doors_of_generated_floors():
    from hybridnav.episode import run_episode

    outcomes = {True: [], False: []}
    for seed in range(10):
        for waypoints in outcomes:
            sc = scenarios.make("random", 10_000 + seed, task="navigation", map="indoor", n_pedestrians=0)
            outcomes[waypoints].append(run_episode(sc, PursuitPlanner(waypoints)).outcome)
    assert outcomes[True].count("success") >= 9, outcomes[True]
    assert outcomes[False].count("success") <= 2, outcomes[False]  # straight at the goal: into the walls


def test_waypoints_are_the_target_in_clear_view_and_a_visible_corner_behind_a_wall():
    m = maps.station()
    a, b = np.array([5.0, 5.0]), np.array([25.0, 18.0])
    way = Waypoints(m, 0.32)
    assert np.array_equal(way(a, np.array([8.0, 6.0])), [8.0, 6.0])
    corner = way(a, b)
    assert not np.array_equal(corner, b) and in_clear_view(m, a, corner, 0.32)
    assert np.array_equal(way(a, b + 0.5), corner)  # a target that moved less than REPLAN_DISTANCE keeps the route
    closed = maps.Map("box", m.bounds, np.vstack([m.segments, [[0, 18, 3, 18], [3, 18, 3, 20]]]))
    assert np.array_equal(Waypoints(closed, 0.32)(a, np.array([1.5, 19.0])), [1.5, 19.0])  # unreachable: the target
