"""Behaviour cloning: the teacher's actions as the agents' discrete actions, every variant's view of the
demonstrations, the fit, and a training run that starts from it."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from hybridnav import cli, run_episode, scenarios
from hybridnav.agents.env import DISCRETE_ACTIONS, action_table
from hybridnav.agents.imitation import DEMONSTRATION_SEED_OFFSET, Demonstrations, clone, demonstrate, nearest_action
from hybridnav.agents.observation import SLICES, VARIANTS, ObservationEncoder, index_table
from hybridnav.agents.policy import load_policy
from hybridnav.agents.train import STAGES, TrainConfig, make_env, make_model, train
from hybridnav.episode import Episode
from hybridnav.interface import Command
from hybridnav.tasks import TASK_FLAGS, TASKS, TaskFlag

CONDITIONS = (("random", "running"), ("open", "indoor"))


@pytest.fixture(scope="module")
def demonstrations() -> Demonstrations:
    return demonstrate(4, *CONDITIONS, teacher="reference")


def test_nearest_action_maps_each_action_to_itself_and_a_command_to_the_closest():
    assert [nearest_action(v, w) for v, w in DISCRETE_ACTIONS] == list(range(len(DISCRETE_ACTIONS)))
    assert nearest_action(0.2, 0.1) == 0  # nearly straight at speed: forward
    assert nearest_action(0.01, 0.0) == 1  # stop
    assert nearest_action(0.12, 0.6) == 2 and nearest_action(0.12, -0.6) == 3
    assert nearest_action(0.0, 2.0) == 4 and nearest_action(0.02, -1.5) == 5


def test_demonstrations_record_every_step_of_the_executed_discrete_actions(demonstrations: Demonstrations):
    assert len(demonstrations.outcomes) == 4
    assert demonstrations.observations_complete.shape == (len(demonstrations.actions), 504)
    assert demonstrations.observations_complete.dtype == np.float32
    assert set(np.unique(demonstrations.actions)) <= set(range(len(DISCRETE_ACTIONS)))
    # Without noise the robot drives the labels: the first episode replayed with them ends the same way and
    # shows the same observations.
    quiet = demonstrate(1, *CONDITIONS, teacher="reference", noise=0.0)
    first = next(scenarios.rotation(1, DEMONSTRATION_SEED_OFFSET, CONDITIONS[0], TASKS, CONDITIONS[1]))
    replay = _Replay(quiet.actions)
    result = run_episode(first, replay)
    assert result.outcome == quiet.outcomes[0] and result.steps == len(quiet.actions)
    assert np.array_equal(np.array(replay.seen), quiet.observations_complete)


def test_noise_executes_random_actions_and_keeps_the_teachers_labels():
    w = next(r["index"] for r in index_table("complete") if r["name"].endswith("robot_w"))

    def executed_differs(d: Demonstrations) -> float:
        """Share of steps whose next observation's last turn rate is not the label's."""
        return float(np.mean(d.observations_complete[1:, w] != DISCRETE_ACTIONS[d.actions[:-1], 1]))

    quiet = demonstrate(1, *CONDITIONS, teacher="reference", noise=0.0)
    noisy = demonstrate(1, *CONDITIONS, teacher="reference", noise=0.5)
    assert executed_differs(quiet) == 0.0
    assert 0.2 < executed_differs(noisy) < 0.6  # half the steps random, a third of those the label's turn rate
    assert noisy.actions[0] == quiet.actions[0]  # the same first situation gets the same label
    assert np.array_equal(noisy.observations_complete[0], quiet.observations_complete[0])


class _Replay:
    """Drives the recorded actions and encodes what it sees, as the recorder does."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.seen = iter(actions), []
        self.encoder = ObservationEncoder("complete", waypoints=True)
        self.table = DISCRETE_ACTIONS

    def reset(self, info) -> None:
        self.encoder.reset(info)
        self.table = action_table(info.robot)

    def act(self, obs):
        self.seen.append(self.encoder.encode(obs).astype(np.float32))
        v, w = self.table[next(self.actions)]
        return Command(float(v), float(w))


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_variant_sees_the_demonstrations_as_its_encoder_would(variant: str):
    sc = scenarios.make("crowd", seed=3, task="guiding", map="indoor")
    complete, own = ObservationEncoder("complete", waypoints=True), ObservationEncoder(variant, waypoints=True)
    episode = Episode(sc)
    complete.reset(episode.info)
    own.reset(episode.info)
    rows, expected = [], []
    for _ in range(30):
        obs = episode.observe()
        rows.append(complete.encode(obs).astype(np.float32))
        expected.append(own.encode(obs).astype(np.float32))
        episode.step(0.2, 0.3)
    d = Demonstrations(np.array(rows), np.zeros(len(rows), dtype=np.int64), ("running",))
    assert np.array_equal(d.observations(variant), np.array(expected))


