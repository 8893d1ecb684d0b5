"""The planner interface: what a planner is told (EpisodeInfo, Observation, Humans) and answers (Command).

Anything with ``reset(info)`` and ``act(obs) -> Command`` is a :class:`Planner`.
This module sits between the world (:mod:`hybridnav.sim`, :mod:`hybridnav.tasks`)
and everything that speaks to planners: the registry (:mod:`hybridnav.planners`),
the episode loop (:mod:`hybridnav.episode`), the agents and the baselines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from hybridnav.sim.maps import Map
from hybridnav.sim.robot import RobotConfig
from hybridnav.tasks import TaskFlag

__all__ = ["Command", "EpisodeInfo", "Humans", "Observation", "Planner"]


@dataclass(frozen=True)
class Command:
    """A velocity command: linear ``v`` [m/s] and angular ``w`` [rad/s]."""

    v: float
    w: float


@dataclass(frozen=True)
class EpisodeInfo:
    """What a planner may know before an episode starts."""

    scenario: str
    task: str
    seed: int
    map: Map  # the static map (walls, pillars)
    goal: np.ndarray  # [m] the end goal
    dt: float  # [s] control period
    max_time: float  # [s] the episode's time limit
    robot: RobotConfig  # radius and command limits


@dataclass(frozen=True, eq=False)
class Humans:
    """The perceived dynamic agents (people and robots), one row each.

    ``kind`` and ``state`` hold :class:`~hybridnav.sim.pedestrians.PedType` and
    :class:`~hybridnav.sim.pedestrians.SocialState` values; ``id`` is stable
    over an episode.
    """

    pos: np.ndarray  # (N, 2) [m]
    vel: np.ndarray  # (N, 2) [m/s]
    radius: np.ndarray  # (N,) [m]
    kind: np.ndarray  # (N,)
    state: np.ndarray  # (N,)
    safety_distance: np.ndarray  # (N,) [m]
    id: np.ndarray  # (N,)

    def __len__(self) -> int:
        return len(self.pos)


@dataclass(frozen=True, eq=False)
class Observation:
    """What a planner sees at one step (world frame unless stated).

    Attributes:
        time: episode time [s].
        step: step index.
        robot_pose: ``(x, y, theta)`` [m, m, rad].
        robot_velocity: ``(v, w)`` [m/s, rad/s], the last applied command.
        robot_radius: [m].
        goal: the end goal ``(x, y)`` [m].
        subgoal: where the task wants the robot now ``(x, y)`` [m] (its own position: wait).
        flag: the task flag (:class:`~hybridnav.tasks.TaskFlag`, 0..5).
        lidar_ranges: ``(B,)`` [m].
        lidar_angles: ``(B,)`` beam angles relative to the heading [rad].
        lidar_range_max: [m].
        humans: the perceived agents: within perception range and in line of sight (walls and pillars hide them).
        vip: row of the VIP in ``humans``, or ``None``.
    """

    time: float
    step: int
    robot_pose: np.ndarray
    robot_velocity: np.ndarray
    robot_radius: float
    goal: np.ndarray
    subgoal: np.ndarray
    flag: TaskFlag
    lidar_ranges: np.ndarray
    lidar_angles: np.ndarray
    lidar_range_max: float
    humans: Humans
    vip: int | None


@runtime_checkable
class Planner(Protocol):
    """A planner: told about the episode once, then asked for a command every step."""

    def reset(self, info: EpisodeInfo) -> None: ...

    def act(self, obs: Observation) -> Command: ...
