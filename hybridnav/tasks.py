"""The robot's tasks: navigation, guiding a VIP, following a VIP (paper Alg. 1 and 2).

A task watches the world each step: it runs its VIP's state machine (the
authors' pedsim fork), says which goal the robot should head for now (the
*subgoal*) and the *task flag*, and decides when the episode is over.

VIP state machine:

* guiding: ``REQUESTING_GUIDE`` (stands) → ``FOLLOWING_GUIDE`` once the robot
  is within ``start_distance``; then the VIP walks towards the robot with a
  keep-distance force ``-k (d - d_keep)`` away from the robot (it holds about
  3.1 m), switching between 1× and 2× its speed; it can get stuck in the crowd.
* following: ``REQUESTING_FOLLOWER`` (stands) → ``GUIDE_TO_GOAL`` once the
  robot is within ``start_distance``: the VIP walks at 2× speed to a point
  3–5 m from the goal at a random angle, then to the goal; there it turns
  ``CLEARING_GOAL`` and walks on, pushed away from the robot (``1/d`` while
  ``d < start_distance``). Unlike the authors' VIP, ours waits while the robot
  is out of reach (``TaskConfig.vip_waits``): at 0.22 m/s the robot cannot
  keep up with a VIP at 2 × 0.3 m/s, and the task would be impossible. It
  waits only once the robot is ``vip_wait_margin`` (0.2 m) beyond
  ``start_distance``, where the robot is told to wait: with the two rules on
  one line, a robot standing just beyond it and a VIP waiting for it to come
  closer stall each other (``docs/results.md``). It
  counts as delivered if the robot is within ``start_distance +
  deliver_margin`` when it arrives (a stopping VIP drifts about v·tau = 0.3 m).

The VIP is steered with :meth:`~hybridnav.sim.world.World.steer`, so that
on maps with walls it walks around them (routed through doors) instead of
getting pinned against a wall between it and its target.

Flags and the robot's current goal:

====  ===========================================  ======================
flag  VIP state                                    robot's current goal
====  ===========================================  ======================
0     no VIP (navigation)                          the goal
1     requesting guide, or following with ρ > 4    the VIP
2     following guide, ρ ≤ 4                       the goal
3     requesting follower                          the VIP; wait if ρ ≤ 4
4     guide to goal                                as flag 3
5     clearing goal                                the goal
====  ===========================================  ======================

"Wait" is expressed as the robot's own position as the subgoal. The flags
are the :class:`TaskFlag` values; everything that reads or writes a flag
(the reward, the observation, the metrics) uses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from hybridnav.settings import Rule, boolean, checked_init, number, optional, pair, setting
from hybridnav.sim.pedestrians import SocialState
from hybridnav.sim.world import World

__all__ = [
    "OUTCOMES",
    "TASKS",
    "TASK_FLAGS",
    "FollowingTask",
    "GuidingTask",
    "NavigationTask",
    "Task",
    "TaskConfig",
    "TaskFlag",
    "make_task",
]

TASKS = ("navigation", "guiding", "following")


class TaskFlag(IntEnum):
    """The task flag: what the task asks of the robot now (the table above), named after the VIP's state."""

    NAVIGATION = 0
    """No VIP: drive to the goal."""
    REQUESTING_GUIDE = 1
    """Guiding: the VIP asks for a guide, or follows farther than ``start_distance``: drive to the VIP."""
    FOLLOWING_GUIDE = 2
    """Guiding: the VIP follows within ``start_distance``: drive to the goal."""
    REQUESTING_FOLLOWER = 3
    """Following: the VIP asks for a follower: drive to the VIP, wait within reach."""
    GUIDE_TO_GOAL = 4
    """Following: the VIP walks to the goal: as :attr:`REQUESTING_FOLLOWER`."""
    CLEARING_GOAL = 5
    """Following: the VIP is delivered and clears the goal: drive to the goal."""


TASK_FLAGS = {
    "navigation": (TaskFlag.NAVIGATION,),
    "guiding": (TaskFlag.REQUESTING_GUIDE, TaskFlag.FOLLOWING_GUIDE),
    "following": (TaskFlag.REQUESTING_FOLLOWER, TaskFlag.GUIDE_TO_GOAL, TaskFlag.CLEARING_GOAL),
}
"""The flags each task of :data:`TASKS` raises."""


