"""Tests for hybridnav.agents.env: the gymnasium environment CrowdEnv and its registration."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from hybridnav.agents.env import ACTION_NAMES, ACTIONS, DISCRETE_ACTIONS, NEAREST_ACTIONS, CrowdEnv
from hybridnav.agents.lookahead import Lookahead
from hybridnav.agents.observation import OBS_SIZE, VARIANTS
from hybridnav.scenarios import SCENARIOS
from hybridnav.sim.robot import RobotConfig
from hybridnav.sim.routing import in_clear_view
from hybridnav.sim.world import WorldConfig
from hybridnav.tasks import TASKS

ENV_ID = "hybridnav/Crowd-v0"
CONFIGS = list(itertools.product(SCENARIOS, TASKS, VARIANTS, ACTIONS))


def rollout(env: CrowdEnv, seed: int, steps: int, action_seed: int = 0) -> list[tuple]:
    """``steps`` random actions from ``reset(seed=seed)``, resetting (unseeded) when an episode ends."""
    env.action_space.seed(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            out.append(env.reset())
    return out


def assert_same(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert len(x) == len(y)
        for u, v in zip(x, y, strict=True):
            if isinstance(u, np.ndarray):
                assert u.dtype == v.dtype and np.array_equal(u, v)
            else:
                assert u == v


# ------------------------------------------------------------------ checkers
# Both checkers recommend a [-1, 1] action Box; ours is the robot's physical limits (documented). The
# observation Box is unbounded where a value has no natural bound (positions, velocities: the encoder's choice).
NORMALISED_BOX = "ignore:.*symmetric and normalized:UserWarning"
INFINITE_BOX = "ignore:.*observation space m..imum value is -?infinity:UserWarning"


@pytest.mark.filterwarnings(NORMALISED_BOX)
@pytest.mark.filterwarnings(INFINITE_BOX)
@pytest.mark.parametrize(("scenario", "task", "observation", "actions"), CONFIGS)
def test_every_configuration_passes_the_env_checkers(scenario, task, observation, actions):
    kwargs = dict(scenario=scenario, task=task, observation=observation, actions=actions, max_time=2.0)
    if scenario == "recorded":  # recorded people walk at their pace: the robot that keeps it
        kwargs["scenario_params"] = {"robot": "walking"}
    gym_check_env(CrowdEnv(**kwargs), skip_render_check=True)
    sb3_check_env(CrowdEnv(**kwargs), warn=True)


@pytest.mark.filterwarnings(NORMALISED_BOX)
@pytest.mark.filterwarnings(INFINITE_BOX)
@pytest.mark.parametrize("actions", ACTIONS)
def test_mixed_scenarios_and_tasks_with_history_pass_the_checkers(actions):
    env = CrowdEnv(scenario="mixed", task="mixed", history=2, actions=actions, max_time=2.0)
    gym_check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (2 * OBS_SIZE,)


# ------------------------------------------------------------------ spaces and actions
def test_discrete_actions_are_the_documented_table():
    env = CrowdEnv()
    assert env.action_space == gymnasium.spaces.Discrete(6)
    assert ACTION_NAMES == ("forward", "stop", "left", "right", "strong_left", "strong_right")
    expected = [(0.22, 0.0), (0.0, 0.0), (0.15, 0.5), (0.15, -0.5), (0.0, 1.0), (0.0, -1.0)]
    assert [env.command(a) for a in range(6)] == expected
    assert DISCRETE_ACTIONS.tolist() == [list(c) for c in expected]
    assert env.command(np.int64(2)) == (0.15, 0.5)
    with pytest.raises(ValueError, match=r"0\.\.5"):
        env.command(6)


def test_continuous_actions_span_the_robot_limits():
    robot = RobotConfig(v_max=0.7, w_max=0.524)
    env = CrowdEnv(actions="continuous", scenario_params={"world": WorldConfig(robot=robot)})
    np.testing.assert_array_equal(env.action_space.low, np.float32([0.0, -0.524]))
    np.testing.assert_array_equal(env.action_space.high, np.float32([0.7, 0.524]))
    env.reset(seed=0)
    env.step(np.array([0.5, 0.3], dtype=np.float32))
    robot_state = env.episode.world.robot
    assert robot_state.v == pytest.approx(0.5) and robot_state.w == pytest.approx(0.3)
    default = CrowdEnv(actions="continuous")
    rc = RobotConfig()
    np.testing.assert_array_equal(default.action_space.low, np.float32([rc.v_min, -rc.w_max]))
    np.testing.assert_array_equal(default.action_space.high, np.float32([rc.v_max, rc.w_max]))


def test_observation_is_the_encoders_float32_vector():
    env = CrowdEnv(observation="safe")
    obs, info = env.reset(seed=1)
    assert obs.shape == (OBS_SIZE,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert info["task"] == "navigation" and info["scenario"] == "random"


# ------------------------------------------------------------------ determinism
@pytest.mark.parametrize("actions", ACTIONS)
def test_seeded_reset_and_steps_are_deterministic(actions):
    kwargs = dict(scenario="mixed", task="mixed", actions=actions, max_time=3.0)
    a = rollout(CrowdEnv(**kwargs), seed=7, steps=120)
    b = rollout(CrowdEnv(**kwargs), seed=7, steps=120)
    assert sum(len(x) == 2 for x in a) >= 3  # crossed at least two resets
    assert_same(a, b)
    c = rollout(CrowdEnv(**kwargs), seed=8, steps=5)
    assert not np.array_equal(a[0][0], c[0][0])


def test_same_env_reseeded_replays_its_episode():
    env = CrowdEnv(task="guiding")
    first = rollout(env, seed=3, steps=40)
    env.reset(seed=99)
    env.step(0)
    assert_same(rollout(env, seed=3, steps=40), first)


def test_reset_options_replay_a_drawn_episode():
    env = CrowdEnv(scenario="mixed", task="mixed")
    obs, info = env.reset(seed=11)
    other = CrowdEnv(scenario="crowd", task="navigation")
    options = {k: info[k] for k in ("scenario", "task", "scenario_seed")}
    obs2, info2 = other.reset(seed=0, options=options)
    np.testing.assert_array_equal(obs, obs2)
    assert info2["scenario_seed"] == info["scenario_seed"]
    with pytest.raises(ValueError, match="'speed'"):
        env.reset(options={"speed": 1.0})


# ------------------------------------------------------------------ rewards, infos, episode end
@pytest.mark.parametrize("task", TASKS)
def test_reward_terms_sum_to_the_reward(task):
    env = CrowdEnv(task=task, max_time=5.0)
    env.reset(seed=2)
    env.action_space.seed(2)
    for _ in range(120):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        terms = info["reward_terms"]
        assert terms and all(isinstance(k, str) for k in terms)
        assert math.isclose(sum(terms.values()), reward, rel_tol=1e-9, abs_tol=1e-12)
        assert set(info) >= {"reward_terms", "outcome", "reason", "flag", "is_success"}
        assert info["is_success"] == (info["outcome"] == "success")
        if terminated or truncated:
            env.reset()


def test_timeout_truncates_and_other_ends_terminate():
    env = CrowdEnv(max_time=1.0, scenario_params={"n_pedestrians": 0})
    env.reset(seed=0)
    for step in range(1, 11):
        _, _, terminated, truncated, info = env.step(1)  # stop: nothing can happen
        assert not terminated
        assert truncated == (step == 10)
    assert info["outcome"] == "timeout" and not info["is_success"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(1)
    # Drive into the wall of the open room: a collision terminates.
    env = CrowdEnv(max_time=180.0, scenario_params={"n_pedestrians": 0})
    env.reset(seed=0)
    outcome = None
    for _ in range(1800):
        _, _, terminated, truncated, info = env.step(0)
        if terminated or truncated:
            outcome = info["outcome"]
            break
    assert outcome in {"collision", "success"} and terminated and not truncated


@pytest.mark.parametrize("task", TASKS)
def test_an_action_repeated_is_the_world_steps_it_holds(task):
    """action_repeat=3: one step is three world steps of the same command, their rewards and terms summed, and
    an episode that ends during them ends the step."""
    held, single = CrowdEnv(task=task, action_repeat=3, max_time=4.0), CrowdEnv(task=task, max_time=4.0)
    obs, _ = held.reset(seed=4)
    np.testing.assert_array_equal(obs, single.reset(seed=4)[0])
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = int(rng.integers(6))
        obs, reward, terminated, truncated, info = held.step(action)
        total, terms, steps = 0.0, dict.fromkeys(info["reward_terms"], 0.0), 0
        while steps < 3:
            o, r, term, trunc, i = single.step(action)
            total, steps = total + r, steps + 1
            terms = {k: terms[k] + i["reward_terms"][k] for k in terms}
            if term or trunc:
                break
        np.testing.assert_array_equal(obs, o)
        assert reward == total and info["reward_terms"] == terms and info["outcome"] == i["outcome"]
        assert (terminated, truncated) == (term, trunc)
        if terminated or truncated:
            assert held.episode.world.steps == single.episode.world.steps <= 40  # no step past the end
            break
    else:
        pytest.fail("no episode ended in 60 world steps of a 40-step time limit")


@pytest.mark.parametrize("observation", ["complete", "raw"])
def test_the_lookahead_replaces_an_action_by_the_nearest_it_takes(observation):
    """lookahead=True: before each action is executed, the check (the planner's, predicting the people the variant
    sees) replaces it by the nearest action it takes; the robot drives the replacement and the info says so. Runners
    on an indoor floor: people and walls close by."""
    crowd = {"n_pedestrians": 24}
    env = CrowdEnv(scenario="running", observation=observation, lookahead=True, scenario_params=crowd, maps=("indoor",))
    check = Lookahead(people=observation != "raw")
    env.reset(seed=2)
    assert NEAREST_ACTIONS[0].argmax() == 0 and np.argsort(-NEAREST_ACTIONS[0], kind="stable")[1] == 2  # then left
    rng = np.random.default_rng(0)
    replaced = 0
    for _ in range(150):
        action = int(rng.integers(6))
        expected = check.choose(NEAREST_ACTIONS[action], env.episode.observe(), DISCRETE_ACTIONS)
        *_, terminated, truncated, info = env.step(action)
        assert info["overridden"] == (expected != action)
        assert (env.episode.world.robot.v, env.episode.world.robot.w) == tuple(DISCRETE_ACTIONS[expected])
        replaced += info["overridden"]
        if terminated or truncated:
            env.reset()
    assert replaced > 0


def test_invalid_arguments_name_the_argument():
    for kwargs, field in [
        ({"scenario": "park"}, "scenario"),
        ({"task": ("navigation", "dancing")}, "task"),
        ({"observation": "full"}, "observation"),
        ({"actions": "hybrid"}, "actions"),
        ({"action_repeat": 0}, "action_repeat"),
        ({"action_repeat": 2.0}, "action_repeat"),
        ({"max_time": 0.0}, "max_time"),
        ({"render_mode": "human"}, "render_mode"),
        ({"scenario_params": {"task": "guiding"}}, "task"),
        ({"scenario_params": {"n_peds": 3}}, "n_peds"),
        ({"scenario_params": {"n_pedestrians": -1}}, "n_pedestrians"),
        ({"lookahead": 1}, "lookahead"),
        ({"lookahead": True, "actions": "continuous"}, "lookahead"),
    ]:
        with pytest.raises(ValueError, match=field):
            CrowdEnv(**kwargs)


def test_render_rgb_array():
    env = CrowdEnv(task="following", render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    assert image.std() > 0
    assert CrowdEnv().render() is None


# ------------------------------------------------------------------ registration
def test_gymnasium_make_after_importing_the_env_module():
    env = gymnasium.make(ENV_ID, scenario="random", task="following", observation="complete")
    assert env.spec.max_episode_steps == 1800
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_SIZE,) and info["task"] == "following"
    # The TimeLimit wrapper and the env's own time limit end episodes at the same step.
    assert env.unwrapped.episode.max_steps == env.spec.max_episode_steps
    info = env.step(1)[4]
    assert "reward_terms" in info
    env.close()


def test_time_limit_and_env_agree_on_the_truncation_step():
    env = gymnasium.make(ENV_ID, max_time=0.5, max_episode_steps=5, scenario_params={"n_pedestrians": 0})
    env.reset(seed=0)
    flags = [env.step(1)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    assert env.unwrapped.episode.outcome == "timeout"


def test_import_hybridnav_without_gymnasium():
    code = "import sys; sys.modules['gymnasium'] = None; import hybridnav; print(hybridnav.__version__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr


def test_the_env_takes_the_crowd_behaviour_and_generated_indoor_floors():
    kwargs = dict(scenario="crowd", task="navigation", max_time=5.0)
    aware = CrowdEnv(**kwargs, scenario_params={"map": "indoor", "n_pedestrians": 10})
    aware.reset(seed=3)
    world = aware.episode.world
    assert world.crowd_behaviour == "aware" and world.map.name.startswith("indoor 20x20 #")
    assert len(world.map.segments) > 4
    oblivious = CrowdEnv(
        **kwargs, scenario_params={"map": "indoor", "n_pedestrians": 10, "crowd_behaviour": "oblivious"}
    )
    oblivious.reset(seed=3)
    assert oblivious.episode.world.crowd_behaviour == "oblivious"
    assert oblivious.episode.world.map.name == world.map.name  # the same floor for the same seed
    with pytest.raises(ValueError, match=r"crowd_behaviour='calm' is invalid; allowed: one of \['aware'"):
        CrowdEnv(**kwargs, scenario_params={"crowd_behaviour": "calm"})


def test_episodes_draw_their_map_from_maps():
    env = CrowdEnv(scenario="crowd", maps=("open", "indoor"), scenario_params={"n_pedestrians": 5}, max_time=2.0)
    names = set()
    for seed in range(12):
        env.reset(seed=seed)
        names.add(env.episode.world.map.name.split(" ")[0])
    assert names == {"open", "indoor"}
    one = CrowdEnv(maps=("station",), scenario_params={"n_pedestrians": 5})
    one.reset(seed=0)
    assert one.episode.world.map.name == "station"
    with pytest.raises(ValueError, match=r"maps=.*no 'map' in scenario_params"):
        CrowdEnv(maps=("open",), scenario_params={"map": "station"})
    with pytest.raises(ValueError, match=r"unknown map 'moon'"):
        CrowdEnv(maps=("open", "moon"))


def test_waypoints_change_nothing_in_the_open_room_and_lead_around_walls_indoors():
    kwargs = dict(scenario="crowd", task="mixed", scenario_params={"n_pedestrians": 5}, max_time=20.0)
    assert_same(rollout(CrowdEnv(**kwargs, waypoints=True), 1, 300), rollout(CrowdEnv(**kwargs), 1, 300))
    env = CrowdEnv(scenario="random", task="navigation", maps=("indoor",), waypoints=True, max_time=20.0)
    hidden = 0
    for seed in range(5):
        env.reset(seed=seed)
        e = env.episode
        for _ in range(50):
            _, _, terminated, truncated, _ = env.step(0)
            pos, sub, wp = e.world.robot.pose[:2], e.subgoal, env.encoder.subgoal
            if not np.array_equal(wp, sub):
                hidden += 1
                assert in_clear_view(e.world.map, pos, wp, e.world.robot.config.radius)
                assert not in_clear_view(e.world.map, pos, sub, e.world.robot.config.radius)
            if terminated or truncated:
                break
    assert hidden > 0


def test_the_walking_robot_gets_the_scaled_table():
    from hybridnav.agents.env import action_table
    from hybridnav.sim.robot import ROBOT_PROFILES

    env = CrowdEnv(scenario="recorded", scenario_params={"robot": "walking"}, maps=("open", "indoor"), lookahead=True)
    assert np.array_equal(env.actions, action_table(ROBOT_PROFILES["walking"]))
    assert env.actions[0].tolist() == [1.2, 0.0] and env.actions[4].tolist() == [0.0, 1.0]
    env.reset(seed=0)
    assert env.episode.world.map.name.startswith("recorded")  # a recorded episode's map is its scene
    assert env.command(0) == (1.2, 0.0) and env.command(2) == pytest.approx((0.15 * 1.2 / 0.22, 0.5))
    for _ in range(5):
        env.step(0)
    v = env.episode.observe().robot_velocity[0]
    assert 0.0 < v <= 0.5 + 1e-9  # 5 steps at 1 m/s² from standing: the ramp, not the table's 1.2 m/s
    assert CrowdEnv().actions is DISCRETE_ACTIONS
