"""The gate: a learned choice, once an episode or every ``period`` seconds, of the part that drives (``gate+mpc``).

Where the two parts fail in different places (benchmarks/README.md, ``hybrid_design.py``), a fixed blend of them
(``baselines.hybrid``) or either alone leaves the difference unused; a gate can use it. The gate is a small policy
(an SB3 ``MlpPolicy``, two actions: 0 the agent, 1 its partner, the MPC) over :data:`FEATURES`, a summary of what the
robot sees (the task flag, the way to the subgoal, its own speed, the lidar by sector, the nearest people and the
VIP in the robot's frame), what the agent proposes, and which part drives, since when and how far the robot got in
the last period. It is trained by PPO on the agent's own training world (``baselines.gate_training``).

A gate decides every ``period`` seconds, or once at an episode's start (its ``hold``, ``"period"`` or
``"episode"``, :data:`~baselines.gate_config.GATE_HOLDS`): then the part it picks drives alone, exactly as it
would without the gate, and the gate is a choice of planner by what the robot sees at the start (the task, the
walls around it, the people near it). Deciding once, the partner may also be the hybrid of the agent and the
MPC (``partner="sdrl+mpc"``, :data:`~baselines.gate_config.GATE_PARTNERS`): the gate ``gate-hybrid@real`` picks
the agent or ``sdrl+mpc`` over the MPC it is given.

Deciding every period, both parts keep their own state whoever drives (:class:`Parts`): the agent decides at
every step, as it would alone, and the MPC's tracker takes every step's detections
(:meth:`~baselines.mpc.MPCPlanner.observe`); the MPC solves only while it drives, starting cold when it takes
over. The agent drives with its own check (its lookahead), the MPC with its constraints, collision check and
fallback.

``make_planner("gate+mpc")`` runs the shipped gate, ``gate-complete@real`` (one decision an episode, for
``sdrl-complete@real``); another gate's files: ``make_planner("gate+mpc", gate=<path>)``, in a protocol
``{ name = "gate+mpc", label = "gate-mine", gate = "<path>" }``; the gate over the hybrid:
``make_planner("gate+mpc", gate="gate-hybrid@real")``. A gate is two files, ``<name>.pt`` (the policy's state
dict) and ``<name>.json`` (its metadata: the agent it switches for, its partner, period and hold, its features
and its training); the shipped ones live in this package's ``weights`` folder.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from baselines.gate_config import GATE_HOLDS, check_partner
from baselines.hybrid import HybridPlanner
from baselines.mpc import MPCPlanner
from hybridnav.interface import Command, EpisodeInfo, Observation
from hybridnav.settings import instance, number, one_of, validate
from hybridnav.sim.robot import RobotConfig
from hybridnav.tasks import TaskFlag

__all__ = [
    "FEATURES",
    "GATES_DIR",
    "METADATA",
    "GatePlanner",
    "Parts",
    "gate_policy",
    "load_gate",
    "partner_planner",
    "save_gate",
]

GATES_DIR = Path(__file__).parent / "weights"
"""Where the shipped gates live."""

AGENT, MPC = 0, 1
"""The gate's actions: which part drives (``MPC``: the partner, the MPC or the hybrid over it)."""
METADATA = ("agent", "partner", "period", "hold")
"""What a gate's metadata must hold beside its features."""
N_SECTORS = 12  # lidar sectors, each its nearest return
N_NEAREST = 4  # people, nearest first
_POSITION, _SPEED, _DISTANCE, _SINCE = 5.0, 2.0, 10.0, 10.0  # [m], [m/s], [m], [s]: the features' scales

