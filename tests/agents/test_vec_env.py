"""Tests for hybridnav.agents.vec_env: CrowdVecEnv equals N single CrowdEnv, bit for bit (batched or looped)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv

from hybridnav.agents.env import CrowdEnv
from hybridnav.agents.observation import OBS_SIZE, VARIANTS
from hybridnav.agents.vec_env import CrowdVecEnv

KWARGS = dict(scenario="mixed", task="mixed", max_time=3.0)  # short episodes: auto-resets happen


def actions_for(env: CrowdEnv, n: int, steps: int, seed: int = 0) -> np.ndarray:
    space = env.action_space
    space.seed(seed)
    return np.array([[space.sample() for _ in range(n)] for _ in range(steps)])


def compare_with_singles(
    venv: CrowdVecEnv, seeds: list[int], actions: np.ndarray, obs: np.ndarray, apart: list | None = None
) -> int:
    """Step ``venv`` and single envs reset with ``seeds`` side by side; returns the episodes ended. ``apart``
    collects the world step of every episode that ended within its held action while another env ran on."""
    singles = [CrowdEnv(**venv.env_kwargs) for _ in seeds]
    first = np.stack([env.reset(seed=s)[0] for env, s in zip(singles, seeds, strict=True)])
    np.testing.assert_array_equal(obs, first)
    ended = 0
    for step_actions in actions:
        before = [env.episode.world.steps for env in singles]
        within: list[int] = []  # world steps of the episodes that ended within the held action
        obs, rewards, dones, infos = venv.step(step_actions)
        assert obs.dtype == np.float32 and rewards.dtype == np.float32 and dones.dtype == bool
        for i, env in enumerate(singles):
            o, r, terminated, truncated, info = env.step(step_actions[i])
            assert dones[i] == (terminated or truncated)
            assert rewards[i] == np.float32(r)
            assert infos[i]["reward_terms"] == info["reward_terms"]
            assert infos[i]["outcome"] == info["outcome"]
            assert infos[i]["overridden"] == info["overridden"]
            assert infos[i]["TimeLimit.truncated"] == (truncated and not terminated)
            if dones[i]:
                ended += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                if env.episode.world.steps - before[i] < env.action_repeat:
                    within.append(env.episode.world.steps)
                o, reset_info = env.reset()
                assert venv.reset_infos[i] == reset_info
            else:
                assert "terminal_observation" not in infos[i]
            np.testing.assert_array_equal(obs[i], o)
        if apart is not None and not dones.all():
            apart += within
    return ended


@pytest.mark.parametrize("batched", [True, False])
@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("actions", ["discrete", "continuous"])
def test_batch_equals_single_envs_across_auto_resets(workers, actions, batched):
    venv = CrowdVecEnv(5, seed=3, workers=workers, actions=actions, batched=batched, **KWARGS)
    try:
        assert isinstance(venv, VecEnv) and venv.num_envs == 5
        obs = venv.reset()
        assert obs.shape == (5, OBS_SIZE)
        acts = actions_for(CrowdEnv(actions=actions), 5, 80)
        ended = compare_with_singles(venv, [3 + i for i in range(5)], acts, obs)
        assert ended >= 10  # every env crossed at least two resets
    finally:
        venv.close()


@pytest.mark.parametrize("workers", [1, 2])
def test_held_actions_batched_equal_single_envs_when_episodes_end_apart(workers):
    """action_repeat=3 among runners who ignore the robot: episodes end (collisions, the 20.5 s limit) on world
    steps that are no multiple of 3, so the batch steps some envs on while others ended within the held action."""
    crowd = {"n_pedestrians": 24, "crowd_behaviour": "oblivious"}
    kwargs = dict(scenario="running", task="mixed", max_time=20.5, action_repeat=3, scenario_params=crowd)
    venv = CrowdVecEnv(6, seed=11, workers=workers, **kwargs)
    try:
        apart: list[int] = []
        obs = venv.reset()
        compare_with_singles(venv, [11 + i for i in range(6)], actions_for(CrowdEnv(), 6, 120), obs, apart)
        assert apart, "no episode ended within a held action while another ran on"
    finally:
        venv.close()


def test_seed_sets_the_next_resets_seeds():
    venv = CrowdVecEnv(3, seed=0, **KWARGS)
    venv.reset()
    venv.step(np.zeros(3, dtype=int))
    assert venv.seed(40) == [40, 41, 42]
    obs = venv.reset()
    compare_with_singles(venv, [40, 41, 42], actions_for(CrowdEnv(), 3, 35, seed=1), obs)
    # Seeds are used once: the next reset continues each env's generator.
    again = venv.reset()
    assert not np.array_equal(again, obs)


def test_returned_arrays_are_not_reused():
    venv = CrowdVecEnv(2, seed=0, **KWARGS)
    obs0 = venv.reset()
    keep = obs0.copy()
    obs1 = venv.step(np.array([0, 0]))[0]
    venv.step(np.array([2, 3]))
    np.testing.assert_array_equal(obs0, keep)
    assert obs1 is not obs0


@pytest.mark.parametrize("workers", [1, 2])
def test_attribute_and_method_access(workers):
    venv = CrowdVecEnv(4, seed=0, workers=workers, **KWARGS)
    try:
        venv.reset()
        assert venv.get_attr("max_time") == [3.0] * 4
        venv.set_attr("max_time", 2.0, indices=[1, 3])
        assert venv.get_attr("max_time") == [3.0, 2.0, 3.0, 2.0]
        assert venv.get_attr("max_time", indices=[3, 0]) == [2.0, 3.0]
        assert venv.env_method("command", 2, indices=2) == [(0.15, 0.5)]
        assert venv.env_is_wrapped(gymnasium.Wrapper) == [False] * 4
        assert venv.render_mode is None and venv.get_images() == [None] * 4
    finally:
        venv.close()


def test_invalid_arguments():
    for kwargs, field in [
        ({"n_envs": 0}, "n_envs"),
        ({"n_envs": 2, "workers": 3}, "workers"),
        ({"n_envs": 2, "seed": -1}, "seed"),
    ]:
        with pytest.raises(ValueError, match=field):
            CrowdVecEnv(**kwargs)
    with pytest.raises(ValueError, match="observation"):
        CrowdVecEnv(2, observation="full")


def test_a_worker_error_is_reported():
    venv = CrowdVecEnv(2, seed=0, workers=2, **KWARGS)
    try:
        venv.reset()
        with pytest.raises(RuntimeError, match=r"0\.\.5"):
            venv.step(np.array([0, 9]))
    finally:
        venv.close()


def test_ppo_learns_a_few_steps_on_it():
    from stable_baselines3 import PPO

    venv = CrowdVecEnv(4, seed=0, **KWARGS)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64


def random_case(seed: int) -> tuple[int, int, dict]:
    """Sub-envs, first seed and CrowdEnv arguments drawn from ``seed`` (the variant cycles with it)."""
    rng = np.random.default_rng(seed)
    pick = lambda options: options[int(rng.integers(len(options)))]  # noqa: E731
    kwargs = dict(
        scenario=pick(["random", "crowd", "running", "mixed"]),
        task=pick(["navigation", "guiding", "following", "mixed"]),
        observation=VARIANTS[seed % len(VARIANTS)],
        history=pick([1, 1, 2]),
        actions=pick(["discrete", "continuous"]),
        action_repeat=pick([1, 1, 3]),
        max_time=float(pick([2.0, 3.0, 5.0])),
        maps=pick([None, ("open", "indoor"), ("station",)]),
        scenario_params={
            "n_pedestrians": int(rng.integers(1, 25)),
            "crowd_behaviour": pick(["aware", "attentive", "oblivious"]),
        },
        waypoints=bool(pick([False, True])),
        reward_config=pick(
            [
                None,
                {
                    "progress_per_metre": 1.5,
                    "progress_away_per_metre": 3.0,
                    "contact_weight": 0.2,
                    "safety_zone": "yield",
                },
            ]
        ),
    )
    kwargs["lookahead"] = kwargs["actions"] == "discrete" and seed % 2 == 0  # no draw: the other cases stay
    return int(rng.integers(2, 7)), int(rng.integers(1000)), kwargs


def check_random_case(seed: int, steps: int) -> None:
    n, first, kwargs = random_case(seed)
    venv = CrowdVecEnv(n, seed=first, **kwargs)
    try:
        obs = venv.reset()
        acts = actions_for(CrowdEnv(actions=kwargs["actions"]), n, steps, seed=seed)
        compare_with_singles(venv, [first + i for i in range(n)], acts, obs)
    finally:
        venv.close()


@pytest.mark.parametrize("seed", range(12))
def test_batched_equals_single_envs_for_random_cases(seed):
    """Random seeds, scenarios, tasks, variants, maps and crowds: every step's obs, reward, done, info equal."""
    check_random_case(seed, steps=40)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12, 60))
