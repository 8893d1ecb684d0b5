"""Training the semantic agents: PPO on the batched env with a pedestrian curriculum.

Reads top to bottom: :class:`TrainConfig` → :func:`make_env` → :func:`train`
(PPO + :class:`CurriculumCallback`, which also evaluates on held-out seeds
and keeps the best weights). One agent serves all three tasks: every
episode draws navigation, guiding or following, and the task flag tells
them apart. The four agents differ only in ``variant``.

Run: ``hybridnav train --agent complete`` (its options are :class:`TrainConfig`'s fields: ``--help``).
"""

from __future__ import annotations

import csv
import json
import platform
import re
import shutil
import time
from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import VecMonitor

from hybridnav import scenarios
from hybridnav.agents.config import VALIDATION_EPISODES, TrainConfig
from hybridnav.agents.imitation import Demonstrations, Rehearsal, clone
from hybridnav.agents.policy import SDRLPlanner, policy_kwargs, save_policy
from hybridnav.agents.vec_env import CrowdVecEnv
from hybridnav.episode import run_episode
from hybridnav.settings import SettingError
from hybridnav.tasks import TASKS

__all__ = [
    "AGENT_NAME",
    "CANDIDATES",
    "HELD_OUT",
    "REAL_HELD_OUT",
    "REAL_STAGES",
    "RESUMABLE",
    "RUN_FILES",
    "STAGES",
    "WORLDS",
    "Condition",
    "CurriculumCallback",
    "Stage",
    "TrainConfig",
    "World",
    "check_agent_name",
    "check_resume",
    "choice",
    "episode_outcomes",
    "evaluate",
    "imitate",
    "make_model",
    "median_run",
    "next_stage",
    "ship",
    "stage_params",
    "stage_reward",
    "stage_scenarios",
    "start_afresh",
    "train",
    "validate",
    "validation_conditions",
]


@dataclass(frozen=True)
class Stage:
    """A curriculum stage: which scenarios, on which maps, with how many pedestrians (the world's crowd)."""

    scenarios: tuple[str, ...]
    n_pedestrians: int
    maps: tuple[str, ...] = ("open",)
    smooth: bool = True  # the reward's smoothness terms (False: all three 0 in this stage)


STAGES = (
    Stage(("random",), 4, smooth=False),
    Stage(("random",), 4, ("open", "indoor"), smooth=False),
    Stage(("random", "crowd"), 10, ("open", "indoor")),
    Stage(("random", "crowd", "running"), 15, ("open", "indoor")),
    Stage(("random", "crowd", "running"), 20, ("open", "indoor")),
)
"""The default curriculum: more and more varied pedestrians who do not all make way, walls from the second
stage on (a new generated indoor floor every indoor episode), ending at the benchmark's conditions or harder
(its indoor cell has 15 pedestrians, the last stage 20). Walls come with few people first: a ladder that adds
both at once stalls there. The smoothness terms of the reward come in from the third stage: priced from the
start, every change of command makes exploring dear enough that the policy freezes on one action (the trials:
``docs/results.md``)."""


_NO_SMOOTHING = {"smooth_w": 0.0, "smooth_v": 0.0, "smooth_flip": 0.0}


def stage_reward(config: TrainConfig, stage: Stage) -> dict:
    """The reward overrides of ``stage`` in ``config``'s run: the config's, without smoothing where the stage says."""
    return dict(config.reward) if stage.smooth else {**config.reward, **_NO_SMOOTHING}


EVAL_SEED_OFFSET = 1_000_000
"""Evaluation seeds during training start here; training draws its own from the env generators."""
VALIDATION_SEED_OFFSET = 1_100_000
"""Seeds of :func:`validate`'s best-versus-final validation (neither training's nor the benchmark's)."""


def stage_scenarios(config: TrainConfig, stage: Stage) -> tuple[str, ...]:
    """The scenarios of ``stage`` in ``config``'s run: the config's, if it names any, else the stage's."""
    return config.scenarios or stage.scenarios


def stage_params(config: TrainConfig, stage: Stage) -> dict[str, Any]:
    """The scenario parameters of ``stage``'s episodes in ``config``'s run: its crowd size and the world's."""
    return {**WORLDS[config.world].params, "n_pedestrians": stage.n_pedestrians}


def make_env(config: TrainConfig, stage: Stage) -> VecMonitor:
    env = CrowdVecEnv(
        config.n_envs,
        seed=config.seed,
        workers=config.workers,
        scenario=stage_scenarios(config, stage),
        task=config.tasks,
        observation=config.agent,
        history=config.history,
        action_repeat=config.action_repeat,
        max_time=config.max_time,
        reward_config=stage_reward(config, stage),
        scenario_params=stage_params(config, stage),
        maps=stage.maps,
        waypoints=config.waypoints,
        lookahead=config.lookahead,
    )
    return VecMonitor(env)