OUTCOMES = ("success", "collision", "timeout", "vip_lost", "error")
"""Episode outcomes. ``vip_lost``: the VIP got farther than ``lost_distance``
after the task began, or (following) reached the goal with the robot out of reach."""


@checked_init(
    rules=[Rule("lost_distance", "> start_distance", lambda c: c.lost_distance > c.start_distance)],
)
@dataclass(frozen=True)
class TaskConfig:
    """Task thresholds (authors' code values)."""

    goal_radius: float = setting(0.5, unit="m", check=number(gt=0), doc="the robot has reached a goal inside it")
    start_distance: float = setting(
        4.0, unit="m", check=number(gt=0), doc='ρ at which a requesting VIP starts its task; also the "close" band'
    )
    keep_distance: float = setting(3.1, unit="m", check=number(gt=0), doc="guiding: distance the following VIP holds")
    keep_gain: float = setting(
        10.0, unit="1/s²", check=number(ge=0), doc="guiding: keep-distance force per metre of error"
    )
    keep_max: float = setting(5.0, unit="m/s²", check=number(ge=0), doc="cap of the keep-distance force")
    speed_switch_time: float = setting(
        5.0, unit="s", check=number(gt=0), doc="guiding: mean time between 1× and 2× speed switches"
    )
    subgoal_distance: tuple[float, float] = setting(
        (3.0, 5.0), unit="m", check=pair(number(ge=0)), doc="following: VIP's intermediate point from the goal"
    )
    vip_goal_radius: float = setting(
        0.3, unit="m", check=number(gt=0), doc="following: the VIP has reached a point inside it"
    )
    pull_away_gain: float = setting(
        1.0,
        unit="m²/s²",
        check=number(ge=0),
        doc="following: clearing VIP's push, gain / d, for d < ``start_distance``",
    )
    lost_distance: float = setting(
        10.0, unit="m", check=number(gt=0), doc="the VIP is lost beyond this once its task began"
    )
    vip_waits: bool = setting(
        True,
        check=boolean(),
        doc="following: the VIP stands while ρ > ``start_distance`` + ``vip_wait_margin`` (the authors' VIP never "
        "waits)",
    )
    vip_wait_margin: float = setting(
        0.2,
        unit="m",
        check=number(ge=0),
        doc="following: how far beyond ``start_distance`` the robot may fall before the VIP waits: a band in which "
        "both move on, so that the VIP's rule and the robot's (wait within ``start_distance``) do not meet (0: "
        "they do, and a robot standing just beyond it holds the VIP)",
    )
    deliver_margin: float = setting(
        0.5,
        unit="m",
        check=number(ge=0),
        doc="following: ρ may exceed ``start_distance`` by this when the VIP arrives",
    )
    follow_distance: float | None = setting(
        None,
        unit="m",
        check=optional(number(gt=0)),
        doc="following: the robot is told to wait (its subgoal is where it stands) within this of the VIP; "
        "``None``: ``start_distance`` (the paper's). A recorded VIP walks on without waiting, so its follower "
        "keeps closer (``scenarios``: 1.5 m)",
    )