def test_demonstrations_do_not_depend_on_the_worker_count_and_read_back(demonstrations: Demonstrations, tmp_path: Path):
    parallel = demonstrate(4, *CONDITIONS, teacher="reference", workers=2)
    assert np.array_equal(parallel.observations_complete, demonstrations.observations_complete)
    assert np.array_equal(parallel.actions, demonstrations.actions) and parallel.outcomes == demonstrations.outcomes
    demonstrations.save(tmp_path / "d.npz")
    back = Demonstrations.load(tmp_path / "d.npz")
    assert np.array_equal(back.observations_complete, demonstrations.observations_complete)
    assert np.array_equal(back.actions, demonstrations.actions) and back.outcomes == demonstrations.outcomes


def test_clone_fits_the_policy_to_the_teachers_actions(demonstrations: Demonstrations):
    torch.manual_seed(0)
    model = make_model(TrainConfig(n_envs=2, batch_size=128), make_env(TrainConfig(n_envs=2), STAGES[0]))
    x = torch.as_tensor(demonstrations.observations("complete"))
    y = torch.as_tensor(demonstrations.actions)

    def accuracy() -> float:
        with torch.no_grad():
            return float((model.policy.get_distribution(x).distribution.probs.argmax(1) == y).float().mean())

    before = accuracy()
    losses = clone(model.policy, demonstrations, "complete", epochs=8)
    assert all(b < a for a, b in itertools.pairwise(losses))
    assert losses[-1] < 0.5 * losses[0]
    majority = np.bincount(demonstrations.actions).max() / len(demonstrations.actions)
    assert accuracy() >= 0.8 > majority + 0.3 > before  # far above always taking the commonest action


def test_a_run_starts_from_the_clone_and_records_it(demonstrations: Demonstrations, tmp_path: Path):
    demonstrations.save(tmp_path / "d.npz")
    config = TrainConfig(
        steps=256, n_envs=2, n_steps=128, batch_size=128, eval_every=256, eval_episodes=3,
        demonstrations=str(tmp_path / "d.npz"), imitation_epochs=2,
    )  # fmt: skip
    out = train(config, tmp_path / "run", progress=False)
    record = json.loads((out / "imitation.json").read_text())
    assert record["steps"] == len(demonstrations.actions) and len(record["losses"]) == 2
    rows = (out / "eval.csv").read_text().splitlines()
    assert rows[1].startswith("0,")  # the clone is evaluated before PPO's first step
    with pytest.raises(ValueError, match=r"TrainConfig\.demonstrations: 'nowhere\.npz' not found"):
        train(TrainConfig(steps=256, n_envs=2, demonstrations="nowhere.npz"), tmp_path / "other", progress=False)