def learning_rate(config: TrainConfig, steps: int) -> float:
    """The learning rate after ``steps`` of the run: ``config.learning_rate``, falling linearly to zero over
    the last ``config.lr_anneal`` of ``config.steps`` (constant with ``lr_anneal`` 0)."""
    if not config.lr_anneal:
        return config.learning_rate
    anneal = config.lr_anneal * config.steps
    return config.learning_rate * min(1.0, max(0.0, (config.steps - steps) / anneal))


def make_model(config: TrainConfig, env) -> PPO:
    """A fresh PPO learner with the config's hyperparameters and network."""
    return PPO(
        "MlpPolicy",
        env,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        policy_kwargs=policy_kwargs(config.network),
        seed=config.seed,
        device="cpu",
    )


@dataclass(frozen=True)
class Condition:
    """A held-out condition of the agents' evaluations: a scenario, a task and the scenario's parameters."""

    label: str
    scenario: str
    task: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def make(self, seed: int) -> scenarios.Scenario:
        return scenarios.make(self.scenario, seed=seed, task=self.task, **self.params)


HELD_OUT = (
    Condition("random", "random", "navigation", {"n_pedestrians": 20, "speed": 0.3}),
    Condition("crowd", "crowd", "navigation", {"n_pedestrians": 20, "speed": 0.3}),
    Condition("running", "running", "navigation", {"n_pedestrians": 20, "speed": 1.0}),
    Condition("indoor", "crowd", "navigation", {"map": "indoor", "n_pedestrians": 15, "speed": 0.3}),
    Condition("guiding-random", "random", "guiding", {"n_pedestrians": 20, "speed": 0.3}),
    Condition("following-random", "random", "following", {"n_pedestrians": 20, "speed": 0.3}),
)
"""The conditions a run is evaluated (during training) and validated (before it ships) on: the cells of the
agents' benchmark, ``eval/protocols/agents.toml`` (a test keeps them equal), on seeds of their own. The last
curriculum stage's mix (runners on indoor floors among 20 people) is too hard for every planner, the MPC
included, for a selection to tell a good run from the trivial reference planner; on these cells a good
planner leads it (``docs/results.md``)."""


REAL_TRAINING_SPAN = (0.0, 0.6)
"""The part of each recording (fractions of its duration, ``ScenarioParams.span``) the ``real`` world trains on."""
REAL_VALIDATION_SPAN = (0.6, 0.8)
"""The part its evaluations during training and its validation replay: people and windows training never saw.
The last 20 % is left for testing the agents trained there."""
REAL_WINDOW = 30.0  # [s] the held-out recorded windows (the validation and test parts are short)

_FITTED = {"crowd_model": "fitted", "group_size": (2, 4), "standing_share": 0.25, "robot": "walking"}
_REPLAYED = {"crowd_model": "fitted", "robot": "walking", "span": REAL_VALIDATION_SPAN, "window": REAL_WINDOW}

REAL_STAGES = (
    Stage(("random",), 4, smooth=False),
    Stage(("random", "crowd"), 10, ("open", "indoor"), smooth=False),
    Stage(("crowd", "recorded"), 15, ("open", "indoor")),
    Stage(("crowd", "recorded"), 20, ("open", "indoor")),
)
"""The ``real`` world's curriculum: the fitted crowd (:mod:`hybridnav.sim.fitted`) in the open room, then on
generated indoor floors too, then among recorded people (reactive replays of the shipped recordings' first
60 %, :data:`REAL_TRAINING_SPAN`; a recorded episode's map is its scene). The station map is left for testing."""

REAL_HELD_OUT = (
    Condition("recorded", "recorded", "navigation", {**_REPLAYED, "replay": "reactive"}),
    Condition("recorded-exact", "recorded", "navigation", {**_REPLAYED, "replay": "exact"}),
    Condition("fitted-open", "crowd", "navigation", {**_FITTED, "n_pedestrians": 20}),
    Condition("fitted-indoor", "crowd", "navigation", {**_FITTED, "map": "indoor", "n_pedestrians": 15}),
    Condition("guiding-recorded", "recorded", "guiding", {**_REPLAYED, "replay": "reactive"}),
    Condition("following-recorded", "recorded", "following", {**_REPLAYED, "replay": "reactive"}),
)
"""The ``real`` world's held-out conditions: recorded people of the validation part of each recording
(:data:`REAL_VALIDATION_SPAN`), and the fitted crowd on seeds of their own."""


