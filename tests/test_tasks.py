"""The tasks: the VIP state machine on scripted robot motion, flags and subgoals, success and VIP loss."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.episode import Episode
from hybridnav.sim import maps
from hybridnav.sim.pedestrians import SocialState
from hybridnav.tasks import OUTCOMES, TASKS, FollowingTask, GuidingTask, Task, TaskConfig, make_task

S = SocialState
CFG = TaskConfig()
REACH = CFG.start_distance  # 4 m
BIG_ROOM = maps.open_room(40.0, 40.0)


# ------------------------------------------------------------------ helpers
def setup(task: str, seed: int = 0, n: int = 1, name: str = "random", **params):
    """A scenario with its fresh world and task (``n`` pedestrians, one of them the VIP)."""
    sc = scenarios.make(name, seed=seed, task=task, n_pedestrians=n, **params)
    return sc, sc.build_world(), sc.build_task()


def tick(world, task, v: float = 0.0, w: float = 0.0) -> None:
    """One step of the simulation as Episode does it, without the outcome: task update, then world step."""
    world.step(v, w, task.update(world))


def put_robot(world, xy) -> None:
    world.robot.x, world.robot.y = float(xy[0]), float(xy[1])


def open_direction(world, point) -> np.ndarray:
    """Unit vector from ``point`` towards the farthest corner of the map (room to drive away in)."""
    xmin, ymin, xmax, ymax = world.map.bounds
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    far = corners[np.argmax(np.linalg.norm(corners - point, axis=1))]
    d = far - point
    return d / np.linalg.norm(d)


def vip_pos(world, task) -> np.ndarray:
    return world.peds.pos[task.vip].copy()


def robot_near_vip(world, task, rho: float) -> np.ndarray:
    """Put the robot ``rho`` from the VIP (towards open space); returns the unit direction used."""
    p = vip_pos(world, task)
    u = open_direction(world, p)
    put_robot(world, p + rho * u)
    return u


# ------------------------------------------------------------------ construction
def test_make_task_validates():
    rng = np.random.default_rng(0)
    goal = np.zeros(2)
    assert isinstance(make_task("navigation", goal, CFG, rng, None), Task)
    assert isinstance(make_task("guiding", goal, CFG, rng, 0), GuidingTask)
    assert isinstance(make_task("following", goal, CFG, rng, 0), FollowingTask)
    with pytest.raises(ValueError, match="allowed"):
        make_task("dancing", goal, CFG, rng, None)
    with pytest.raises(ValueError, match="VIP"):
        make_task("guiding", goal, CFG, rng, None)
    with pytest.raises(ValueError, match="VIP"):
        make_task("navigation", goal, CFG, rng, 0)
    assert set(TASKS) == {"navigation", "guiding", "following"}
    assert "vip_lost" in OUTCOMES


@pytest.mark.parametrize(
    "kwargs", [{"goal_radius": 0}, {"start_distance": -1}, {"subgoal_distance": (5, 3)}, {"lost_distance": 3.0}]
)
def test_task_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match="TaskConfig"):
        TaskConfig(**kwargs)


# ------------------------------------------------------------------ requesting VIPs
@pytest.mark.parametrize(("task", "state"), [("guiding", S.REQUESTING_GUIDE), ("following", S.REQUESTING_FOLLOWER)])
def test_requesting_vip_stands_still_in_an_empty_room(task, state):
    _, world, t = setup(task, seed=1)
    start = vip_pos(world, t)
    robot_near_vip(world, t, REACH + 3.0)
    for _ in range(200):
        tick(world, t)
        assert world.peds.state[t.vip] == state
    # it stands 0.7 m from a wall, which pushes it a few centimetres off its spot
    assert np.linalg.norm(vip_pos(world, t) - start) < 0.1
    assert np.linalg.norm(world.peds.vel[t.vip]) < 0.01
    assert not t.started


@pytest.mark.parametrize("task", ["guiding", "following"])
def test_requesting_vip_returns_to_its_spot_when_pushed_by_the_crowd(task):
    # Passers-by push the standing VIP; it must walk back to where it stands, not drift off with the crowd.
    _, world, t = setup(task, seed=3, n=20, name="crowd")
    spot = vip_pos(world, t)
    for _ in range(1000):
        tick(world, t)  # the robot stands at its start, far from the VIP
    assert world.peds.state[t.vip] in (S.REQUESTING_GUIDE, S.REQUESTING_FOLLOWER)
    assert np.linalg.norm(vip_pos(world, t) - spot) < 0.6


# ------------------------------------------------------------------ transitions at exactly 4 m
@pytest.mark.parametrize(
    ("task", "before", "after"),
    [("guiding", S.REQUESTING_GUIDE, S.FOLLOWING_GUIDE), ("following", S.REQUESTING_FOLLOWER, S.GUIDE_TO_GOAL)],
)
def test_transition_happens_at_start_distance_not_before(task, before, after):
    _, world, t = setup(task, seed=0)
    for rho in (REACH + 2.0, REACH + 0.1, REACH + 1e-6):
        robot_near_vip(world, t, rho)
        t.update(world)
        assert world.peds.state[t.vip] == before, rho
        assert not t.started
    robot_near_vip(world, t, REACH - 1e-9)
    assert t.vip_distance(world) <= REACH
    t.update(world)
    assert world.peds.state[t.vip] == after
    assert t.started


@pytest.mark.parametrize(("task", "after"), [("guiding", S.FOLLOWING_GUIDE), ("following", S.GUIDE_TO_GOAL)])
def test_transition_on_a_robot_driving_towards_the_vip(task, after):
    """Drive with Episode.step: the state changes in the first step that starts with ρ ≤ 4 m, never earlier."""
    sc, _, _ = setup(task, seed=0)
    ep = Episode(sc)
    world, t = ep.world, ep.task
    p = vip_pos(world, t)
    u = open_direction(world, p)
    put_robot(world, p + 6.0 * u)
    world.robot.theta = math.atan2(-u[1], -u[0])  # face the VIP
    switched_at = None
    for _ in range(200):
        rho_before = t.vip_distance(world)
        ep.step(world.robot.config.v_max, 0.0)
        assert not ep.done, ep.reason
        if world.peds.state[t.vip] == after:
            switched_at = rho_before
            break
        assert rho_before > REACH
    assert switched_at is not None
    v_dt = world.robot.config.v_max * world.config.dt
    assert REACH - v_dt - 1e-9 <= switched_at <= REACH


# ------------------------------------------------------------------ guiding
def test_guiding_vip_holds_keep_distance_from_a_standing_robot():
    _, world, t = setup("guiding", seed=0)
    robot_near_vip(world, t, 3.8)
    dist, speeds = [], set()
    for k in range(600):
        tick(world, t)
        assert world.peds.state[t.vip] == S.FOLLOWING_GUIDE
        speeds.add(round(float(world.peds.speed[t.vip]), 9))
        if k >= 200:  # settled
            dist.append(t.vip_distance(world))
    dist = np.array(dist)
    assert abs(dist.mean() - CFG.keep_distance) < 0.2
    assert dist.min() > CFG.keep_distance - 0.3
    assert dist.max() < CFG.keep_distance + 0.3
    # speed switches between 1x and 2x the VIP's own speed
    base = min(speeds)
    assert speeds == {base, round(2 * base, 9)}


def test_guiding_vip_follows_a_moving_robot():
    sc, _, _ = setup("guiding", seed=0)
    ep = Episode(sc)
    world, t = ep.world, ep.task
    u = robot_near_vip(world, t, 3.5)
    world.robot.theta = math.atan2(u[1], u[0])  # drive away from the VIP
    for _ in range(150):
        ep.step(world.robot.config.v_max, 0.0)
        assert not ep.done, ep.reason
        assert t.vip_distance(world) < REACH
        assert ep.flag == 2


def test_guiding_flags_and_subgoals():
    _, world, t = setup("guiding", seed=0)
    robot_near_vip(world, t, 7.0)
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 1
    np.testing.assert_array_equal(sub, vip_pos(world, t))  # requesting: head for the VIP
    robot_near_vip(world, t, 3.5)
    flag, _ = t.flag_and_subgoal(world)
    assert flag == 1  # still requesting until the task updates
    tick(world, t)
    assert world.peds.state[t.vip] == S.FOLLOWING_GUIDE
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 2
    np.testing.assert_array_equal(sub, t.goal)  # close: lead it to the goal
    robot_near_vip(world, t, 6.0)  # the VIP falls behind
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 1
    np.testing.assert_array_equal(sub, vip_pos(world, t))
    robot_near_vip(world, t, REACH - 1e-9)  # at the band edge (exactly 4 m can round either way)
    assert t.flag_and_subgoal(world)[0] == 2


def test_guiding_success_only_at_goal_with_flag_2():
    _, world, t = setup("guiding", seed=0)
    # at the goal while the VIP still requests: no success
    put_robot(world, t.goal)
    assert t.outcome(world) == (None, "")
    # start the task
    robot_near_vip(world, t, 3.5)
    tick(world, t)
    assert world.peds.state[t.vip] == S.FOLLOWING_GUIDE
    # at the goal with the VIP out of reach (flag 1): no success
    put_robot(world, t.goal)
    world.peds.pos[t.vip] = t.goal + open_direction(world, t.goal) * 6.0
    assert t.flag_and_subgoal(world)[0] == 1
    assert t.outcome(world)[0] is None
    # VIP within reach (flag 2) but robot just outside the goal radius: no success
    world.peds.pos[t.vip] = t.goal + open_direction(world, t.goal) * 3.0
    put_robot(world, t.goal + (CFG.goal_radius + 0.01) * open_direction(world, t.goal))
    assert t.flag_and_subgoal(world)[0] == 2
    assert t.outcome(world)[0] is None
    # at the goal with flag 2: success
    put_robot(world, t.goal + (CFG.goal_radius - 0.01) * open_direction(world, t.goal))
    assert t.outcome(world)[0] == "success"


def test_guiding_vip_lost_when_robot_gets_far():
    sc, _, _ = setup("guiding", seed=0)
    ep = Episode(sc)
    world, t = ep.world, ep.task
    robot_near_vip(world, t, 3.5)
    ep.step(0.0, 0.0)
    assert world.peds.state[t.vip] == S.FOLLOWING_GUIDE and not ep.done
    # The 0.22 m/s robot cannot outrun a VIP walking at up to 2 × 0.3 m/s: move it away.
    robot_near_vip(world, t, CFG.lost_distance + 1.0)
    ep.step(0.0, 0.0)
    assert ep.outcome == "vip_lost"
    assert t.vip_lost_events == 1


def test_requesting_vip_far_away_is_not_lost():
    _, world, t = setup("guiding", seed=0)
    robot_near_vip(world, t, CFG.lost_distance + 3.0)
    tick(world, t)
    assert t.outcome(world) == (None, "")


# ------------------------------------------------------------------ following
def test_following_vip_walks_to_subgoal_then_goal_then_clears():
    """The robot stays 2.5 m behind the VIP (scripted): VIP → point 3–5 m from the goal → goal → clearing."""
    _, world, t = setup("following", seed=0)
    i = t.vip
    base_speed = float(world.peds.speed[i])
    robot_near_vip(world, t, 3.0)
    tick(world, t)
    assert world.peds.state[i] == S.GUIDE_TO_GOAL
    assert world.peds.speed[i] == pytest.approx(2 * base_speed)
    assert len(t.route) == 2
    subgoal = t.route[0].copy()
    lo, hi = CFG.subgoal_distance
    assert lo <= np.linalg.norm(subgoal - t.goal) <= hi
    np.testing.assert_array_equal(t.route[1], t.goal)

    reached_sub = reached_goal = cleared = None
    max_speed = 0.0
    for k in range(1500):
        p = vip_pos(world, t)
        d = world.robot.position - p
        put_robot(world, p + 2.5 * d / np.linalg.norm(d))  # keep 2.5 m behind
        flag, sub = t.flag_and_subgoal(world)
        if world.peds.state[i] == S.GUIDE_TO_GOAL:
            assert flag == 4
            np.testing.assert_array_equal(sub, world.robot.position)  # within reach: wait
        tick(world, t)
        max_speed = max(max_speed, float(np.linalg.norm(world.peds.vel[i])))
        if reached_sub is None and np.linalg.norm(vip_pos(world, t) - subgoal) < CFG.vip_goal_radius:
            reached_sub = k
        if reached_goal is None and np.linalg.norm(vip_pos(world, t) - t.goal) < CFG.vip_goal_radius:
            reached_goal = k
        if world.peds.state[i] == S.CLEARING_GOAL:
            cleared = k
            break
    assert reached_sub is not None and reached_goal is not None and cleared is not None
    assert reached_sub < reached_goal <= cleared + 1
    assert max_speed > 1.5 * base_speed  # it walked at 2x speed
    assert t.delivered
    assert world.peds.speed[i] == pytest.approx(base_speed)
    assert t.flag_and_subgoal(world)[0] == 5
    np.testing.assert_array_equal(t.flag_and_subgoal(world)[1], t.goal)

    # clearing: it moves away from the (now standing) robot
    rho0 = t.vip_distance(world)
    for _ in range(100):
        tick(world, t)
    assert world.peds.state[i] == S.CLEARING_GOAL
    assert t.vip_distance(world) > rho0 + 1.0


def test_clearing_vip_is_pushed_away_from_the_robot():
    _, world, t = setup("following", seed=0)
    world.peds.state[t.vip] = S.CLEARING_GOAL
    for rho in (1.0, 2.0, 3.5):
        u = robot_near_vip(world, t, rho)
        acc = t.update(world)
        assert acc.shape == (len(world.peds), 2)
        away = -u  # from the robot to the VIP
        np.testing.assert_allclose(acc[t.vip], CFG.pull_away_gain / rho * away, atol=1e-12)
    robot_near_vip(world, t, REACH + 0.5)
    assert t.update(world) is None  # no push beyond the start distance


def test_following_flags_and_subgoals():
    _, world, t = setup("following", seed=0)
    robot_near_vip(world, t, 7.0)
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 3
    np.testing.assert_array_equal(sub, vip_pos(world, t))  # go to the VIP
    robot_near_vip(world, t, 3.5)
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 3
    np.testing.assert_array_equal(sub, world.robot.position)  # within reach: wait
    tick(world, t)
    assert world.peds.state[t.vip] == S.GUIDE_TO_GOAL
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 4
    np.testing.assert_array_equal(sub, world.robot.position)
    robot_near_vip(world, t, 6.0)
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 4
    np.testing.assert_array_equal(sub, vip_pos(world, t))


def test_following_vip_waits_for_a_robot_out_of_reach():
    _, world, t = setup("following", seed=0)
    robot_near_vip(world, t, 3.5)
    tick(world, t)
    assert world.peds.state[t.vip] == S.GUIDE_TO_GOAL
    robot_near_vip(world, t, REACH + 1.5)
    for _ in range(30):
        tick(world, t)  # the VIP slows down and stands
    p = vip_pos(world, t)
    for _ in range(50):
        tick(world, t)
    assert np.linalg.norm(vip_pos(world, t) - p) < 0.05


@pytest.mark.parametrize(
    ("margin", "behind", "walks"), [(0.0, 0.3, False), (0.5, 0.3, True), (None, 0.1, True), (None, 0.3, False)]
)
def test_following_vip_waits_only_beyond_its_margin(margin, behind, walks):
    """A robot kept ``behind`` [m] beyond the 4 m at which the task tells it to wait: the VIP stands once the robot
    is farther than ``start_distance + vip_wait_margin`` and walks on while it is not. With no margin 4.3 m holds
    it, with 0.5 m it does not; by default (``None``: 0.2 m) 4.1 m does not and 4.3 m does."""
    config = TaskConfig() if margin is None else TaskConfig(vip_wait_margin=margin)
    assert TaskConfig().vip_wait_margin == pytest.approx(0.2)
    _, world, t = setup("following", seed=0, task_config=config)
    robot_near_vip(world, t, 3.5)
    tick(world, t)
    assert world.peds.state[t.vip] == S.GUIDE_TO_GOAL
    for _ in range(30):
        robot_near_vip(world, t, REACH + behind)
        tick(world, t)
    p = vip_pos(world, t)
    for _ in range(50):
        robot_near_vip(world, t, REACH + behind)
        tick(world, t)
    moved = np.linalg.norm(vip_pos(world, t) - p)
    assert (moved > 1.0) if walks else (moved < 0.05)


def test_following_success_only_after_delivery():
    _, world, t = setup("following", seed=0)
    put_robot(world, t.goal)
    assert t.outcome(world) == (None, "")  # VIP still requesting
    robot_near_vip(world, t, 3.0)
    tick(world, t)
    assert world.peds.state[t.vip] == S.GUIDE_TO_GOAL
    world.peds.pos[t.vip] = t.goal + 5.0 * open_direction(world, t.goal)
    put_robot(world, t.goal)
    assert t.outcome(world) == (None, "")  # VIP on its way: not yet
    # the VIP arrives at the end of its route with the robot close: delivered
    world.peds.pos[t.vip] = t.route[0]
    robot_near_vip(world, t, 2.0)
    tick(world, t)
    assert len(t.route) == 1
    world.peds.pos[t.vip] = t.goal
    robot_near_vip(world, t, 2.0)
    tick(world, t)
    assert world.peds.state[t.vip] == S.CLEARING_GOAL and t.delivered
    assert t.outcome(world)[0] is None  # robot not at the goal yet
    put_robot(world, t.goal)
    assert t.outcome(world)[0] == "success"


def test_following_vip_arriving_without_the_robot_is_lost():
    _, world, t = setup("following", seed=0)
    robot_near_vip(world, t, 3.0)
    tick(world, t)
    world.peds.pos[t.vip] = t.route[0]
    tick(world, t)
    world.peds.pos[t.vip] = t.goal
    robot_near_vip(world, t, REACH + CFG.deliver_margin + 0.5)
    tick(world, t)
    assert world.peds.state[t.vip] == S.CLEARING_GOAL and not t.delivered
    assert t.outcome(world)[0] == "vip_lost"


def _away_from_route(seed: int) -> np.ndarray | None:
    """A direction from the VIP of ``seed`` against the start of its route, with room to drive 11 m; or None."""
    _, world, t = setup("following", seed=seed, map=BIG_ROOM)
    robot_near_vip(world, t, 3.5)
    t.update(world)  # the route comes from the task's own generator, wherever the robot is
    leg = t.route[0] - vip_pos(world, t)
    u = -leg / np.linalg.norm(leg)
    end = vip_pos(world, t) + (CFG.lost_distance + 1.0) * u
    xmin, ymin, xmax, ymax = world.map.bounds
    return u if xmin + 1 < end[0] < xmax - 1 and ymin + 1 < end[1] < ymax - 1 else None


def test_following_robot_driving_away_loses_the_vip():
    # The VIP walks its route while the robot is within reach: drive the other way, or it would walk along.
    seed, u = next((s, u) for s in range(20) if (u := _away_from_route(s)) is not None)
    sc, _, _ = setup("following", seed=seed, map=BIG_ROOM)
    ep = Episode(sc)
    world, t = ep.world, ep.task
    put_robot(world, vip_pos(world, t) + 3.5 * u)
    world.robot.theta = math.atan2(u[1], u[0])  # face away from the VIP
    for _ in range(1000):
        ep.step(world.robot.config.v_max, 0.0)
        if ep.done:
            break
    assert t.started
    assert ep.outcome == "vip_lost", ep.reason
    assert t.vip_distance(world) > CFG.lost_distance
    assert t.vip_distance(world) < CFG.lost_distance + 0.05  # ended as soon as it got too far


# ------------------------------------------------------------------ navigation
def test_navigation_flag_and_success():
    _, world, t = setup("navigation", seed=0, n=0)
    assert t.vip is None and math.isnan(t.vip_distance(world))
    flag, sub = t.flag_and_subgoal(world)
    assert flag == 0
    np.testing.assert_array_equal(sub, t.goal)
    assert t.update(world) is None
    assert t.outcome(world)[0] is None  # at the start, ≥ 8 m from the goal
    put_robot(world, t.goal + np.array([CFG.goal_radius + 0.01, 0.0]))
    assert t.outcome(world)[0] is None
    put_robot(world, t.goal + np.array([0.0, CFG.goal_radius - 0.01]))
    assert t.outcome(world)[0] == "success"


def test_navigation_flag_is_zero_every_step():
    sc = scenarios.make("random", seed=2, task="navigation", n_pedestrians=5)
    ep = Episode(sc)
    for _ in range(30):
        ep.step(0.1, 0.2)
        assert ep.flag == 0
        np.testing.assert_array_equal(ep.subgoal, sc.goal)