def test_a_critic_warmup_trains_the_value_function_alone(demonstrations: Demonstrations, tmp_path: Path):
    """During ``critic_warmup`` steps after cloning, the policy stays the clone (saved as ``best`` at step 0);
    the value function learns; afterwards both do."""
    demonstrations.save(tmp_path / "d.npz")
    runs = {}
    for warmup in (256, 128):
        config = TrainConfig(
            steps=256, n_envs=2, n_steps=64, batch_size=64, eval_every=10**6, eval_episodes=2,
            demonstrations=str(tmp_path / "d.npz"), imitation_epochs=1, critic_warmup=warmup,
        )  # fmt: skip
        out = train(config, tmp_path / f"warmup{warmup}", progress=False)
        clone_, final = (torch.load(out / f"{c}.pt", weights_only=True) for c in ("best", "final"))
        runs[warmup] = {name: torch.equal(clone_[name], final[name]) for name in final}
    policy = [n for n in runs[256] if n.startswith(("features_extractor.", "mlp_extractor.policy_net", "action_net"))]
    value = [n for n in runs[256] if n.startswith(("mlp_extractor.value_net", "value_net")) and n.endswith("weight")]
    assert len(policy) >= 10 and len(value) == 3
    assert all(runs[256][name] for name in policy) and not any(runs[256][name] for name in value)
    assert not all(runs[128][name] for name in policy)  # thawed after 128 steps: the policy learns again
    with pytest.raises(ValueError, match="critic_warmup"):
        TrainConfig(critic_warmup=100)


def test_a_rehearsal_keeps_the_policy_near_the_clone_with_a_decaying_weight(
    demonstrations: Demonstrations, tmp_path: Path
):
    """With ``imitation_weight`` the policy is fitted to the demonstrations again after each PPO update, at
    that fraction of the learning rate, falling linearly over ``imitation_decay`` steps: PPO's final policy
    is further from the teacher than the rehearsed one."""
    demonstrations.save(tmp_path / "d.npz")
    x, y = torch.as_tensor(demonstrations.observations("complete")), torch.as_tensor(demonstrations.actions)
    fit, weights = {}, {}
    for weight in (0.0, 2.0):
        config = TrainConfig(
            steps=1024, n_envs=2, n_steps=64, batch_size=64, learning_rate=1e-3, eval_every=10**6, eval_episodes=2,
            demonstrations=str(tmp_path / "d.npz"), imitation_epochs=1, imitation_weight=weight, imitation_decay=1024,
        )  # fmt: skip
        out = train(config, tmp_path / f"weight{weight}", progress=False)
        policy, _ = load_policy(out / "final")
        with torch.no_grad():
            fit[weight] = float(-policy.get_distribution(x).log_prob(y).mean())
        log = list(csv.DictReader((out / "logs" / "progress.csv").open()))
        weights[weight] = [float(r["imitation/weight"]) for r in log if r.get("imitation/weight")]
    assert fit[2.0] < fit[0.0]
    assert weights[0.0] == []  # no rehearsal without a weight
    steps = [128 * k for k in range(1, 8)]  # after each update but the last: 7 of the 8 rollouts start after one
    assert weights[2.0] == pytest.approx([2.0 * (1 - s / 1024) for s in steps])
    with pytest.raises(ValueError, match="imitation_weight"):
        TrainConfig(imitation_weight=1.0)


def test_the_demonstrate_command_names_an_unknown_teacher_or_map(tmp_path: Path, capsys: pytest.CaptureFixture):
    with pytest.raises(SystemExit):
        cli.main(["demonstrate", "--teacher", "ompl+nowhere", "--out", str(tmp_path / "d.npz")])
    assert "--teacher='ompl+nowhere' is invalid: planner 'nowhere' is unknown" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["demonstrate", "--maps", "open,atlantis", "--out", str(tmp_path / "d.npz")])
    assert "--maps='open,atlantis' is invalid: map: unknown map 'atlantis'" in capsys.readouterr().err
    assert not (tmp_path / "d.npz").exists()