@dataclass(frozen=True)
class World:
    """What a run trains in (``TrainConfig.world``): its curriculum, the conditions it is evaluated and validated
    on, and the scenario parameters of all its training episodes."""

    stages: tuple[Stage, ...]
    conditions: tuple[Condition, ...]
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def robot_v_max(self) -> float:
        """[m/s] the top speed of the robot its episodes run."""
        return scenarios.ScenarioParams(**self.params).world.robot.v_max


WORLDS = {
    "paper": World(STAGES, HELD_OUT),
    "real": World(
        REAL_STAGES, REAL_HELD_OUT, {**_FITTED, "replay": "reactive", "span": REAL_TRAINING_SPAN, "window": 60.0}
    ),
}
"""The worlds of :data:`~hybridnav.agents.config.TRAINING_WORLDS`: the paper's (its people at 0.3 m/s, the
0.22 m/s robot) and people as they really move (the fitted crowd and recorded replays, the walking robot)."""


def held_out(tasks: tuple[str, ...] = TASKS, world: str = "paper") -> tuple[Condition, ...]:
    """The held-out conditions of ``world`` (:data:`HELD_OUT` for the paper's) of ``tasks`` (a run trained on
    some tasks is evaluated on those)."""
    return tuple(c for c in WORLDS[world].conditions if c.task in tasks)


def episode_outcomes(
    planner, episodes: int, seed0: int = EVAL_SEED_OFFSET, conditions: tuple[Condition, ...] = HELD_OUT
) -> list[tuple[str, str]]:
    """``(condition label, outcome)`` of ``planner`` on ``episodes`` held-out episodes, in order: episode ``k``
    runs condition ``k mod len(conditions)`` with seed ``seed0 + k``."""
    outcomes = []
    for k in range(episodes):
        condition = conditions[k % len(conditions)]
        outcomes.append((condition.label, run_episode(condition.make(seed0 + k), planner).outcome))
    return outcomes


def evaluate(
    planner, episodes: int, seed0: int = EVAL_SEED_OFFSET, conditions: tuple[Condition, ...] = HELD_OUT
) -> dict[str, float]:
    """Success rate of ``planner`` on ``episodes`` held-out episodes (:func:`episode_outcomes`): overall (every
    condition weighs the same) and per condition (``success_<label>``)."""
    per: dict[str, list[bool]] = {}
    for label, outcome in episode_outcomes(planner, episodes, seed0, conditions):
        per.setdefault(f"success_{label}", []).append(outcome == "success")
    rates = {key: float(np.mean(v)) for key, v in per.items()}
    return {"success": float(np.mean(list(rates.values()))), **rates}


