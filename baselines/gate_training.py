"""Training a gate (``baselines.gate``): PPO over which part drives, in the agent's own training world.

Reads top to bottom: :func:`agent_config` (the agent's training settings, from its metadata) → :class:`GateEnv`
(one decision per step: the chosen part drives for a period, the agent's reward summed over it) →
:func:`train_gate` (PPO, checkpointed, resumable) → :func:`ship_gate` (each run validated on the agent's held-out
conditions beside its two parts; the median run ships).

Run: ``hybridnav train-gate --seed 0``, then ``hybridnav ship-gate RUN... --name gate-complete@real``.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import platform
import time
from collections.abc import Mapping
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from baselines.gate import (
    FEATURES,
    GATES_DIR,
    MPC,
    NET_ARCH,
    GatePlanner,
    Parts,
    load_gate,
    partner_planner,
    save_gate,
)
from baselines.gate_config import GATE_REWARDS, GateConfig
from baselines.mpc import MPCPlanner
from hybridnav.agents.config import VALIDATION_EPISODES, TrainConfig
from hybridnav.agents.env import CrowdEnv, Held, step_info
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import (
    VALIDATION_SEED_OFFSET,
    WORLDS,
    check_agent_name,
    check_resume,
    evaluate,
    median_run,
    read_run_json,
    stage_params,
    stage_reward,
    stage_scenarios,
    start_afresh,
    validation_conditions,
)
from hybridnav.settings import one_of, validate

__all__ = [
    "GATE_RUN_FILES",
    "OUTCOME_REWARDS",
    "PROGRESS_COLUMNS",
    "GateEnv",
    "agent_config",
    "ship_gate",
    "train_gate",
    "validate_gate",
]

GATE_RUN_FILES = ("checkpoint.zip", "config.json", "progress.csv", "validation.json", "final.pt", "final.json")
"""What :func:`train_gate` writes into a run folder: what a fresh start there removes first."""
OUTCOME_REWARDS = {"success": 1.0, "collision": -1.0, "vip_lost": -1.0}
"""The reward of an episode's end with ``GateConfig.reward = "outcome"`` (any other step: 0)."""
PROGRESS_COLUMNS = ("decisions", "outcome", "reward", "length", "mpc_share")
"""``progress.csv``'s columns, a row per finished training episode: the decisions so far, the episode's outcome,
its return and length (decisions), and the share of its decisions that had the MPC drive."""
_TUPLES = ("scenarios", "tasks")  # TrainConfig fields a JSON file holds as lists


def agent_config(agent: SDRLPlanner) -> TrainConfig:
    """The training settings of a loaded ``agent``, from its metadata's ``config``."""
    stored = agent.metadata.get("config")
    if not isinstance(stored, Mapping):
        raise ValueError(
            f"agent {str(agent.agent)!r}: its metadata holds no training config; allowed: an agent "
            "`hybridnav train` made"
        )
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    settings = {k: tuple(v) if k in _TUPLES else v for k, v in stored.items() if k in known}
    return TrainConfig(**settings)


class GateEnv(gym.Env):
    """The gate's world: the last curriculum stage of the agent's training world, one gate decision per step.

    An action (0: the agent, 1: its partner, the MPC or the hybrid over it) decides which part drives for
    ``period`` seconds (:class:`Parts`: the agent proposes at every world step, the MPC solves only while it
    drives), or with ``hold="episode"`` for the whole episode (the chosen part alone: a step is an episode); the
    reward is the agent's training
    reward (its config's, with the stage's smoothing) summed over the period (``reward="agent"``), or the episode's
    outcome alone (``"outcome"``, :data:`OUTCOME_REWARDS`), and the observation is the gate's
    :data:`~baselines.gate.FEATURES`. An episode that ends inside a period ends the step.
    """

    def __init__(
        self,
        agent: str | Path = "sdrl-complete@real",
        period: float = 1.0,
        local: Mapping[str, Any] | None = None,
        reward: str = "agent",
        hold: str = "period",
        partner: str = "mpc",
    ) -> None:
        self.reward = validate("GateEnv reward", reward, one_of(GATE_REWARDS))
        self.parts = Parts(MPCPlanner(**dict(local or {})), agent, period=period, hold=hold, partner=partner)
        config = agent_config(self.parts.agent)
        stage = WORLDS[config.world].stages[-1]
        self.crowd = CrowdEnv(
            scenario=stage_scenarios(config, stage),
            task=config.tasks,
            observation="raw",  # the crowd env's own encoding serves only its reward (the waypoints' progress)
            max_time=config.max_time,
            reward_config=stage_reward(config, stage),
            scenario_params=stage_params(config, stage),
            maps=stage.maps,
            waypoints=config.waypoints,
        )
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(FEATURES),), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self._obs: Any = None
        self._proposal: Any = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        _, info = self.crowd.reset(seed=seed, options=options)
        episode = self.crowd.running()
        self.parts.reset(episode.info)
        return self._observe(), info

    def _observe(self) -> np.ndarray:
        """The gate's features now, with the agent's proposal for this step (kept: it is asked once a step)."""
        self._obs = self.crowd.running().observe()
        self._proposal = self.parts.propose(self._obs)
        return self.parts.features(self._obs, self._proposal)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = int(np.asarray(action).reshape(-1)[0])
        if a not in (0, MPC):
            raise ValueError(f"GateEnv action {action!r} is invalid; allowed: 0 (the agent drives) or 1 (its partner)")
        parts, episode = self.parts, self.crowd.running()
        parts.switch(self._obs, a == MPC)
        total = Held()
        for k in itertools.count() if parts.once else range(parts.period_steps):
            if k and parts.once:
                command = parts.alone(episode.observe())
            else:
                if k:
                    self._obs = episode.observe()
                    self._proposal = parts.propose(self._obs)
                command = parts.drive(self._obs, self._proposal)
            _, reward, terms = self.crowd.world_step((command.v, command.w))
            total.add(reward, terms)
            if episode.done:
                break
        info = step_info(episode, total.terms(), False) | {"mpc_drives": a == MPC}
        reward = total.reward if self.reward == "agent" else OUTCOME_REWARDS.get(episode.outcome, 0.0)
        if episode.done:  # the end state, as a truncated episode's value is bootstrapped from it
            features = parts.features(episode.observe(), self._proposal)
        else:
            features = self._observe()
        truncated = episode.outcome == "timeout"
        return features, reward, episode.done and not truncated, truncated, info