def test_batched_equals_single_envs_for_many_random_cases(seed):
    check_random_case(seed, steps=120)


def test_the_random_cases_cover_every_variant_task_and_map():
    cases = [random_case(seed)[2] for seed in range(12)]
    assert {c["observation"] for c in cases} == set(VARIANTS)
    assert {c["task"] for c in cases} >= {"navigation", "guiding", "following", "mixed"}
    assert {c["maps"] for c in cases} == {None, ("open", "indoor"), ("station",)}
    assert {c["waypoints"] for c in cases} == {False, True}
    assert {c["reward_config"] is None for c in cases} == {False, True}
    assert {c["action_repeat"] for c in cases} == {1, 3}
    assert {c["lookahead"] for c in cases} == {False, True}
    assert any(c["waypoints"] and c["maps"] for c in cases)  # waypoints where there are walls


def test_batched_equals_single_envs_following_recorded_people():
    """A recorded VIP's follow distance (1.5 m, the task's) reaches the batch's reward as the single env's: the
    episodes close on the VIP from within 4 m, where the paper's condition and the task's differ."""
    params = {"crowd_model": "fitted", "robot": "walking", "replay": "reactive", "window": 20.0}
    reward = {"progress_per_metre": 1.5, "progress_away_per_metre": 3.0}
    kwargs = dict(scenario="recorded", task="following", max_time=8.0, scenario_params=params, reward_config=reward)
    venv = CrowdVecEnv(3, seed=5, **kwargs)
    try:
        obs = venv.reset()
        assert [env.episode.task.config.follow_distance for env in venv.envs] == [1.5] * 3
        compare_with_singles(venv, [5, 6, 7], np.zeros((60, 3), dtype=int), obs)  # forward: towards the VIP
        assert venv._batch._follow.tolist() == [1.5] * 3
    finally:
        venv.close()