def next_stage(config: TrainConfig, n_stages: int, stage: int, rate: float | None, steps: int) -> int:
    """The curriculum's stage after ``steps`` environment steps, in ``stage`` with rolling success ``rate``
    (``None`` while the window is not full): one up at ``config.advance``, one down at ``config.fall_back``,
    and never below the schedule's floor, stage ``steps // config.stage_steps`` (the last at most)."""
    floor = min(steps // config.stage_steps, n_stages - 1) if config.stage_steps else 0
    if rate is not None and rate >= config.advance and stage + 1 < n_stages:
        stage += 1
    elif rate is not None and rate <= config.fall_back and stage > 0:
        stage -= 1
    return max(stage, floor)


class CurriculumCallback(BaseCallback):
    """Moves through the curriculum's ``stages`` (:func:`next_stage`); evaluates and saves the best weights."""

    def __init__(self, config: TrainConfig, out: Path, stages: tuple[Stage, ...]) -> None:
        super().__init__()
        self.config, self.out, self.stages = config, out, stages
        self.stage = 0
        self.outcomes: deque[bool] = deque(maxlen=config.window)
        self.next_eval = config.eval_every
        self.best = -1.0
        self.frozen: list[torch.nn.Parameter] = []  # the policy's, while only the critic learns
        self.rehearsal: Rehearsal | None = None  # with imitation_weight: cloning kept up after each PPO update
        self.history: list[dict] = []
        self.started = time.time()

    def _set_stage(self, stage: int) -> None:
        self.stage = stage
        s = self.stages[stage]
        self.training_env.set_attr("scenarios", stage_scenarios(self.config, s))
        self.training_env.set_attr("scenario_params", stage_params(self.config, s))
        self.training_env.set_attr("maps", s.maps)
        self.training_env.set_attr("reward_config", stage_reward(self.config, s))
        self.outcomes.clear()

    def freeze_policy(self) -> None:
        """Only the value function learns for the rollouts up to ``critic_warmup`` steps (thawed on the first
        step past it, :meth:`_on_step`): the shared features, the policy's layers and its action head are frozen."""
        p = self.model.policy
        self.frozen = [*p.pi_features_extractor.parameters(), *p.mlp_extractor.policy_net.parameters()]
        self.frozen += [*p.action_net.parameters()]
        for parameter in self.frozen:
            parameter.requires_grad_(False)

    def _on_rollout_start(self) -> None:
        """After each PPO update (a rollout starts after one, but for the run's first): the rehearsal's
        minibatches, as many as the update had, at ``imitation_weight`` × the learning rate, decaying."""
        if self.rehearsal is None or self.frozen or self.num_timesteps == 0:
            return
        c = self.config
        weight = c.imitation_weight * (max(0.0, 1 - self.num_timesteps / c.imitation_decay) if c.imitation_decay else 1)
        if weight > 0:
            batches = c.n_epochs * -(-c.n_envs * c.n_steps // c.batch_size)
            loss = self.rehearsal.step(batches, c.batch_size, weight * learning_rate(c, self.num_timesteps))
            self.logger.record("imitation/loss", loss)
        self.logger.record("imitation/weight", weight)

    def _on_rollout_end(self) -> None:
        """Before each PPO update: its learning rate (:func:`learning_rate`; SB3 logs it as train/learning_rate)."""
        if self.config.lr_anneal:
            self.model.lr_schedule = ConstantSchedule(learning_rate(self.config, self.num_timesteps))

    def _on_step(self) -> bool:
        if self.frozen and self.num_timesteps > self.config.critic_warmup:
            for parameter in self.frozen:
                parameter.requires_grad_(True)
            self.frozen = []
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.outcomes.append(bool(info.get("is_success", False)))
        rate = float(np.mean(self.outcomes)) if len(self.outcomes) == self.outcomes.maxlen else None
        stage = next_stage(self.config, len(self.stages), self.stage, rate, self.num_timesteps)
        if stage != self.stage:
            self._set_stage(stage)
        self.logger.record("curriculum/stage", self.stage)
        if self.outcomes:
            self.logger.record("curriculum/success", float(np.mean(self.outcomes)))
        if self.config.lookahead:  # the share of the actions the check replaced, averaged over each log's steps
            replaced = float(np.mean([info["overridden"] for info in self.locals["infos"]]))
            self.logger.record_mean("curriculum/overridden", replaced)
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.config.eval_every
            self._evaluate()
        return True

    def _evaluate(self) -> None:
        planner = SDRLPlanner(
            policy=self.model.policy,
            variant=self.config.agent,
            history=self.config.history,
            waypoints=self.config.waypoints,
            action_repeat=self.config.action_repeat,
            robot_v_max=WORLDS[self.config.world].robot_v_max,
            lookahead=checked(self.config.lookahead),
        )
        self.model.policy.set_training_mode(False)
        # Always the same held-out conditions, whatever the stage: one learning curve over the whole run.
        conditions = held_out(self.config.tasks, self.config.world)
        scores = evaluate(planner, self.config.eval_episodes, conditions=conditions)
        row = {
            "steps": self.num_timesteps,
            "wall_s": round(time.time() - self.started, 1),
            "stage": self.stage,
            **scores,
        }
        self.history.append(row)
        for k, v in scores.items():
            self.logger.record(f"eval/{k}", v)
        with open(self.out / "eval.csv", "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(row))
            if f.tell() == 0:
                writer.writeheader()
            writer.writerow(row)
        if scores["success"] > self.best:
            self.best = scores["success"]
            save_policy(self.model.policy, self.out / "best", self.metadata(scores))

    def metadata(self, scores: dict[str, float]) -> dict:
        return {
            "variant": self.config.agent,
            "history": self.config.history,
            "waypoints": self.config.waypoints,
            "action_repeat": self.config.action_repeat,
            "world": self.config.world,
            "robot_v_max": WORLDS[self.config.world].robot_v_max,
            "network": self.config.network,
            "steps": self.num_timesteps,
            "wall_time_s": round(time.time() - self.started, 1),
            "stage": self.stage,
            "config": asdict(self.config),
            "eval": scores,
            "versions": {
                "python": platform.python_version(),
                "torch": torch.__version__,
                "stable_baselines3": stable_baselines3.__version__,
                "numpy": np.__version__,
            },
        }


RESUMABLE = ("steps", "workers")
"""The settings a resumed run may change: its budget, and the processes its env steps on (the env's steps are
the same whatever their number). Any other setting changes what is trained: a resume with another one is
refused (:func:`check_resume`)."""
RUN_FILES = (
    "checkpoint.zip",
    "curriculum.json",
    "config.json",
    "eval.csv",
    "imitation.json",
    "validation.json",
    "learning_curve.png",
    *(f"{c}{s}" for c in ("best", "final") for s in (".pt", ".json")),
)
"""What :func:`train` writes into a run folder (and ``logs/``): what a fresh start there removes first."""


def check_resume(config: Any, out: Path, resumable: tuple[str, ...] = RESUMABLE) -> None:
    """Refuse to resume the run in ``out`` with ``config`` (a :class:`TrainConfig`, or another run's settings
    dataclass) if any setting but ``resumable`` differs from the run's (``out/config.json``), naming the setting,
    both values and what to do. A setting the run's file lacks (one added after the run started) counts as
    its default."""
    stored_file = out / "config.json"
    advice = f"rerun with --force (train(..., resume=False)) to start afresh in {out}, or choose a new --out"
    try:
        stored = json.loads(stored_file.read_text(encoding="utf-8"))
        if not isinstance(stored, dict):
            raise ValueError(f"a JSON {type(stored).__name__}, not an object")
    except (OSError, ValueError) as err:
        raise ValueError(f"{out}: the run cannot be resumed: {stored_file} is unreadable ({err}); {advice}") from None
    current = json.loads(json.dumps(asdict(config), default=str))  # as config.json holds it (tuples as lists)
    defaults = {f.name: f.default for f in fields(config) if f.default is not MISSING}
    defaults = json.loads(json.dumps(defaults, default=str))
    for key in current:
        if key not in resumable and stored.get(key, defaults.get(key)) != current[key]:
            raise SettingError(
                f"{type(config).__name__}.{key}={getattr(config, key)!r} is invalid; allowed: {stored.get(key)!r}, "
                f"the setting of the run being resumed in {out} ({stored_file}): a resumed run keeps every setting "
                f"but {list(resumable)}; {advice}"
            )


def start_afresh(out: Path, files: tuple[str, ...] = RUN_FILES) -> None:
    """Remove what an earlier run wrote into ``out`` (``files``, :data:`RUN_FILES` of a training, and ``logs/``),
    nothing else."""
    for name in files:
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "logs", ignore_errors=True)


def train(
    config: TrainConfig,
    out: str | Path,
    resume: bool = True,
    progress: bool = True,
    stages: tuple[Stage, ...] | None = None,
) -> Path:
    """Train one agent into ``out`` (``best.pt/.json``, ``final.pt/.json``, logs, learning curve) through the
    curriculum ``stages`` (its world's, :data:`WORLDS`, unless given).

    A run continues from ``out/checkpoint.zip`` if it exists and ``resume`` is set, with the run's own settings:
    a ``config`` that differs in anything but :data:`RESUMABLE` is refused (:func:`check_resume`), as is a
    damaged checkpoint. Otherwise the run starts afresh, removing what an earlier run wrote into ``out``
    (:data:`RUN_FILES`, ``logs/``). ``progress`` shows
    stable-baselines3's progress bar (it needs ``tqdm`` and ``rich``, both in the ``rl`` extra). Logs go to
    ``out/logs`` as CSV, and as TensorBoard events when ``tensorboard`` is installed (the ``rl`` extra).

    Raises:
        ValueError: naming the setting or the file, before anything is trained: a missing demonstrations file,
            a resume with other settings, a damaged checkpoint, an ``out`` that cannot be written, a rehearsal of
            tasks the demonstrations hold no steps of.
    """
    if config.demonstrations and not Path(config.demonstrations).is_file():  # before anything is built
        raise ValueError(
            f"TrainConfig.demonstrations: {str(config.demonstrations)!r} not found; allowed: a file written by "
            "`hybridnav demonstrate`"
        )
    out = Path(out)
    checkpoint = out / "checkpoint.zip"
    resuming = resume and checkpoint.exists()
    if resuming:
        check_resume(config, out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not resuming:
            start_afresh(out)
        (out / "config.json").write_text(json.dumps(asdict(config), indent=2, default=str) + "\n")
    except OSError as err:
        raise ValueError(f"--out {str(out)!r}: cannot write the run folder ({err.strerror or err})") from None
    # One thread: on 2 cores, intra-op threads fight the env stepping and make
    # single-observation evaluation ~10x slower; the networks are small.
    torch.set_num_threads(1)
    stages = stages or WORLDS[config.world].stages
    callback = CurriculumCallback(config, out, stages)
    env = make_env(config, stages[0])
    if resuming:
        try:
            model = PPO.load(checkpoint, env=env, device="cpu")
            state = json.loads((out / "curriculum.json").read_text())
            callback.stage, callback.best, callback.next_eval = state["stage"], state["best"], state["next_eval"]
        except Exception as err:  # SB3 and zipfile raise many kinds of error for a damaged checkpoint
            env.close()
            detail = " ".join(str(err).split())[:300]
            raise ValueError(
                f"{checkpoint} (with curriculum.json) cannot be resumed ({type(err).__name__}: {detail}); the file "
                f"may be truncated; rerun with --force to start afresh in {out}, or choose a new --out"
            ) from None
    else:
        model = make_model(config, env)
    formats = ["csv"] + (["tensorboard"] if _has_tensorboard() else [])
    progress_log = out / "logs" / "progress.csv"
    if progress_log.exists():  # a resumed run: SB3's CSV logger starts its file afresh, so keep the old one
        progress_log.rename(progress_log.with_name(f"progress-{model.num_timesteps}.csv"))
    model.set_logger(configure(str(out / "logs"), formats))
    fresh = model.num_timesteps == 0
    if config.demonstrations and (fresh or config.imitation_weight):
        fit = Demonstrations.load(config.demonstrations)  # once: 600 episodes are ~0.9 GB of observations
        rehearsed = fit.of_tasks(config.rehearsal_tasks) if config.imitation_weight else fit
        if config.imitation_weight and not len(rehearsed.actions):
            env.close()
            raise ValueError(
                f"TrainConfig.rehearsal_tasks={config.rehearsal_tasks!r} is invalid: {config.demonstrations} holds "
                f"no steps of them; allowed: tasks of its steps, or imitation_weight=0"
            )
        if fresh:
            imitate(config, model, callback, out, fit)
        if config.imitation_weight:
            callback.rehearsal = Rehearsal(model.policy, rehearsed, config.agent, seed=config.seed)
    if model.num_timesteps < config.critic_warmup:  # also when a run resumes within the warm-up
        callback.init_callback(model)
        callback.freeze_policy()
    if callback.stage:
        callback.init_callback(model)
        callback._set_stage(callback.stage)
    remaining = max(0, config.steps - model.num_timesteps)
    chunk = max(config.eval_every, config.n_envs * config.n_steps)
    while remaining > 0:
        model.learn(min(chunk, remaining), callback=callback, reset_num_timesteps=False, progress_bar=progress)
        remaining = max(0, config.steps - model.num_timesteps)
        model.save(checkpoint)
        state = {"stage": callback.stage, "best": callback.best, "next_eval": callback.next_eval}
        (out / "curriculum.json").write_text(json.dumps(state) + "\n")
    save_policy(model.policy, out / "final", callback.metadata(callback.history[-1] if callback.history else {}))
    env.close()
    plot_learning_curve(out)
    return out


def imitate(config: TrainConfig, model: PPO, callback: CurriculumCallback, out: Path, fit: Demonstrations) -> None:
    """Clone ``model``'s policy from the demonstrations ``fit`` (``config.demonstrations``;
    :mod:`hybridnav.agents.imitation`), record the fit in ``out/imitation.json`` and evaluate the clone (the
    learning curve's step 0; it is ``best`` so far)."""
    started = time.time()
    losses = clone(model.policy, fit, config.agent, epochs=config.imitation_epochs, seed=config.seed)
    record = {
        "demonstrations": config.demonstrations,
        "steps": len(fit.actions),
        "episodes": len(fit.outcomes),
        "teacher_outcomes": dict(Counter(fit.outcomes)),
        "losses": losses,
        "wall_time_s": round(time.time() - started, 1),
    }
    (out / "imitation.json").write_text(json.dumps(record, indent=2) + "\n")
    callback.init_callback(model)
    callback._evaluate()


def _has_tensorboard() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def plot_learning_curve(out: Path) -> Path | None:
    """``learning_curve.png``: episode reward; rolling training success and stage; held-out success per condition.

    The held-out evaluations (``eval.csv``) run the :data:`HELD_OUT` conditions throughout, so their curves
    compare across stages; the stage is drawn beside them.
    """
    # A resumed run's earlier parts (progress-<steps at the resume>.csv) first, the running one last.
    parts = sorted((out / "logs").glob("progress-*.csv"), key=lambda f: int(f.stem.split("-")[1]))
    logs = [f for f in [*parts, out / "logs" / "progress.csv"] if f.exists()]
    if not logs:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = [row for log in logs for row in csv.DictReader(log.open())]
    evals = list(csv.DictReader((out / "eval.csv").open())) if (out / "eval.csv").exists() else []

    def col(table: list[dict], name: str, x: str = "time/total_timesteps") -> tuple[np.ndarray, np.ndarray]:
        pts = [(float(r[x]), float(r[name])) for r in table if r.get(name)]
        return (np.array([p[0] for p in pts]), np.array([p[1] for p in pts])) if pts else (np.zeros(0), np.zeros(0))

    fig = Figure(figsize=(14, 4), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 3)
    ax[0].plot(*col(rows, "rollout/ep_rew_mean"), label="episode reward (rolling)")
    ax[1].plot(*col(rows, "curriculum/success"), label="rolling training success")
    stage = ax[1].twinx()
    stage.plot(*col(rows, "curriculum/stage"), "--", color="grey", alpha=0.6, label="curriculum stage")
    stage.set_ylabel("stage")
    keys = [k for k in (evals[0] if evals else {}) if k.startswith("success")]
    for key in keys:
        style = "o-" if key == "success" else ".--"
        ax[2].plot(*col(evals, key, x="steps"), style, label=f"held-out {key.replace('_', ' ')}")
    if not keys:
        ax[2].text(0.5, 0.5, "no held-out evaluation yet", ha="center", transform=ax[2].transAxes)
    ax[2].set_ylim(-0.02, 1.02)
    for a in ax:
        a.set_xlabel("env steps")
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="best")
    ax[2].set_title("held-out: the agents benchmark's cells (HELD_OUT), own seeds", fontsize=8)
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=80)
    return path


CANDIDATES = ("final", "best")
"""A run's weights that may ship: its last, and its best on the held-out evaluations during training."""


def checked(lookahead: bool) -> float:
    """The planner's lookahead horizon a run's evaluations judge its policy with: its default check where the
    run trained with it in the loop (``TrainConfig.lookahead``), else none (0: the policy alone, what training
    changes; the check is applied after, unchanged)."""
    return SDRLPlanner.lookahead if lookahead else 0.0


AGENT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*(?:@[A-Za-z0-9][A-Za-z0-9_.-]*)?")
"""What an agent's name (``hybridnav ship --name``) may be: a file name without a folder, ``sdrl-complete``,
with at most one ``@<world>`` tag, ``sdrl-complete@real`` (the agent trained in that world)."""


def check_agent_name(name: str) -> str:
    """``name`` if it may name an agent's files (:data:`AGENT_NAME`), else ``ValueError`` saying what is allowed."""
    if not isinstance(name, str) or not AGENT_NAME.fullmatch(name) or name.endswith((".pt", ".json")):
        raise ValueError(
            f"name={name!r} is invalid; allowed: a non-empty name of letters, digits, '_', '.', '+', '-' "
            "(no folder, no suffix) and at most one '@<tag>', e.g. sdrl-complete or sdrl-complete@real"
        )
    return name


def read_run_json(path: Path) -> dict:
    """A JSON object a training run wrote (``final.json``, ``best.json``, ``validation.json``); ``ValueError``
    naming the file when it cannot be read or is not one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as err:
        raise ValueError(
            f"{path}: cannot be read ({type(err).__name__}: {err}); allowed: a file `hybridnav train` wrote"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a JSON {type(data).__name__}; allowed: the JSON object `hybridnav train` wrote")
    return data


def validation_conditions(config: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The held-out conditions a run is validated on (:func:`validate`, and the reference planner's score that
    :func:`ship` compares with), from the run's ``config`` as its ``final.json`` records it."""
    return held_out(tuple(config.get("tasks", TASKS)), config.get("world", "paper"))


def validate(run: str | Path, episodes: int = VALIDATION_EPISODES) -> dict[str, dict[str, float]]:
    """A run's ``best`` and ``final`` weights on ``episodes`` validation episodes (the held-out conditions of
    the run's world and tasks, :func:`held_out`, seeds from :data:`VALIDATION_SEED_OFFSET`), kept in
    ``run/validation.json`` so that a rerun reads them (while the episode count, the conditions and the
    candidates' step counts are the same: a resumed run is validated anew)."""
    run = Path(run)
    cache = run / "validation.json"
    metadata = {c: read_run_json(run / f"{c}.json") for c in CANDIDATES}
    for candidate, meta in metadata.items():
        if not isinstance(meta.get("steps"), int):
            raise ValueError(
                f"{run / f'{candidate}.json'}: lacks its integer 'steps'; allowed: a file `hybridnav train` wrote"
            )
    steps = {c: meta["steps"] for c, meta in metadata.items()}
    config = metadata["final"].get("config", {})
    conditions = validation_conditions(config)
    labels = [c.label for c in conditions]
    try:
        stored = read_run_json(cache) if cache.exists() else {}
    except ValueError:  # a damaged cache is computed again
        stored = {}
    if stored.get("episodes") == episodes and stored.get("steps") == steps and stored.get("conditions") == labels:
        return stored["scores"]
    torch.set_num_threads(1)
    scores = {
        candidate: evaluate(
            SDRLPlanner(run / candidate, lookahead=checked(config.get("lookahead", False))),
            episodes,
            seed0=VALIDATION_SEED_OFFSET,
            conditions=conditions,
        )  # as training's evaluations judge them
        for candidate in CANDIDATES
    }
    record = {"episodes": episodes, "steps": steps, "conditions": labels, "scores": scores}
    cache.write_text(json.dumps(record, indent=2) + "\n")
    return scores


def choice(scores: dict[str, dict[str, float]]) -> str:
    """A run's candidate to ship: ``best`` if it validated better than ``final``, else ``final`` (a tie too)."""
    return "best" if scores["best"]["success"] > scores["final"]["success"] else "final"


def median_run(validation: dict[str, float]) -> str:
    """The run whose validation success is the median of the runs' (the lower middle of an even count; among
    equal scores, the first in order)."""
    ranked = sorted(validation, key=lambda run: validation[run])  # stable: equal scores keep their order
    return ranked[(len(ranked) - 1) // 2]


def ship(
    runs: str | Path | list[str | Path],
    name: str,
    episodes: int = VALIDATION_EPISODES,
    weights_dir: Path | None = None,
    force: bool = False,
) -> dict:
    """Copy the median of ``runs`` (one agent's trainings over seeds) into the package as ``weights_dir/name``.

    Each run's ``best`` (chosen on the held-out evaluations during training)
    and ``final`` weights are compared on ``episodes`` fresh validation
    episodes (:func:`validate`); the better one (:func:`choice`) is the run's
    score, and the run whose score is the median of the runs' ships
    (:func:`median_run`): not the luckiest seed. The validation numbers of
    every run and the choice go into the metadata, with the reference
    planner's on the same episodes (``reference_validation``). A median that
    validates at 0, or below the reference planner, is refused with
    ``ValueError`` unless ``force``; forced, the metadata says why in
    ``shipped_despite``.
    """
    from hybridnav.agents.policy import WEIGHTS_DIR, load_policy
    from hybridnav.planners import ReferencePlanner

    check_agent_name(name)
    paths = [Path(r) for r in (runs if isinstance(runs, list) else [runs])]
    by_name = {r.name: r for r in paths}
    if len(by_name) != len(paths):
        names = [r.name for r in paths]
        raise ValueError(f"ship: runs={names} repeat a folder name; allowed: runs in distinct folders")
    variants = {run: read_run_json(r / "final.json").get("variant") for run, r in by_name.items()}
    if len(set(variants.values())) > 1:
        raise ValueError(f"ship: runs of variants {variants}; allowed: trainings of one agent (one variant)")
    scores = {name: validate(r, episodes) for name, r in by_name.items()}
    picked = {run: choice(s) for run, s in scores.items()}
    median = median_run({run: scores[run][picked[run]]["success"] for run in scores})
    conditions = validation_conditions(read_run_json(by_name[median] / "final.json").get("config", {}))
    reference = evaluate(ReferencePlanner(), episodes, seed0=VALIDATION_SEED_OFFSET, conditions=conditions)
    success, floor = scores[median][picked[median]]["success"], reference["success"]
    short = "at zero" if success <= 0 else "below the reference planner" if success < floor else ""
    if short and not force:
        raise ValueError(
            f"ship: the median run {median}/{picked[median]} validates {success:.3f} on {episodes} validation "
            f"episodes, {short} (it validates {floor:.3f} on the same episodes); allowed: a median above zero and "
            "not below the reference planner, or force=True (`hybridnav ship --force`) to ship it anyway"
        )
    policy, meta = load_policy(by_name[median] / picked[median])
    meta |= {
        "name": name,
        "shipped_from": f"{median}/{picked[median]}",
        "validation": scores[median],
        "validation_episodes": episodes,
        "seeds": {run: {"shipped_candidate": picked[run], **scores[run][picked[run]]} for run in scores},
        "reference_validation": reference,
    } | ({"shipped_despite": f"validates {success:.3f}, {short} ({floor:.3f})"} if short else {})
    save_policy(policy, (weights_dir or WEIGHTS_DIR) / name, meta)
    return meta
