"""The OMPL baselines: the clearance grid, global paths, the ``ompl`` planner and the ``ompl+<local>`` hybrid."""

from __future__ import annotations

import dataclasses
import itertools
import re
import time

import numpy as np
import pytest

from baselines.ompl.paths import OMPLPathPlanner, _MaskMotionValidator
from baselines.ompl.planner import OMPLGlobalPlanner, OMPLPlanner
from baselines.ompl.settings import ALGORITHMS, GlobalPlannerSettings, OMPLPlannerSettings, PathSettings
from hybridnav import run_episode, scenarios
from hybridnav.episode import Episode
from hybridnav.planners import Humans, ReferencePlanner, make_planner
from hybridnav.sim import catalog, maps
from hybridnav.sim.clearance import ClearanceGrid
from hybridnav.sim.geometry import polygon_segments
from hybridnav.sim.rosmap import write_ros_map
from hybridnav.tasks import TASKS

ROBOT_RADIUS = 0.3  # [m] the default robot
DOORS_X = (5.0, 15.0, 25.0)  # [m] door centres in the station's wall at y = 14 m (1.6 m wide)
STATION_START, STATION_GOAL = (2.5, 2.0), (27.5, 17.5)  # the station's fixed start and goal


@pytest.fixture(scope="module")
def station() -> maps.Map:
    return maps.station()


