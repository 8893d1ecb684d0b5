"""Behaviour cloning from a teacher planner: where the agents' PPO starts (beyond the paper).

Why: PPO from a random start does not find a policy, in the agents' own six actions, that avoids people who
do not make way, though one exists (the MPC with its commands snapped to those actions, :func:`nearest_action`,
succeeds as often as the MPC). SARL (Chen et al. 2019), whose network the agents use, starts its
reinforcement learning the same way, from imitation of ORCA demonstrations. Off by default
(``TrainConfig.demonstrations`` empty, the paper's); what the trials gave: ``docs/results.md``.

:func:`demonstrate` runs the teacher (a planner by name, ``DEMONSTRATION_TEACHER`` by default) on episodes of
:func:`~hybridnav.scenarios.rotation` and records, every step, the ``complete`` observation vector the
agents would see and the discrete action nearest to the teacher's command, which is what the robot then
executes (the states are the discretised teacher's own). The other variants' vectors are the same with
their masked fields overwritten (:meth:`Demonstrations.observations`), so one set of demonstrations
serves all four agents. :func:`clone` fits a policy's action head to them by cross-entropy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from hybridnav import scenarios
from hybridnav.agents.config import DEMONSTRATION_NOISE, DEMONSTRATION_TEACHER
from hybridnav.agents.env import DISCRETE_ACTIONS, action_table
from hybridnav.agents.observation import INVALID, SLICES, ObservationEncoder
from hybridnav.episode import run_episode
from hybridnav.interface import Command, EpisodeInfo, Observation
from hybridnav.planners import make_planner
from hybridnav.tasks import TASK_FLAGS, TASKS

__all__ = ["DEMONSTRATION_SEED_OFFSET", "Demonstrations", "Rehearsal", "clone", "demonstrate", "nearest_action"]

DEMONSTRATION_SEED_OFFSET = 1_200_000
"""First scenario seed of the demonstrations (held-out evaluation: from 1,000,000; validation: from 1,100,000)."""


def nearest_action(v: float, w: float, actions: np.ndarray = DISCRETE_ACTIONS) -> int:
    """The row of ``actions`` (the robot's :func:`~hybridnav.agents.env.action_table`; the paper robot's
    :data:`~hybridnav.agents.env.DISCRETE_ACTIONS`) nearest to ``(v, w)`` (each axis scaled by the actions'
    largest magnitude on it)."""
    d = (((actions - (v, w)) / np.abs(actions).max(axis=0)) ** 2).sum(axis=1)
    return int(np.argmin(d))


@dataclasses.dataclass(frozen=True)
class Demonstrations:
    """A teacher's steps: ``complete`` observation vectors ``(N, 504)`` float32, actions ``(N,)``, and one
    outcome per episode; ``failures``, the reason of each episode that ended in ``error`` (not saved)."""

    observations_complete: np.ndarray
    actions: np.ndarray
    outcomes: tuple[str, ...]
    failures: tuple[str, ...] = ()

    def observations(self, variant: str) -> np.ndarray:
        """The vectors as ``variant`` sees them (its masked fields :data:`INVALID`), a copy."""
        x = self.observations_complete.copy()
        x[:, ObservationEncoder(variant).mask] = INVALID
        return x

    def of_tasks(self, tasks: Sequence[str]) -> Demonstrations:
        """The steps whose task flag (the observation's) is one of ``tasks``' (:data:`~hybridnav.tasks.TASK_FLAGS`);
        the outcomes kept whole."""
        flags = [int(f) for task in tasks for f in TASK_FLAGS[task]]
        keep = np.isin(self.observations_complete[:, SLICES["flag"].start], flags)
        if keep.all():
            return self
        x, actions = self.observations_complete[keep], self.actions[keep]
        return dataclasses.replace(self, observations_complete=x, actions=actions)

    def save(self, path: str | Path) -> None:
        """Write the demonstrations to ``path`` itself (``numpy.savez_compressed`` would add ``.npz`` to a name
        without it)."""
        with open(path, "wb") as f:
            np.savez_compressed(
                f, observations=self.observations_complete, actions=self.actions, outcomes=np.array(self.outcomes)
            )

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        """The demonstrations :meth:`save` wrote; ``ValueError`` naming the file for one that is not such a file."""
        try:
            with np.load(path, allow_pickle=False) as f:
                x, actions, outcomes = f["observations"], f["actions"], tuple(str(o) for o in f["outcomes"])
        except Exception as err:  # numpy and zipfile raise many kinds of error for a damaged file
            raise ValueError(f"demonstrations {path}: cannot be read ({type(err).__name__}: {err})") from None
        size = ObservationEncoder("complete").size
        if x.ndim != 2 or x.shape[1] != size or actions.shape != (len(x),):
            raise ValueError(
                f"demonstrations {path}: observations {x.shape} and actions {actions.shape} do not match; "
                f"allowed: (N, {size}) observations and (N,) actions, as `hybridnav demonstrate` writes"
            )
        return cls(x, actions, outcomes)


class _Recorder:
    """A planner that asks the teacher and records the nearest discrete action; it executes that action, or with
    probability ``noise`` a uniformly random one (``rng``)."""

    def __init__(self, teacher, waypoints: bool, noise: float, rng: np.random.Generator) -> None:
        self.teacher, self.noise, self.rng = teacher, noise, rng
        self.encoder = ObservationEncoder("complete", waypoints=waypoints)
        self.observations: list[np.ndarray] = []
        self.actions: list[int] = []
        self.table = DISCRETE_ACTIONS

    def reset(self, info: EpisodeInfo) -> None:
        self.teacher.reset(info)
        self.encoder.reset(info)
        self.table = action_table(info.robot)

    def act(self, obs: Observation) -> Command:
        x = self.encoder.encode(obs).astype(np.float32)
        command = self.teacher.act(obs)
        v, w = float(command.v), float(command.w)
        if not (math.isfinite(v) and math.isfinite(w)):  # the episode ends as "error", as in the benchmark
            return Command(v, w)
        action = nearest_action(v, w, self.table)
        self.observations.append(x)
        self.actions.append(action)
        if self.rng.random() < self.noise:
            action = int(self.rng.integers(len(self.table)))
        v, w = self.table[action]
        return Command(float(v), float(w))


def _episode(
    scenario: scenarios.Scenario, teacher: str, waypoints: bool, noise: float
) -> tuple[np.ndarray, np.ndarray, str, str]:
    """The recorded observations and actions of one episode, its outcome and reason."""
    torch.set_num_threads(1)
    size = ObservationEncoder("complete").size
    try:
        planner = make_planner(teacher)
    except Exception as err:  # the teacher cannot be made in this process: the episode is an error
        reason = f"teacher {teacher!r} cannot be made: {type(err).__name__}: {err}"
        return np.zeros((0, size), np.float32), np.zeros(0, np.int64), "error", reason
    recorder = _Recorder(planner, waypoints, noise, np.random.default_rng(scenario.seed))
    result = run_episode(scenario, recorder)
    x = np.array(recorder.observations, dtype=np.float32).reshape(-1, size)
    return x, np.array(recorder.actions, dtype=np.int64), result.outcome, result.reason


def demonstrate(
    episodes: int,
    scenario_names: tuple[str, ...],
    map_names: tuple[str, ...],
    seed0: int = DEMONSTRATION_SEED_OFFSET,
    tasks: tuple[str, ...] = TASKS,
    teacher: str = DEMONSTRATION_TEACHER,
    waypoints: bool = True,
    noise: float = DEMONSTRATION_NOISE,
    workers: int = 1,
    progress: bool = False,
    params: Mapping[str, Any] | None = None,
) -> Demonstrations:
    """The discretised ``teacher``'s steps on ``episodes`` episodes of :func:`~hybridnav.scenarios.rotation`
    from seed ``seed0`` with the scenario parameters ``params`` (a training world's: its robot, its crowd; a new
    teacher planner per episode), a random action executed instead of the teacher's
    on a share ``noise`` of the steps (the label stays the teacher's), over ``workers`` processes; the result
    does not depend on their number. A teacher that raises, returns a non-finite command or cannot be made
    ends its episode with outcome ``error``, as in the benchmark (its steps before are kept; the reasons are
    :attr:`Demonstrations.failures`)."""
    runs = list(scenarios.rotation(episodes, seed0, scenario_names, tasks, map_names, params))
    work = partial(_episode, teacher=teacher, waypoints=waypoints, noise=noise)
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) if workers > 1 else nullcontext() as pool:
        results = pool.map(work, runs) if pool is not None else map(work, runs)
        if progress:
            from tqdm import tqdm

            results = tqdm(results, total=episodes, desc=f"demonstrations ({teacher})", unit="episode")
        parts = list(results)
    return Demonstrations(
        np.concatenate([x for x, _, _, _ in parts]),
        np.concatenate([a for _, a, _, _ in parts]),
        tuple(o for _, _, o, _ in parts),
        tuple(
            f"episode {k} (seed {runs[k].seed}): {r.splitlines()[0]}"
            for k, (*_, o, r) in enumerate(parts)
            if r and o == "error"
        ),
    )


def clone(
    policy: ActorCriticPolicy,
    demonstrations: Demonstrations,
    variant: str,
    epochs: int = 10,
    batch_size: int = 512,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> list[float]:
    """Fit ``policy``'s actions to the demonstrations as ``variant`` sees them (cross-entropy, Adam);
    returns the mean loss of each epoch."""
    x = torch.as_tensor(demonstrations.observations(variant))
    y = torch.as_tensor(demonstrations.actions)
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)
    policy.set_training_mode(True)
    losses = []
    for _ in range(epochs):
        order = torch.randperm(len(y), generator=generator)
        total = 0.0
        for start in range(0, len(y), batch_size):
            batch = order[start : start + batch_size]
            total += _fit(policy, optimiser, x, y, batch) * len(batch)
        losses.append(total / len(y))
    policy.set_training_mode(False)
    return losses


class Rehearsal:
    """Behaviour cloning kept up alongside PPO (``TrainConfig.imitation_weight``): after each PPO update,
    :meth:`step` fits the policy to random minibatches of the demonstrations again, with an Adam of its own,
    so that PPO improves the clone without unlearning what it copied (PPO + BC, as in DAPG, Rajeswaran et
    al. 2018, there as one loss). Why: PPO from a clone of the reference planner moved the most likely action
    off braking within 0.2-0.6 M actions at any learning rate; with the rehearsal it kept braking and passed its
    teacher (``docs/results.md``). A resumed run starts the rehearsal afresh: its Adam's moments
    and its draws are not in the checkpoint."""

    def __init__(self, policy: ActorCriticPolicy, demonstrations: Demonstrations, variant: str, seed: int = 0) -> None:
        self.policy = policy
        self.x = torch.as_tensor(demonstrations.observations(variant))
        self.y = torch.as_tensor(demonstrations.actions)
        self.optimiser = torch.optim.Adam(policy.parameters())
        self.generator = torch.Generator().manual_seed(seed)

    def step(self, batches: int, batch_size: int, learning_rate: float) -> float:
        """``batches`` minibatches of ``batch_size`` demonstration steps at ``learning_rate``; the mean loss."""
        for group in self.optimiser.param_groups:
            group["lr"] = learning_rate
        self.policy.set_training_mode(True)
        picks = torch.randint(len(self.y), (batches, batch_size), generator=self.generator)
        loss = sum(_fit(self.policy, self.optimiser, self.x, self.y, batch) for batch in picks) / batches
        self.policy.set_training_mode(False)
        return loss


def _fit(policy: ActorCriticPolicy, optimiser: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor, batch) -> float:
    """One Adam step on the cross-entropy of ``policy``'s actions against the labels ``y[batch]``; its loss."""
    loss = -policy.get_distribution(x[batch]).log_prob(y[batch]).mean()
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return float(loss.detach())