class Task:
    """Navigation: head for the goal; success inside ``goal_radius``. Base class of the VIP tasks."""

    name = "navigation"

    def __init__(self, goal: np.ndarray, config: TaskConfig, rng: np.random.Generator, vip: int | None = None):
        self.goal = np.asarray(goal, dtype=float)
        self.config = config
        self.rng = rng
        self.vip = vip
        self.started = False  # the VIP's task phase began (robot came within start_distance)
        self.vip_lost_events = 0
        self._spot: np.ndarray | None = None  # where the VIP stands (requesting, or waiting for its follower)

    def _hold_spot(self, world: World) -> None:
        """Keep a standing VIP on the spot where it began to stand: pushed off it (crowd, walls), it walks back."""
        if self._spot is None:
            self._spot = world.peds.pos[self.vip].copy()
        world.steer(self.vip, self._spot)

    def vip_state(self, world: World) -> int:
        """The VIP's social state as a Python ``int`` (comparing a numpy scalar with an ``IntEnum`` costs ~10 µs)."""
        return int(world.peds.state[self.vip])

    def vip_distance(self, world: World) -> float:
        """ρ_vip [m], the robot–VIP centre distance (``nan`` without a VIP)."""
        if self.vip is None:
            return math.nan
        p = world.peds.pos[self.vip]
        return math.hypot(p[0] - world.robot.x, p[1] - world.robot.y)

    def update(self, world: World) -> np.ndarray | None:
        """Advance the VIP's state machine before the world steps; returns the VIP's extra acceleration."""
        return None

    def flag_and_subgoal(self, world: World) -> tuple[TaskFlag, np.ndarray]:
        """The task flag and the robot's current goal [m]."""
        return TaskFlag.NAVIGATION, self.goal

    def outcome(self, world: World) -> tuple[str | None, str]:
        """``(outcome, reason)`` once the episode is over, ``(None, "")`` while it runs (collisions aside)."""
        if self._robot_at_goal(world):
            return "success", "robot reached the goal"
        return None, ""

    def _robot_at_goal(self, world: World) -> bool:
        return math.hypot(world.robot.x - self.goal[0], world.robot.y - self.goal[1]) < self.config.goal_radius

    def _extra(self, world: World, force: np.ndarray) -> np.ndarray:
        acc = np.zeros((len(world.peds), 2))
        acc[self.vip] = force
        return acc

    def _begins(self, world: World, rho: float, requesting: SocialState, active: SocialState) -> bool:
        """A requesting VIP holds its spot; it turns ``active`` (the task starts) once ρ ≤ start_distance.

        Returns True on the step the task starts.
        """
        if self.vip_state(world) != requesting:
            return False
        self._hold_spot(world)
        if rho > self.config.start_distance:
            return False
        world.peds.state[self.vip] = active
        self.started = True
        return True

    def _lost(self, world: World) -> bool:
        if self.started and self.vip_distance(world) > self.config.lost_distance:
            self.vip_lost_events += 1
            return True
        return False


NavigationTask = Task


class GuidingTask(Task):
    """Guiding (paper Alg. 1): reach the VIP, then lead it to the goal while it follows within 4 m."""

    name = "guiding"

    def __init__(self, goal, config, rng, vip):
        super().__init__(goal, config, rng, vip)
        self._base_speed: float | None = None
        self._switch_at = 0.0

    def update(self, world: World) -> np.ndarray | None:
        p, c, i = world.peds, self.config, self.vip
        rho = self.vip_distance(world)
        if self._begins(world, rho, SocialState.REQUESTING_GUIDE, SocialState.FOLLOWING_GUIDE):
            self._base_speed = float(p.speed[i])
            self._switch_at = world.time
        if self.vip_state(world) != SocialState.FOLLOWING_GUIDE:
            return None
        if world.time >= self._switch_at:
            factor = 2.0 if p.speed[i] <= self._base_speed else 1.0
            p.speed[i] = factor * self._base_speed
            self._switch_at = world.time + self.rng.exponential(c.speed_switch_time)
        world.steer(i, world.robot.position)
        if world.is_routed(i):  # the robot is behind a wall: the keep-distance force acts along the route
            away = p.pos[i] - p.goal[i]
            away /= max(float(np.hypot(*away)), 1e-9)
        else:
            away = (p.pos[i] - world.robot.position) / max(rho, 1e-9)
        magnitude = float(np.clip(-c.keep_gain * (rho - c.keep_distance), -c.keep_max, c.keep_max))
        return self._extra(world, magnitude * away)

    def flag_and_subgoal(self, world: World) -> tuple[TaskFlag, np.ndarray]:
        if self.vip_state(world) == SocialState.FOLLOWING_GUIDE and (
            self.vip_distance(world) <= self.config.start_distance
        ):
            return TaskFlag.FOLLOWING_GUIDE, self.goal
        return TaskFlag.REQUESTING_GUIDE, world.peds.pos[self.vip].copy()

    def outcome(self, world: World) -> tuple[str | None, str]:
        if self._lost(world):
            return "vip_lost", f"VIP farther than {self.config.lost_distance} m from the robot"
        flag, _ = self.flag_and_subgoal(world)
        if flag == TaskFlag.FOLLOWING_GUIDE and self._robot_at_goal(world):
            return "success", "robot reached the goal with the VIP following within reach"
        return None, ""