def dense(path: np.ndarray, step: float = 0.02) -> np.ndarray:
    """Points along a polyline every ``step`` [m] or closer, vertices included."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


def enclosed_map() -> maps.Map:
    """A 10 × 10 m room with a closed 3 × 3 m box of walls inside (no way in)."""
    room = maps.open_room(10.0, 10.0)
    box = np.array([[6.0, 6.0], [9.0, 6.0], [9.0, 9.0], [6.0, 9.0]])
    return maps.Map("enclosed", room.bounds, np.vstack([room.segments, polygon_segments(box)]))


# ------------------------------------------------------------------ settings
def test_settings_are_validated_with_the_field_and_what_is_allowed():
    with pytest.raises(ValueError, match=r"planner='rrt_magic'.*allowed: one of \['bitstar', 'informed_rrtstar'"):
        PathSettings(planner="rrt_magic")
    with pytest.raises(ValueError, match=r"time_limit=0.*> 0"):
        PathSettings(time_limit=0)
    with pytest.raises(ValueError, match=r"attempts=0"):
        PathSettings(attempts=0)
    with pytest.raises(ValueError, match=r"slow_distance=0.3.*stop_distance"):
        OMPLPlannerSettings(stop_distance=0.4, slow_distance=0.3)
    with pytest.raises(ValueError, match=r"waypoint_distance=-1"):
        GlobalPlannerSettings(waypoint_distance=-1)
    with pytest.raises(ValueError, match=r"'waypoint_distanse' is unknown; allowed: \[.*'waypoint_distance'"):
        OMPLPlanner(waypoint_distanse=1.0)
    with pytest.raises(ValueError, match=r"local=.*a Planner"):
        OMPLGlobalPlanner(local="reference")


def test_the_old_name_lookahead_is_refused_with_its_new_one(tmp_path):
    """OMPL's distance along the path was ``lookahead``, the agents' check's name: in Python and in a protocol table
    the old name is refused, on one line, naming ``waypoint_distance``."""
    from eval import protocol as protocols
    from eval.runner import usable_planners

    renamed = r"setting 'lookahead' was renamed 'waypoint_distance' .*; give waypoint_distance=2.0"
    for name in ("ompl", "ompl+reference"):
        with pytest.raises(ValueError, match=renamed):
            make_planner(name, lookahead=2.0)
    path = tmp_path / "old.toml"
    path.write_text(
        'name = "old"\nbase_seed = 1\ntimeout = 5.0\n'
        'planners = [{ name = "ompl+reference", label = "ompl-2m", lookahead = 2.0 }]\n'
        '[[cells]]\nlabel = "a"\nscenario = "random"\ntask = "navigation"\nepisodes = 1\n'
    )
    with pytest.raises(
        ValueError, match=f"^{re.escape(str(path))}: planner 'ompl-2m' of protocol 'old': OMPLGlobalPlanner {renamed}$"
    ):
        usable_planners(protocols.load(path), None)


def test_flat_settings_reach_the_path_settings():
    p = OMPLPlanner(planner="rrtstar", max_iterations=200, waypoint_distance=0.8)
    assert p.settings.path == PathSettings(planner="rrtstar", max_iterations=200)
    assert p.settings.waypoint_distance == 0.8
    g = make_planner("ompl+reference", attempts=1, waypoint_distance=1.5)
    assert isinstance(g, OMPLGlobalPlanner) and isinstance(g.local, ReferencePlanner)
    assert g.settings.path.attempts == 1 and g.settings.waypoint_distance == 1.5
    assert isinstance(make_planner("ompl"), OMPLPlanner)


def test_local_settings_reach_the_local_planner_of_a_composition():
    g = make_planner("ompl+reference", waypoint_distance=1.5, local={"turn_gain": 2.5, "stop_distance": 0.4})
    assert g.settings.waypoint_distance == 1.5
    assert g.local == ReferencePlanner(turn_gain=2.5, stop_distance=0.4)
    with pytest.raises(ValueError, match=r"'turn_gian' is unknown; allowed: \[.*'turn_gain'"):
        make_planner("ompl+reference", local={"turn_gian": 2.5})
    with pytest.raises(ValueError, match=r"'local' = 'rti' is invalid; allowed: a table of settings of the local"):
        make_planner("ompl+reference", local="rti")


# ------------------------------------------------------------------ grid maps
def test_ros_grid_maps_plan_through_their_gaps(tmp_path):
    """A 10 x 6 m occupancy grid with a wall at x = 5 m and a 1.2 m gap at y in [4, 5.2] m."""
    solid = np.zeros((60, 100), dtype=bool)
    solid[[0, -1], :] = True
    solid[:, [0, -1]] = True
    solid[:, 49:51] = True
    solid[40:52, 49:51] = False
    the_map = catalog.get(str(write_ros_map(tmp_path / "gap.yaml", solid, 0.1)))
    grid = ClearanceGrid.from_map(the_map, 0.05, 1.0)
    i, j = np.meshgrid(np.arange(0, grid.shape[0], 3), np.arange(0, grid.shape[1], 3))
    centres = grid.centres(i.ravel(), j.ravel())
    np.testing.assert_array_equal(grid.distance[i.ravel(), j.ravel()] >= 0.4, the_map.is_free(centres, 0.4))
    path = OMPLPathPlanner(the_map, ROBOT_RADIUS, seed=0).plan((2.0, 1.5), (8.0, 1.5))
    assert path is not None
    pts = dense(path)
    assert the_map.is_free(pts, ROBOT_RADIUS + 0.1).all()
    at_wall = pts[np.abs(pts[:, 0] - 5.0) < 0.1]
    assert np.all((at_wall[:, 1] > 4.0) & (at_wall[:, 1] < 5.2))


# ------------------------------------------------------------------ global paths
@pytest.mark.parametrize(
    "settings",
    [
        PathSettings(),
        PathSettings(planner="rrtstar", max_iterations=1500, time_limit=1.0, attempts=1),
        PathSettings(planner="informed_rrtstar", time_limit=0.1, attempts=1),
        PathSettings(planner="prm", time_limit=0.1, attempts=1),
        PathSettings(planner="bitstar", time_limit=0.1, attempts=1),
    ],
    ids=lambda s: s.planner,
)
def test_station_path_goes_through_a_door_and_keeps_clear(station, settings):
    paths = OMPLPathPlanner(station, ROBOT_RADIUS, settings, seed=1)
    path = paths.plan(STATION_START, STATION_GOAL)
    assert path is not None, paths.last_status
    np.testing.assert_allclose(path[0], STATION_START)
    np.testing.assert_allclose(path[-1], STATION_GOAL)
    pts = dense(path)
    assert station.is_free(pts, ROBOT_RADIUS + settings.margin - 0.03).all()
    # Where it crosses the wall at y = 14 m, it does so through a door.
    cross = np.flatnonzero(np.diff(np.sign(pts[:, 1] - 14.0)) != 0)
    assert len(cross) >= 1
    for k in cross:
        assert min(abs(pts[k, 0] - d) for d in DOORS_X) < 0.8 - ROBOT_RADIUS
    # Simplified: not much longer than the shortest way (through the door at x = 25, about 29.9 m).
    assert np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)) < 40.0


def test_path_planning_is_reproducible_and_fast_enough(station):
    a = OMPLPathPlanner(station, ROBOT_RADIUS, seed=3)
    first = [a.plan(STATION_START, STATION_GOAL) for _ in range(3)]
    OMPLPathPlanner(station, ROBOT_RADIUS, seed=99).plan(STATION_START, STATION_GOAL)  # other OMPL draws between
    b = OMPLPathPlanner(station, ROBOT_RADIUS, seed=3)
    for want in first:
        np.testing.assert_array_equal(b.plan(STATION_START, STATION_GOAL), want)
    assert len(a.times) == 3 and all(t > 0 for t in a.times)


def test_a_slow_machine_plans_the_same_path(monkeypatch):
    """A solve ends on its iteration budget, not the clock: 0.2 ms more per motion check, the same path.

    Behind a 1.05 m gap (5 cm wider than the robot's clearance) RRTConnect needs about 2,000 motion checks
    with this seed; slowed down, that is about 0.5 s. The clock alone (0.2 s, the setting before) cut it off.
    """
    room = maps.open_room(10.0, 10.0)
    wall = np.array([[5.0, 0.0, 5.0, 4.475], [5.0, 5.525, 5.0, 10.0]])
    the_map = maps.Map("gap", room.bounds, np.vstack([room.segments, wall]))

    def plan(settings: PathSettings) -> np.ndarray | None:
        return OMPLPathPlanner(the_map, ROBOT_RADIUS, settings, seed=2).plan((2.0, 2.0), (8.0, 8.0))

    fast = plan(PathSettings(attempts=1))
    assert fast is not None
    check = _MaskMotionValidator.checkMotion

    def slow(self, *args):
        time.sleep(2e-4)
        return check(self, *args)

    monkeypatch.setattr(_MaskMotionValidator, "checkMotion", slow)
    np.testing.assert_array_equal(plan(PathSettings(attempts=1)), fast)
    assert plan(PathSettings(attempts=1, time_limit=0.2, max_iterations=None)) is None


def test_no_path_when_the_goal_is_enclosed_or_inside_an_obstacle(station):
    paths = OMPLPathPlanner(station, ROBOT_RADIUS, seed=0)
    assert paths.plan(STATION_START, (14.0, 6.25)) is None  # inside the ticket office
    assert paths.plan(STATION_START, (9.0, 10.0)) is None  # inside a pillar
    assert "goal" in paths.last_status
    boxed = OMPLPathPlanner(enclosed_map(), ROBOT_RADIUS, seed=0)
    assert boxed.plan((2.0, 2.0), (7.5, 7.5)) is None
    assert boxed.times[-1] < 0.05  # found out from the grid's connectivity, without sampling
    # A goal just inside the margin of a wall is snapped to the nearest cell with the clearance.
    near_wall = boxed.plan((2.0, 2.0), (5.7, 2.0))
    assert near_wall is not None and np.linalg.norm(near_wall[-1] - (5.7, 2.0)) <= 0.5


def test_paths_keep_out_of_given_discs(station):
    paths = OMPLPathPlanner(maps.open_room(), ROBOT_RADIUS, seed=0)
    disc = np.array([[10.0, 10.0, 1.5]])
    path = paths.plan((5.0, 10.0), (15.0, 10.0), disc)
    assert path is not None
    assert np.linalg.norm(dense(path) - disc[0, :2], axis=1).min() >= 1.5
    # A disc that covers the start (or the goal) is left out: the robot is already there.
    assert paths.plan((5.0, 10.0), (15.0, 10.0), np.array([[5.2, 10.0, 1.0]])) is not None


# ------------------------------------------------------------------ the ompl planner
def _observation_with(episode: Episode, pos, vel, radius=0.32):
    obs = episode.observe()
    n = len(pos)
    humans = Humans(
        pos=np.asarray(pos, dtype=float).reshape(n, 2),
        vel=np.asarray(vel, dtype=float).reshape(n, 2),
        radius=np.full(n, radius),
        kind=np.zeros(n, dtype=np.int64),
        state=np.zeros(n, dtype=np.int64),
        safety_distance=np.full(n, 1.1),
        id=np.arange(n),
    )
    return dataclasses.replace(obs, humans=humans)


def test_ompl_stops_for_a_pedestrian_on_the_path_and_plans_around_it():
    sc = scenarios.make("random", seed=0, map="open", start=(5.0, 10.0, 0.0), goal=(15.0, 10.0), n_pedestrians=0)
    episode = Episode(sc)
    free = OMPLPlanner()
    free.reset(episode.info)
    cmd = free.act(episode.observe())
    assert cmd.v == pytest.approx(episode.info.robot.v_max) and abs(cmd.w) < 1e-6
    # A standing pedestrian on the path, forbidden to detour: the robot slows down, then stops.
    waits = OMPLPlanner(max_detour=1.0)
    waits.reset(episode.info)
    slow = waits.act(_observation_with(episode, [[6.6, 10.0]], [[0.0, 0.0]])).v  # surface gap 0.98 m
    assert 0.0 < slow < episode.info.robot.v_max
    obs = _observation_with(episode, [[5.9, 10.0]], [[0.0, 0.0]])  # surface gap 0.28 m
    assert waits.act(obs).v == 0.0
    assert waits.stats["static_fallback"] >= 1
    # ... allowed to, it plans a path around the pedestrian's disc.
    around = OMPLPlanner()
    around.reset(episode.info)
    around.act(obs)
    line = around._route.line.points
    assert np.linalg.norm(dense(line) - obs.humans.pos[0], axis=1).min() >= 0.32 + ROBOT_RADIUS + 0.2 - 0.01


def test_ompl_succeeds_without_pedestrians_in_the_open_room_and_the_station():
    for sc in (
        scenarios.make("random", seed=0, map="open", n_pedestrians=0),
        scenarios.make("random", seed=0, map="station", fixed=True, n_pedestrians=0),
    ):
        planner = make_planner("ompl")
        res = run_episode(sc, planner)
        assert res.outcome == "success", res.reason
        assert not res.trajectory["clipped"].any()
        assert planner.stats["no_path"] == 0


def test_no_path_makes_the_planner_wait_and_retry_without_crashing():
    sc = scenarios.make("random", seed=0, map=enclosed_map(), start=(2.0, 2.0, 0.0), goal=(7.5, 7.5), n_pedestrians=0)
    planner = OMPLPlanner(retry_period=1.0)
    res = run_episode(sc, planner, max_time=5.0)
    assert res.outcome == "timeout", res.reason
    assert np.all(res.trajectory["command"] == 0.0)
    assert planner.stats["no_path"] == 5  # at 0, 1, 2, 3, 4 s
    wrapped = make_planner("ompl+reference")
    res = run_episode(sc, wrapped, max_time=3.0)
    assert res.outcome == "timeout" and wrapped.stats["no_path"] >= 1


def test_ompl_stops_when_the_task_says_wait():
    sc = scenarios.make("random", seed=0, map="open", n_pedestrians=0)
    episode = Episode(sc)
    planner = OMPLPlanner()
    planner.reset(episode.info)
    obs = episode.observe()
    cmd = planner.act(dataclasses.replace(obs, subgoal=obs.robot_pose[:2].copy()))
    assert (cmd.v, cmd.w) == (0.0, 0.0)


# ------------------------------------------------------------------ ompl+<local>
def test_ompl_plus_reference_gets_through_the_station_where_reference_alone_may_not():
    sc = scenarios.make("random", seed=0, map="station", fixed=True, n_pedestrians=0)
    plain = run_episode(sc, make_planner("reference"))
    wrapped = make_planner("ompl+reference")
    res = run_episode(sc, wrapped)
    assert res.outcome == "success", f"{res.reason} (reference alone: {plain.outcome})"
    assert wrapped.stats["plans"] >= 1
    # The waypoints it handed on lie on the way: the robot went through the door at x = 25 m or x = 15 m.
    robot = res.trajectory["robot"]
    k = int(np.argmax(robot[:, 1] > 14.0))
    assert min(abs(robot[k, 0] - d) for d in DOORS_X) < 0.8 - ROBOT_RADIUS


def test_ompl_plus_hands_on_waypoints_and_passes_visible_subgoals_unchanged(station):
    sc = scenarios.make("random", seed=0, map="station", fixed=True, n_pedestrians=0)
    episode = Episode(sc)
    planner = OMPLGlobalPlanner(ReferencePlanner())
    planner.reset(episode.info)
    obs = episode.observe()
    local = planner.local_observation(obs)
    assert local is not obs
    assert np.linalg.norm(local.subgoal - obs.robot_pose[:2]) <= planner.settings.waypoint_distance + 1e-9
    np.testing.assert_array_equal(local.goal, obs.goal)
    near = dataclasses.replace(obs, subgoal=np.array([4.0, 3.0]))  # in plain sight
    assert planner.local_observation(near) is near
    wait = dataclasses.replace(obs, subgoal=obs.robot_pose[:2].copy())
    assert planner.local_observation(wait) is wait


# ------------------------------------------------------------------ all tasks, limits, determinism
@pytest.mark.parametrize("name", ["ompl", "ompl+reference"])
@pytest.mark.parametrize("task", TASKS)
def test_works_in_every_task_within_the_command_limits(name, task):
    sc = scenarios.make("random", seed=4, map="station", n_pedestrians=10, task=task)
    res = run_episode(sc, make_planner(name), max_time=30.0)
    assert res.outcome != "error", res.reason
    assert not res.trajectory["clipped"].any()  # the planner never asked for more than the robot can do


@pytest.mark.parametrize("name", ["ompl", "ompl+reference"])
def test_same_seed_same_trajectory(name):
    sc = scenarios.make("random", seed=7, map="station", n_pedestrians=15, task="guiding")
    first = run_episode(sc, make_planner(name), max_time=40.0)
    run_episode(scenarios.make("random", seed=8, map="station"), make_planner(name), max_time=5.0)  # OMPL draws between
    second = run_episode(sc, make_planner(name), max_time=40.0)
    np.testing.assert_array_equal(first.trajectory["robot"], second.trajectory["robot"])
    assert first.outcome == second.outcome


def test_every_algorithm_is_listed():
    assert sorted(ALGORITHMS) == ["bitstar", "informed_rrtstar", "prm", "rrtconnect", "rrtstar"]