FEATURES = (
    *(f"flag_{flag.name.lower()}" for flag in TaskFlag),
    "subgoal_distance",
    "subgoal_cos",
    "subgoal_sin",
    "v",
    "w",
    *(f"lidar_{k}" for k in range(N_SECTORS)),
    *(f"person{k}_{q}" for k in range(N_NEAREST) for q in ("x", "y", "vx", "vy", "seen")),
    "people_2m",
    "people_4m",
    "vip_x",
    "vip_y",
    "vip_vx",
    "vip_vy",
    "vip_seen",
    "agent_v",
    "agent_w",
    "mpc_drives",
    "since_switch",
    "progress",
)
"""The gate's inputs, in order, each scaled to about [-1, 1] (positions over 5 m, speeds over 2 m/s, the robot's
command over its limits, the lidar over its range)."""

NET_ARCH = {"pi": [64, 64], "vf": [64, 64]}
"""The gate policy's network (SB3 ``MlpPolicy``)."""


def gate_policy() -> ActorCriticPolicy:
    """A fresh gate policy (:data:`FEATURES` in, the two parts out)."""
    obs_space = spaces.Box(-np.inf, np.inf, shape=(len(FEATURES),), dtype=np.float32)
    return ActorCriticPolicy(obs_space, spaces.Discrete(2), lambda _: 0.0, net_arch=NET_ARCH)


