"""The lookahead: contact times with analytic answers, the robot's own kinematics, and the choice it makes."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from hybridnav import run_episode, scenarios
from hybridnav.agents.env import ACTION_NAMES, DISCRETE_ACTIONS, action_table
from hybridnav.agents.lookahead import Lookahead, first_contacts, static_points
from hybridnav.agents.observation import N_BEAMS
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.episode import Episode
from hybridnav.sim.robot import ROBOT_PROFILES, Robot, RobotConfig
from tests.agents.test_observation import humans, observation

STOP, FORWARD = ACTION_NAMES.index("stop"), ACTION_NAMES.index("forward")
ROBOT_R = 0.3
FAR = np.full(N_BEAMS, 8.0)  # a lidar that sees nothing (every beam at its range)


def test_first_contact_of_a_head_on_walker_is_where_the_gap_closes():
    dt, speed, walker = 0.1, 0.2, 0.3  # [s, m/s, m/s]
    t = dt * np.arange(1, 101)
    path = np.stack([speed * t, np.zeros_like(t)], 1)[None]  # the robot drives along +x from the origin
    pos, vel, radius = np.array([[3.0, 0.0]]), np.array([[-walker, 0.0]]), np.array([0.25])
    step = first_contacts(path, pos, vel, radius, np.zeros((0, 2)), ROBOT_R, 0.05, dt)[0]
    # Gap 3 - 0.25 - 0.3 = 2.45 m closes at 0.5 m/s; contact below a 0.05 m gap: after 4.8 s, the step at 4.8 s.
    assert (step + 1) * dt == pytest.approx(4.8)
    assert first_contacts(path, pos, -vel, radius, np.zeros((0, 2)), ROBOT_R, 0.05, dt)[0] == 100  # walking away
    # A wall point on the way: reached when the centre comes within 0.35 m of it, 1.0 - 0.35 = 0.65 m driven.
    none = np.zeros((0, 2))
    step = first_contacts(path, none, none, np.zeros(0), np.array([[1.0, 0.0]]), ROBOT_R, 0.05, dt)
    assert step[0] * dt == pytest.approx(0.65 / speed - dt, abs=dt)


def test_static_points_are_the_returns_off_people_and_in_reach():
    pose = np.array([1.0, 2.0, math.pi / 2])  # facing +y
    angles = np.radians([0.0, 90.0, 180.0, 270.0])  # relative to the heading: ahead, left, behind, right
    ranges = np.array([1.0, 8.0, 3.0, 0.5])  # the left beam returns nothing (at its range)
    person = (np.array([[1.0, 3.4]]), np.array([0.25]))  # ahead: the return at (1, 3) lies 0.15 m off its body
    points = static_points(pose, ranges, angles, 8.0, *person, 0.15, 5.0)
    assert points == pytest.approx(np.array([[1.0, -1.0], [1.5, 2.0]]))  # behind, right; ahead is the person
    assert static_points(pose, ranges, angles, 8.0, *person, 0.1, 5.0)[0] == pytest.approx([1.0, 3.0])  # off it
    assert static_points(pose, ranges, angles, 8.0, *person, 0.15, 2.0) == pytest.approx(np.array([[1.5, 2.0]]))


def test_the_choice_follows_its_rule_on_every_decision_of_an_episode():
    """``choose`` checks the policy's action alone first; on every observation of an episode among runners, with random
    preferences, it equals its documented rule applied to the full ``(A, A)`` contact steps."""
    rng = np.random.default_rng(0)
    episode = Episode(scenarios.make("running", seed=0, n_pedestrians=20))
    look = Lookahead()
    full, turn_full = round(look.horizon / look.dt), round(look.turn_horizon / look.dt)
    overridden = 0
    for _ in range(150):
        obs = episode.observe()
        logits = rng.normal(size=len(DISCRETE_ACTIONS))
        steps = look.contact_steps(obs, DISCRETE_ACTIONS)
        turned = Lookahead(horizon=look.turn_horizon).contact_steps(obs, DISCRETE_ACTIONS, turn=look.turn)
        ttc = steps.max(axis=1)
        levels = [((steps >= full) & (turned >= turn_full)).any(axis=1), ttc >= ttc.max()]
        level = next(lv for lv in levels if lv.any())
        expected = int(np.argmax(np.where(level, logits, -np.inf)))
        if level[int(np.argmax(logits))]:
            expected = int(np.argmax(logits))
        assert look.choose(logits, obs, DISCRETE_ACTIONS) == expected
        overridden += expected != int(np.argmax(logits))
        episode.step(*DISCRETE_ACTIONS[int(rng.integers(len(DISCRETE_ACTIONS)))])
        if episode.done:
            break
    assert overridden > 0  # some decisions went past the policy's action (runners came close)


def test_paths_are_the_robots_own_kinematics():
    look = Lookahead(horizon=2.0, hold=0.6)
    pose = np.array([1.0, 2.0, 0.4])
    paths = look.paths(pose, DISCRETE_ACTIONS)
    assert paths.shape == (6, 6, 20, 2)
    for a, b in [(0, 0), (2, 3), (4, 0), (1, 5)]:
        robot = Robot(RobotConfig(), tuple(pose))
        for t in range(20):
            robot.step(*DISCRETE_ACTIONS[a if t < 6 else b], 0.1)
            assert paths[a, b, t] == pytest.approx(robot.position, abs=1e-12)


def test_a_free_choice_is_the_policys_and_a_walker_coming_at_a_standing_robot_moves_it():
    look = Lookahead()
    logits = np.zeros(6)
    logits[STOP] = 5.0  # the policy would stand
    alone = observation(pose=(0.0, 0.0, 0.0), ranges=FAR)
    assert look.choose(logits, alone, DISCRETE_ACTIONS) == STOP
    assert np.all(look.contact_times(alone, DISCRETE_ACTIONS) == pytest.approx(look.horizon))
    # Someone walks along the robot's heading line straight at it, 2 m away, and does not make way: standing
    # or driving at it ends in contact, turning away on the spot first and then driving clears it.
    walker = observation(pose=(0.0, 0.0, 0.0), ranges=FAR, people=humans((2.0, 0.0, -0.3, 0.0, 0, 0)))
    ttc = look.contact_times(walker, DISCRETE_ACTIONS)
    assert ttc[FORWARD] < ttc[STOP] < look.horizon
    chosen = look.choose(logits, walker, DISCRETE_ACTIONS)
    assert ACTION_NAMES[chosen] in ("strong_left", "strong_right") and ttc[chosen] == pytest.approx(look.horizon)
    # Too close to escape (1.5 m): every action ends in contact, and standing is among the latest.
    close = observation(pose=(0.0, 0.0, 0.0), ranges=FAR, people=humans((1.5, 0.0, -0.3, 0.0, 0, 0)))
    ttc = look.contact_times(close, DISCRETE_ACTIONS)
    assert ttc.max() < look.horizon and look.choose(logits, close, DISCRETE_ACTIONS) == STOP == np.argmax(ttc)
    # Without the people (the raw variant's lookahead), only the lidar counts: the walker is a static return.
    blind = Lookahead(people=False)
    assert np.all(blind.contact_times(walker, DISCRETE_ACTIONS) == pytest.approx(blind.horizon))


def test_a_wall_ahead_makes_way_for_a_turn():
    ranges = FAR.copy()
    ranges[np.abs(((np.arange(N_BEAMS) + 180) % 360) - 180) <= 30] = 0.4  # a wall 0.4 m ahead (a 0.1 m gap), ±30°
    obs = observation(pose=(0.0, 0.0, 0.0), ranges=ranges)
    logits = np.zeros(6)
    logits[FORWARD] = 5.0
    look = Lookahead()
    assert look.contact_times(obs, DISCRETE_ACTIONS)[FORWARD] < 1.0
    assert look.choose(logits, obs, DISCRETE_ACTIONS) != FORWARD


def test_the_planner_takes_its_lookahead_horizon_and_refuses_a_bad_one():
    assert SDRLPlanner("sdrl-complete")._lookahead == Lookahead(horizon=6.0)
    assert SDRLPlanner("sdrl-complete", lookahead=0)._lookahead is None  # the paper's policy alone
    assert SDRLPlanner("sdrl-raw")._lookahead == Lookahead(people=False)
    # Or its settings (a protocol table); whether people are predicted stays the variant's.
    assert SDRLPlanner("sdrl-complete", lookahead={"turn": 45})._lookahead == Lookahead(turn=45.0)
    assert SDRLPlanner("sdrl-raw", lookahead={"horizon": 3})._lookahead == Lookahead(horizon=3.0, people=False)
    with pytest.raises(ValueError, match=r"lookahead 'people' is the variant's"):
        SDRLPlanner("sdrl-complete", lookahead={"people": True})
    with pytest.raises(ValueError, match=r"Lookahead.turn_horizon="):
        SDRLPlanner("sdrl-complete", lookahead={"turn_horizon": 0})
    for bad in (-1.0, math.nan, math.inf, "6", True):
        with pytest.raises(ValueError, match=r"lookahead=.*allowed: a finite horizon >= 0 \[s\], 0 off, or a mapping"):
            SDRLPlanner("sdrl-complete", lookahead=bad)


def test_a_sampling_planner_checks_its_samples_too():
    torch.manual_seed(0)  # the samples
    planner = SDRLPlanner("sdrl-complete", deterministic=False)
    result = run_episode(scenarios.make("random", seed=0, n_pedestrians=10), planner, max_time=3.0)
    commands = np.asarray(result.trajectory["command"])
    assert result.outcome == "timeout" and all((DISCRETE_ACTIONS == c).all(axis=1).any() for c in commands)


def test_turned_people_make_it_keep_out_of_a_walkers_way():
    """A walker 1.1 m ahead and 0.7 m to the side of the robot's line, coming the other way, passes clear at its
    velocity (a 0.15 m gap); turned 45° towards the line, it meets a robot that drives on within 2 s. With ``turn`` the
    check prefers an action clear of both; without it the policy's choice stands."""
    logits = np.zeros(6)
    logits[FORWARD] = 5.0
    obs = observation(pose=(0.0, 0.0, 0.0), ranges=FAR, people=humans((1.1, 0.7, -0.3, 0.0, 0, 0)))
    plain, turning = Lookahead(turn=0.0), Lookahead(turn=45.0, turn_horizon=2.0)
    assert plain.contact_times(obs, DISCRETE_ACTIONS)[FORWARD] == pytest.approx(plain.horizon)
    assert plain.choose(logits, obs, DISCRETE_ACTIONS) == FORWARD
    short = Lookahead(horizon=2.0, turn=0.0)
    turned = short.contact_steps(obs, DISCRETE_ACTIONS, turn=45.0)
    assert turned[FORWARD].max() < 20  # every continuation of driving on meets the turned walker
    chosen = turning.choose(logits, obs, DISCRETE_ACTIONS)
    assert chosen != FORWARD
    assert turned[chosen].max() == 20 and plain.contact_times(obs, DISCRETE_ACTIONS)[chosen] == pytest.approx(6.0)
    # Nobody turns without people, and the raw variant's check predicts none.
    assert Lookahead(turn=45.0, people=False).choose(logits, obs, DISCRETE_ACTIONS) == FORWARD
    with pytest.raises(ValueError, match=r"Lookahead.turn="):
        Lookahead(turn=-10.0)


