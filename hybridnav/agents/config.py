"""The settings of a training run, :class:`TrainConfig`: importable without torch (the command line reads it).

:mod:`hybridnav.agents.train` runs it; ``hybridnav train`` has an option per field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybridnav import scenarios
from hybridnav.agents.observation import VARIANTS
from hybridnav.tasks import TASKS

__all__ = ["NETWORKS", "TrainConfig"]

NETWORKS = ("sarl", "mlp")
"""The agents' network kinds (:func:`hybridnav.agents.policy.policy_kwargs`)."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the authors' PPO settings where they gave them.

    ``hybridnav train`` has an option for each plain field (``--eval-every`` for ``eval_every``).
    """

    agent: str = "complete"
    """Observation variant (hybridnav.agents.observation.VARIANTS)."""
    steps: int = 1_000_000
    """Environment steps in total (the shipped agents' budget)."""
    seed: int = 0
    """Seed of the environments and of the network initialisation."""
    n_envs: int = 16
    """Sub-environments of the batched env."""
    workers: int = 1
    """Processes the batched env is split over (1: in this process)."""
    scenarios: tuple[str, ...] = ()
    """Scenarios to train on: every curriculum stage uses these instead of its own (empty: the curriculum's)."""
    tasks: tuple[str, ...] = TASKS
    """Tasks the episodes draw from, and the held-out evaluation runs."""
    n_steps: int = 128
    """Rollout length per sub-environment [steps]."""
    batch_size: int = 512
    """PPO minibatch size [transitions]."""
    learning_rate: float = 3e-4
    """Adam learning rate."""
    gamma: float = 0.98
    """Discount factor per step."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """PPO clip range of the probability ratio."""
    ent_coef: float = 0.01
    """Entropy bonus (the authors' 1e-4, and 0.005 with the per-metre progress, collapsed to one action within
    100 k steps in our runs)."""
    vf_coef: float = 0.2
    """Weight of the value loss."""
    n_epochs: int = 3
    """PPO epochs per rollout."""
    network: str = "sarl"
    """sarl (the paper's) or mlp (the authors' plain MLP), hybridnav.agents.policy.NETWORKS."""
    max_time: float = 180.0
    """Episode time limit [s] (the paper's; shorter limits make guiding and following infeasible)."""
    reward: dict = field(
        default_factory=lambda: {
            "progress_away": -0.05 * np.e,
            "progress_per_metre": 1.5,
            "progress_away_per_metre": 3.0,
        }
    )
    """RewardConfig overrides: the code's away penalty, since the paper's (-0.014) pays less than standing still;
    progress paid per metre (1.5/m gained: about the paper's per-step reward at full speed; 3/m lost), since the
    paper's per-step reward pays creeping (hybridnav.agents.reward)."""
    advance: float = 0.8
    """Rolling success rate to advance a stage (authors: 0.9 for navigation alone; over mixed tasks,
    where even the reference planner fails a third of the following episodes, 0.9 is out of reach)."""
    fall_back: float = 0.3
    """Rolling success rate to go back a stage (authors: 0.3)."""
    window: int = 200
    """Episodes in the rolling success rate."""
    eval_every: int = 100_000
    """Evaluate on held-out seeds every this many steps."""
    eval_episodes: int = 30
    """Held-out episodes per evaluation (split over the tasks)."""
    waypoints: bool = True
    """Beyond the paper: the agent sees (and is rewarded for progress towards) the next waypoint of a route on
    the static map where walls hide the task's subgoal (hybridnav.agents.observation.ObservationEncoder)."""

    def __post_init__(self) -> None:
        if self.agent not in VARIANTS:
            raise ValueError(f"TrainConfig.agent={self.agent!r} is invalid; allowed: {list(VARIANTS)}")
        for name, allowed in (("scenarios", scenarios.SCENARIOS), ("tasks", TASKS)):
            value = tuple(getattr(self, name))
            if any(v not in allowed for v in value) or len(set(value)) != len(value) or (name == "tasks" and not value):
                raise ValueError(
                    f"TrainConfig.{name}={value!r} is invalid; allowed: distinct names from {list(allowed)}"
                )
            object.__setattr__(self, name, value)
        for name in ("steps", "n_envs", "n_steps", "batch_size", "n_epochs", "window", "eval_every", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name}={getattr(self, name)} is invalid; allowed: an integer >= 1")
        if self.network not in NETWORKS:
            raise ValueError(f"TrainConfig.network={self.network!r} is invalid; allowed: {list(NETWORKS)}")