class _Progress(BaseCallback):
    """Saves the run every ``checkpoint_every`` decisions and logs each finished episode to ``progress.csv``
    (:data:`PROGRESS_COLUMNS`)."""

    def __init__(self, config: GateConfig, out: Path, bar: Any) -> None:
        super().__init__()
        self.config, self.out, self.bar = config, out, bar
        self._saved = 0
        self._mpc = np.zeros(config.n_envs)  # per env: decisions of its episode the MPC drove

    def _on_training_start(self) -> None:
        self._saved = self.num_timesteps // self.config.checkpoint_every

    def _on_step(self) -> bool:
        rows = []
        for k, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"], strict=True)):
            self._mpc[k] += info["mpc_drives"]
            if done:
                length = info["episode"]["l"]
                share = self._mpc[k] / max(length, 1)
                reward = f"{info['episode']['r']:.3f}"
                rows.append([self.num_timesteps, info["outcome"], reward, length, f"{share:.3f}"])
                self._mpc[k] = 0.0
        if rows:
            with (self.out / "progress.csv").open("a", newline="") as f:
                csv.writer(f).writerows(rows)
        if self.bar is not None:
            self.bar.update(self.training_env.num_envs)
        if self.num_timesteps // self.config.checkpoint_every > self._saved:
            self._saved = self.num_timesteps // self.config.checkpoint_every
            self.model.save(self.out / "checkpoint.zip")
        return True


def _envs(config: GateConfig, seed: int) -> VecMonitor:
    env = VecMonitor(
        DummyVecEnv(
            [
                partial(
                    GateEnv, config.agent, config.period, reward=config.reward, hold=config.hold, partner=config.partner
                )
            ]
            * config.n_envs
        )
    )
    env.seed(seed)
    return env


def train_gate(config: GateConfig, out: str | Path, resume: bool = True, progress: bool = True) -> Path:
    """Train a gate with PPO into ``out`` (``final.pt``/``final.json``); returns ``out``.

    A run continues from ``out/checkpoint.zip`` if it exists and ``resume`` is set, with the run's own settings but
    ``decisions`` (another setting is refused, :func:`~hybridnav.agents.train.check_resume`); its environments then
    start on seeds of their own (the run's seed plus the decisions so far). Otherwise it starts afresh, removing what
    an earlier run wrote into ``out``. The same config and seed give the same gate.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    checkpoint = out / "checkpoint.zip"
    if resume and checkpoint.exists():
        check_resume(config, out, ("decisions",))
        model = PPO.load(checkpoint, device="cpu")
        model.set_env(_envs(config, config.seed + model.num_timesteps))
    else:
        start_afresh(out, GATE_RUN_FILES)
        (out / "config.json").write_text(json.dumps(dataclasses.asdict(config), indent=2) + "\n")
        with (out / "progress.csv").open("w", newline="") as f:
            csv.writer(f).writerow(PROGRESS_COLUMNS)
        model = PPO(
            "MlpPolicy",
            _envs(config, config.seed),
            learning_rate=config.learning_rate,
            n_steps=config.n_steps,
            batch_size=config.batch_size,
            n_epochs=config.n_epochs,
            gamma=config.gamma,
            gae_lambda=config.gae_lambda,
            ent_coef=config.ent_coef,
            policy_kwargs={"net_arch": NET_ARCH},
            seed=config.seed,
            device="cpu",
        )
    remaining = config.decisions - model.num_timesteps
    started = time.perf_counter()
    if remaining > 0:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=config.decisions, initial=model.num_timesteps, unit="decision", desc="gate")
        try:
            model.learn(remaining, callback=_Progress(config, out, bar), reset_num_timesteps=False)
        finally:
            if bar is not None:
                bar.close()
        model.save(checkpoint)
    metadata = {
        "agent": config.agent,
        "partner": config.partner,
        "period": config.period,
        "hold": config.hold,
        "config": dataclasses.asdict(config),
        "decisions": int(model.num_timesteps),
        "wall_time_s": round(time.perf_counter() - started, 1),
        "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
        "machine": platform.platform(),
    }
    save_gate(model.policy, out / "final", metadata)
    return out


def _parts_alone(agent: str | Path, partner: str) -> dict[str, Any]:
    """The gate's two parts alone, as it runs them: the agent with its own check, and its partner."""
    return {"agent": SDRLPlanner(agent=agent), partner: partner_planner(partner, MPCPlanner(), agent)}