# ------------------------------------------------------------------ other robots
WALKING = ROBOT_PROFILES["walking"]


def test_paths_under_acceleration_limits_are_what_the_world_runs():
    look = Lookahead(horizon=2.0, hold=0.6)
    pose, velocity = np.array([1.0, 2.0, 0.4]), np.array([1.2, -0.3])  # at full speed, turning right
    actions = action_table(WALKING)
    paths = look.paths(pose, actions, velocity=velocity, limits=WALKING)
    for a, b in [(0, 0), (2, 3), (4, 0), (1, 5)]:
        robot = Robot(WALKING, tuple(pose))
        robot.v, robot.w = velocity
        for t in range(20):
            robot.step(*actions[a if t < 6 else b], 0.1)
            assert paths[a, b, t] == pytest.approx(robot.position, abs=1e-12)
    # Without limits (the paper's robot) a command takes effect at once, whatever the robot ran before.
    np.testing.assert_array_equal(
        look.paths(pose, DISCRETE_ACTIONS, velocity=velocity, limits=RobotConfig()), look.paths(pose, DISCRETE_ACTIONS)
    )


def test_a_robot_that_cannot_stop_at_once_sees_the_wall_it_would_roll_into():
    ranges = FAR.copy()
    ranges[0] = 0.9  # a wall 0.9 m ahead; braking from 1.2 m/s rolls 0.66 m, to 0.96 m of the robot's 0.35 reach
    obs = observation(pose=(0.0, 0.0, 0.0), velocity=(1.2, 0.0), people=humans(), ranges=ranges)
    look = Lookahead(horizon=3.0, turn=0.0)
    actions = action_table(WALKING)
    clear = round(look.horizon / look.dt)
    assert look.contact_steps(obs, actions)[STOP].max() == clear  # if it could stop at once
    assert look.contact_steps(obs, actions, limits=WALKING)[STOP].max() < clear


def test_an_agent_on_another_robot_scales_its_actions_and_sees_its_speed_in_the_tables_units():
    assert action_table(RobotConfig()) is DISCRETE_ACTIONS
    table = action_table(WALKING)
    np.testing.assert_allclose(table[:, 0], DISCRETE_ACTIONS[:, 0] * 1.2 / 0.22)
    np.testing.assert_array_equal(table[:, 1], DISCRETE_ACTIONS[:, 1])  # turn rates as trained
    assert table[FORWARD, 0] == pytest.approx(WALKING.v_max)
    planner = SDRLPlanner("sdrl-complete", lookahead=0.0)
    episode = Episode(scenarios.make("random", seed=1, robot="walking"), 20.0)
    planner.reset(episode.info)
    seen = []
    encode = planner.encoder.encode
    planner.encoder.encode = lambda obs: seen.append(obs.robot_velocity.copy()) or encode(obs)
    cmd = planner.act(dataclasses.replace(episode.observe(), robot_velocity=np.array([1.2, 0.3])))
    assert seen[0] == pytest.approx([0.22, 0.3])
    assert (cmd.v, cmd.w) in {tuple(row) for row in table.tolist()}