def save_gate(policy: ActorCriticPolicy, path: str | Path, metadata: dict[str, Any]) -> None:
    """Write ``path.pt`` (the policy's state dict) and ``path.json`` (``metadata`` and the features)."""
    for key in METADATA:
        if key not in metadata:
            raise ValueError(f"save_gate: metadata must contain {key!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({k: v.detach().cpu() for k, v in policy.state_dict().items()}, path.with_suffix(".pt"))
    record = {**metadata, "features": list(FEATURES)}
    path.with_suffix(".json").write_text(json.dumps(record, indent=2, sort_keys=True, default=str) + "\n")


def load_gate(path: str | Path) -> tuple[ActorCriticPolicy, dict[str, Any]]:
    """Read a gate written by :func:`save_gate` (a shipped one by name); returns the policy and its metadata.

    Raises:
        FileNotFoundError: no such gate.
        ValueError: naming the file: as :func:`~hybridnav.agents.policy.read_files` refuses it, a metadata
            ``period`` that is not a time > 0, ``hold`` not of :data:`~baselines.gate_config.GATE_HOLDS`,
            ``partner`` not of :data:`~baselines.gate_config.GATE_PARTNERS` (or not with its hold), features other
            than :data:`FEATURES`, weights that do not fit.
    """
    from hybridnav.agents.policy import load_state, read_files, shipped_path

    path = shipped_path(path, GATES_DIR)
    state, meta = read_files(path, "gate", {*METADATA, "features"}, GATES_DIR, "`hybridnav train-gate`")
    where = f"gate metadata {path.with_suffix('.json')}"
    validate(f"{where}: period", meta["period"], number(gt=0), "s")
    validate(f"{where}: hold", meta["hold"], one_of(GATE_HOLDS))
    check_partner(f"{where}: partner", meta["partner"], meta["hold"])
    if meta["features"] != list(FEATURES):
        raise ValueError(
            f"gate metadata {path.with_suffix('.json')}: features {meta['features']!r} are not this version's; "
            f"allowed: {list(FEATURES)} (train the gate again)"
        )
    policy = gate_policy()
    load_state(policy, state, path, "gate", "gate's MlpPolicy")
    policy.set_training_mode(False)
    return policy, meta


def partner_planner(partner: str, local: MPCPlanner, agent: str | Path) -> MPCPlanner | HybridPlanner:
    """The planner a gate's ``partner`` (:data:`~baselines.gate_config.GATE_PARTNERS`) names: ``local`` itself, or
    the hybrid of ``agent`` over it (:class:`~baselines.hybrid.HybridPlanner`'s defaults otherwise, but as the
    shipped gate was trained with it: without ``route``)."""
    return local if partner == "mpc" else HybridPlanner(local, agent=agent, route=False)


class Parts:
    """The agent and its partner a gate switches between, each keeping its own state whoever drives.

    Per step: :meth:`propose` (the agent decides, always), then :meth:`drive` (the command of the part that
    drives; the MPC only tracks while the agent drives). Per decision: :meth:`features`, then :meth:`switch`.
    With ``hold="episode"`` the one decision is at step 0; after it, :meth:`alone` (the part that drives, the
    other idle).

    Args:
        local: the MPC.
        agent: a shipped agent's name or the path of an agent's files.
        lookahead: the agent's own check, as :class:`~hybridnav.agents.policy.SDRLPlanner` takes it.
        period: [s] how long a decision holds (``hold="period"``).
        hold: ``"period"`` (a decision every period) or ``"episode"`` (one, at step 0).
        partner: ``"mpc"`` (``local`` itself) or ``"sdrl+mpc"`` (the hybrid of ``agent`` over ``local``, its
            defaults otherwise; ``hold="episode"`` only), :data:`~baselines.gate_config.GATE_PARTNERS`.

    Raises:
        ValueError: naming the setting: a ``local`` that is not an MPC, a period that is not a time > 0, a hold or
            partner unknown, or a partner other than the MPC with ``hold="period"``.
    """

    def __init__(
        self,
        local: MPCPlanner,
        agent: str | Path,
        lookahead: float | dict[str, Any] = 6.0,
        period: float = 1.0,
        hold: str = "period",
        partner: str = "mpc",
    ) -> None:
        from hybridnav.agents.policy import SDRLPlanner  # torch: only where a gate is made

        self.local = validate("gate local", local, instance(MPCPlanner))
        self.period = float(validate("gate period", period, number(gt=0), "s"))
        self.once = validate("gate hold", hold, one_of(GATE_HOLDS)) == "episode"
        check_partner("gate partner", partner, hold)
        self.agent = SDRLPlanner(agent=agent, lookahead=lookahead)
        self.partner = partner_planner(partner, local, agent)
        self.period_steps = 1
        self.mpc_drives = False
        self._robot = RobotConfig()  # the episode's: reset
        self._switched = 0.0  # [s] when the driving part last changed
        self._decided = (0.0, 0.0)  # (x, y) at the last decision

    def reset(self, info: EpisodeInfo) -> None:
        self.agent.reset(info)
        self.local.reference = None
        self.partner.reset(info)
        self.period_steps = max(1, round(self.period / info.dt))
        self._robot = info.robot
        self.mpc_drives = False
        self._switched = 0.0
        self._decided = (math.nan, math.nan)

    def decides(self, obs: Observation) -> bool:
        """Whether ``obs`` is a decision's step."""
        return obs.step == 0 if self.once else obs.step % self.period_steps == 0

    def alone(self, obs: Observation) -> Command:
        """The command of the part that drives, the other one idle (after a ``hold="episode"`` decision)."""
        return self.partner.act(obs) if self.mpc_drives else self.agent.act(obs)

    def propose(self, obs: Observation) -> Command:
        """The agent's command at this step (asked every step, so that its held action and history stay its own)."""
        return self.agent.act(obs)

    def drive(self, obs: Observation, proposal: Command) -> Command:
        """The command of the part that drives now (``proposal``: the agent's at this step)."""
        if self.mpc_drives:
            return self.partner.act(obs)
        self.local.observe(obs)
        return proposal

    def switch(self, obs: Observation, mpc_drives: bool) -> None:
        """A decision at ``obs``: which part drives until the next one."""
        if bool(mpc_drives) != self.mpc_drives:
            self._switched = obs.time
        self.mpc_drives = bool(mpc_drives)
        self._decided = (float(obs.robot_pose[0]), float(obs.robot_pose[1]))

    def features(self, obs: Observation, proposal: Command) -> np.ndarray:
        """:data:`FEATURES` at ``obs`` (float32)."""
        robot = self._robot
        x, y, theta = (float(q) for q in obs.robot_pose)
        c, s = math.cos(theta), math.sin(theta)
        rotation = np.array([[c, s], [-s, c]])  # world to robot frame

        flags = np.zeros(len(TaskFlag))
        flags[int(obs.flag)] = 1.0
        to_goal = rotation @ (np.asarray(obs.subgoal, dtype=float) - (x, y))
        distance = float(np.hypot(*to_goal))
        bearing = (to_goal / distance) if distance > 1e-9 else np.array([1.0, 0.0])
        v, w = (float(q) for q in obs.robot_velocity)
        own = [min(distance / _DISTANCE, 3.0), *bearing, v / max(robot.v_max, 1e-3), w / max(robot.w_max, 1e-3)]

        sectors = np.full(N_SECTORS, obs.lidar_range_max)
        index = ((np.asarray(obs.lidar_angles) + math.pi) / (2 * math.pi) * N_SECTORS).astype(int) % N_SECTORS
        np.minimum.at(sectors, index, np.asarray(obs.lidar_ranges, dtype=float))
        sectors /= obs.lidar_range_max

        humans = obs.humans
        rel = (np.asarray(humans.pos, dtype=float).reshape(-1, 2) - (x, y)) @ rotation.T
        vel = np.asarray(humans.vel, dtype=float).reshape(-1, 2) @ rotation.T
        gaps = np.hypot(rel[:, 0], rel[:, 1]) - np.asarray(humans.radius, dtype=float) - obs.robot_radius
        people = np.zeros((N_NEAREST, 5))
        for row, k in enumerate(np.argsort(gaps, kind="stable")[:N_NEAREST]):
            people[row] = [*np.clip(rel[k] / _POSITION, -2, 2), *np.clip(vel[k] / _SPEED, -2, 2), 1.0]
        crowding = [np.count_nonzero(gaps < 2.0) / 10.0, np.count_nonzero(gaps < 4.0) / 10.0]
        vip = np.zeros(5)
        if obs.vip is not None:
            vip[:] = [*np.clip(rel[obs.vip] / _POSITION, -2, 2), *np.clip(vel[obs.vip] / _SPEED, -2, 2), 1.0]

        reach = robot.v_max * self.period
        progress = 0.0 if math.isnan(self._decided[0]) else math.dist((x, y), self._decided) / max(reach, 1e-3)
        state = [
            proposal.v / max(robot.v_max, 1e-3),
            proposal.w / max(robot.w_max, 1e-3),
            float(self.mpc_drives),
            min((obs.time - self._switched) / _SINCE, 1.0),
            min(progress, 1.5),
        ]
        return np.concatenate([flags, own, sectors, people.ravel(), crowding, vip, state]).astype(np.float32)


class GatePlanner:
    """``gate+<local>``: a trained gate picks, every period or once an episode, the agent or its partner (the MPC, or
    the hybrid over it) to drive (see the module docstring).

    Args:
        local: the MPC (``make_planner`` builds it from ``local = {...}``); ``None``: one of the default settings
            (``make_planner("baselines.gate:GatePlanner", gate=path)``).
        gate: a shipped gate's name or the path of a gate's files.
        agent: the agent it switches for; default: the gate's own (its metadata's ``agent``).
        lookahead: the agent's own check, as :class:`~hybridnav.agents.policy.SDRLPlanner` takes it.
    """

    def __init__(
        self,
        local: MPCPlanner | None = None,
        gate: str | Path = "gate-complete@real",
        agent: str | Path | None = None,
        lookahead: float | dict[str, Any] = 6.0,
    ) -> None:
        self.policy, self.metadata = load_gate(gate)
        local = MPCPlanner() if local is None else local
        meta = self.metadata
        self.parts = Parts(local, agent or meta["agent"], lookahead, meta["period"], meta["hold"], meta["partner"])

    def reset(self, info: EpisodeInfo) -> None:
        self.parts.reset(info)

    def act(self, obs: Observation) -> Command:
        parts = self.parts
        if parts.once and obs.step > 0:
            return parts.alone(obs)
        proposal = parts.propose(obs)
        if parts.decides(obs):
            x = torch.as_tensor(parts.features(obs, proposal)).unsqueeze(0)
            with torch.no_grad():
                choice = int(self.policy.get_distribution(x).mode().item())
            parts.switch(obs, choice == MPC)
        return parts.drive(obs, proposal)