class FollowingTask(Task):
    """Following (paper Alg. 2): reach the VIP, follow it to the goal, let it clear the goal, arrive."""

    name = "following"

    def __init__(self, goal, config, rng, vip):
        super().__init__(goal, config, rng, vip)
        self.route: list[np.ndarray] = []
        self.delivered = False

    def update(self, world: World) -> np.ndarray | None:
        p, c, i = world.peds, self.config, self.vip
        rho = self.vip_distance(world)
        if self._begins(world, rho, SocialState.REQUESTING_FOLLOWER, SocialState.GUIDE_TO_GOAL):
            p.speed[i] *= 2.0
            self.route = [self._subgoal_near_goal(world), self.goal.copy()]
        if self.vip_state(world) == SocialState.GUIDE_TO_GOAL:
            if np.linalg.norm(p.pos[i] - self.route[0]) < c.vip_goal_radius:
                self.route.pop(0)
                if not self.route:
                    self.delivered = rho <= c.start_distance + c.deliver_margin
                    p.state[i] = SocialState.CLEARING_GOAL
                    p.speed[i] /= 2.0
                    world.steer(i, world.map.sample_free(self.rng, 1, clearance=float(p.radius[i]))[0])
            if self.route:
                # The VIP waits for its follower when the robot falls out of reach
                # (a 0.22 m/s robot cannot keep up with a VIP at 2 × 0.3 m/s otherwise).
                if c.vip_waits and rho > c.start_distance + c.vip_wait_margin:
                    self._hold_spot(world)
                else:
                    self._spot = None  # walking on; a later wait holds the spot where it begins
                    world.steer(i, self.route[0])
        if self.vip_state(world) == SocialState.CLEARING_GOAL and rho < c.start_distance:
            away = (p.pos[i] - world.robot.position) / max(rho, 1e-9)
            return self._extra(world, c.pull_away_gain / max(rho, 0.1) * away)
        return None

    def _subgoal_near_goal(self, world: World) -> np.ndarray:
        """A free point 3–5 m from the goal at a random angle (the goal itself if none is found)."""
        lo, hi = self.config.subgoal_distance
        r = float(world.peds.radius[self.vip])
        for _ in range(100):
            d, a = self.rng.uniform(lo, hi), self.rng.uniform(-math.pi, math.pi)
            point = self.goal + d * np.array([math.cos(a), math.sin(a)])
            if world.map.is_free(point, r)[0]:
                return point
        return self.goal.copy()

    def flag_and_subgoal(self, world: World) -> tuple[TaskFlag, np.ndarray]:
        state = self.vip_state(world)
        if state == SocialState.CLEARING_GOAL:
            return TaskFlag.CLEARING_GOAL, self.goal
        flag = TaskFlag.REQUESTING_FOLLOWER if state == SocialState.REQUESTING_FOLLOWER else TaskFlag.GUIDE_TO_GOAL
        c = self.config
        if self.vip_distance(world) <= (c.start_distance if c.follow_distance is None else c.follow_distance):
            return flag, world.robot.position  # wait
        return flag, world.peds.pos[self.vip].copy()

    def outcome(self, world: World) -> tuple[str | None, str]:
        if self.vip_state(world) == SocialState.CLEARING_GOAL and not self.delivered:
            self.vip_lost_events += 1
            return "vip_lost", "the VIP reached the goal with the robot out of reach"
        if self.vip_state(world) == SocialState.GUIDE_TO_GOAL and self._lost(world):
            return "vip_lost", f"VIP farther than {self.config.lost_distance} m from the robot"
        if self.delivered and self._robot_at_goal(world):
            return "success", "VIP delivered to the goal, then the robot arrived"
        return None, ""


_TASK_CLASSES = {"navigation": Task, "guiding": GuidingTask, "following": FollowingTask}
VIP_REQUEST_STATE = {"guiding": SocialState.REQUESTING_GUIDE, "following": SocialState.REQUESTING_FOLLOWER}


def make_task(name: str, goal: np.ndarray, config: TaskConfig, rng: np.random.Generator, vip: int | None) -> Task:
    """The task ``name`` (one of :data:`TASKS`); the VIP tasks need a VIP index."""
    if name not in _TASK_CLASSES:
        raise ValueError(f"task {name!r} is unknown; allowed: {list(TASKS)}")
    if (vip is None) != (name == "navigation"):
        raise ValueError(f"task {name!r}: a VIP is {'not ' if name == 'navigation' else ''}needed")
    return _TASK_CLASSES[name](goal, config, rng, vip)