def validate_gate(run: str | Path, episodes: int = VALIDATION_EPISODES) -> dict[str, float]:
    """A gate run's ``final`` on ``episodes`` validation episodes of its agent's held-out conditions (the seeds
    the agents are validated on), kept in ``run/validation.json`` while the episodes and decisions are the same."""
    run = Path(run)
    cache = run / "validation.json"
    _, meta = load_gate(run / "final")
    key = {"episodes": episodes, "decisions": meta["decisions"]}
    stored = read_run_json(cache) if cache.exists() else {}
    if {k: stored.get(k) for k in key} == key:
        return stored["scores"]
    planner = GatePlanner(MPCPlanner(), gate=run / "final")
    conditions = validation_conditions(planner.parts.agent.metadata["config"])
    torch.set_num_threads(1)
    scores = evaluate(planner, episodes, VALIDATION_SEED_OFFSET, conditions)
    cache.write_text(json.dumps({**key, "scores": scores}, indent=2) + "\n")
    return scores


def ship_gate(
    runs: list[str | Path],
    name: str,
    episodes: int = VALIDATION_EPISODES,
    gates_dir: Path | None = None,
    force: bool = False,
) -> dict:
    """Install the median of ``runs`` (one gate's trainings over seeds) as ``gates_dir/name``.

    Every run's ``final`` is validated (:func:`validate_gate`); the run whose score is the median ships, its
    metadata holding every run's score and its two parts' alone on the same episodes (``parts_validation``).
    A median below the better part is refused with ``ValueError`` unless ``force`` (then ``shipped_despite``
    says so): a gate that does not beat what it chooses between has not earned its place.
    """
    check_agent_name(name)  # a gate's files are named as an agent's are
    paths = [Path(r) for r in runs]
    by_name = {r.name: r for r in paths}
    if len(by_name) != len(paths):
        raise ValueError(f"ship_gate: runs={[r.name for r in paths]} repeat a folder name; allowed: distinct folders")
    chooses = {run: tuple(load_gate(r / "final")[1][k] for k in ("agent", "partner")) for run, r in by_name.items()}
    if len(set(chooses.values())) > 1:
        raise ValueError(f"ship_gate: runs of (agent, partner) {chooses}; allowed: the gates of one agent and partner")
    scores = {run: validate_gate(r, episodes) for run, r in by_name.items()}
    median = median_run({run: s["success"] for run, s in scores.items()})
    alone = _parts_alone(*next(iter(chooses.values())))
    conditions = validation_conditions(alone["agent"].metadata["config"])
    parts = {part: evaluate(planner, episodes, VALIDATION_SEED_OFFSET, conditions) for part, planner in alone.items()}
    success, better = scores[median]["success"], max(p["success"] for p in parts.values())
    if success < better and not force:
        raise ValueError(
            f"ship_gate: the median run {median} validates {success:.3f} on {episodes} validation episodes, below "
            f"the better of its parts alone ({better:.3f}); allowed: a median at least as good, or force=True "
            "(`hybridnav ship-gate --force`) to ship it anyway"
        )
    policy, meta = load_gate(by_name[median] / "final")
    meta = {k: v for k, v in meta.items() if k != "features"} | {
        "name": name,
        "shipped_from": median,
        "validation": scores[median],
        "validation_episodes": episodes,
        "seeds": scores,
        "parts_validation": parts,
    }
    if success < better:
        meta["shipped_despite"] = f"validates {success:.3f}, below the better part ({better:.3f})"
    save_gate(policy, (gates_dir or GATES_DIR) / name, meta)
    return meta