def test_demonstrations_in_the_real_world_label_the_walking_robots_actions():
    from hybridnav.agents.train import WORLDS
    from hybridnav.sim.robot import ROBOT_PROFILES

    table = action_table(ROBOT_PROFILES["walking"])
    assert [nearest_action(v, w, table) for v, w in table] == list(range(len(table)))
    assert nearest_action(1.0, 0.1, table) == 0 and nearest_action(0.2, 0.0, table) == 1
    assert nearest_action(0.2, 0.1) == 0  # the same command is forward for the paper's robot
    world = WORLDS["real"]
    runs = list(scenarios.rotation(9, 0, world.stages[-1].scenarios, TASKS, ("open", "indoor"), world.params))
    maps = [sc.map.name.split()[0] for sc in runs]
    assert maps == ["open"] * 3 + ["indoor"] * 3 + ["recorded"] * 3  # a recording is one pair: its scene
    assert all(sc.params.robot == "walking" for sc in runs)
    d = demonstrate(2, ("recorded",), ("open",), teacher="reference", params=world.params, noise=0.0)
    replay = _Replay(d.actions)
    first = next(scenarios.rotation(1, DEMONSTRATION_SEED_OFFSET, ("recorded",), TASKS, ("open",), world.params))
    result = run_episode(first, replay)
    assert result.outcome == d.outcomes[0] and np.array_equal(
        np.array(replay.seen), d.observations_complete[: result.steps]
    )


def test_demonstrations_of_some_tasks_keep_the_steps_of_their_flags(demonstrations: Demonstrations):
    x = demonstrations.observations_complete.copy()
    flag = SLICES["flag"].start
    x[:, flag] = np.arange(len(x)) % len(TaskFlag)  # every flag in turn
    every = Demonstrations(x, demonstrations.actions, demonstrations.outcomes)
    assert every.of_tasks(TASKS) is every
    kept = every.of_tasks(("navigation", "guiding"))
    rows = np.flatnonzero(np.arange(len(x)) % len(TaskFlag) <= TaskFlag.FOLLOWING_GUIDE)
    np.testing.assert_array_equal(kept.observations_complete, x[rows])
    np.testing.assert_array_equal(kept.actions, demonstrations.actions[rows])
    assert kept.outcomes == every.outcomes
    assert sorted(f for flags in TASK_FLAGS.values() for f in flags) == list(TaskFlag)  # each flag one task's


def test_a_rehearsal_of_some_tasks_fits_their_steps_alone(demonstrations: Demonstrations, tmp_path: Path, monkeypatch):
    """``rehearsal_tasks``: cloning fits every step, the rehearsal only those of the named tasks; a rehearsal of
    tasks the demonstrations hold no step of is refused naming the setting."""
    import hybridnav.agents.train as train_module

    x = demonstrations.observations_complete.copy()
    flag = SLICES["flag"].start
    x[: len(x) // 2, flag], x[len(x) // 2 :, flag] = TaskFlag.NAVIGATION, TaskFlag.REQUESTING_GUIDE
    Demonstrations(x, demonstrations.actions, demonstrations.outcomes).save(tmp_path / "d.npz")
    rehearsed = []

    class Recorded(train_module.Rehearsal):
        def __init__(self, policy, fit, *args, **kwargs):
            rehearsed.append(len(fit.actions))
            super().__init__(policy, fit, *args, **kwargs)

    monkeypatch.setattr(train_module, "Rehearsal", Recorded)
    config = TrainConfig(
        steps=128, n_envs=2, n_steps=64, batch_size=64, eval_every=10**6, eval_episodes=2,
        demonstrations=str(tmp_path / "d.npz"), imitation_epochs=1, imitation_weight=0.3, rehearsal_tasks=("guiding",),
    )  # fmt: skip
    out = train(config, tmp_path / "run", progress=False)
    assert rehearsed == [len(x) - len(x) // 2]
    assert json.loads((out / "imitation.json").read_text())["steps"] == len(x)  # the clone saw them all
    with pytest.raises(ValueError, match=r"TrainConfig.rehearsal_tasks=\('following',\) is invalid: .* no steps"):
        train(dataclasses.replace(config, rehearsal_tasks=("following",)), tmp_path / "none", progress=False)
