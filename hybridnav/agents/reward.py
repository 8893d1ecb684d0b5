"""The paper's dense reward (eq. 1–3), term by term, and a smoothness term: :class:`Reward`, :class:`RewardConfig`.

Per step, after ``episode.step(...)``,
``R = r_goal + r_collision + r_too_close + r_safety + r_progress + r_smooth``:

* ``goal``: +2 once, when the episode ends in success (the task decides:
  the end goal reached, with the VIP delivered or following).
* ``collision``: −4 once, when the episode ends in a collision (the world's
  exact disc test; the authors test ``min(lidar) <= robot radius``).
* ``too_close``: −0.15 while the smallest lidar range is below
  1.5 × the robot radius (paper ``r_ss``; the authors' ``safe_dist``).
* ``safety``: for every dynamic agent whose centre is closer to the robot's
  centre than its safety distance ``d_safe`` (type × social state),
  ``−w · exp(1 − d / d_safe)`` (paper ``r_sd``, written there with a plus sign,
  a penalty in every version of the authors' code). The authors' last code
  (``rule_03``, arena-sim-to-real) uses ``w = 0.07 · d_safe`` and adds
  ``0.2 · |v_robot|`` per intrusion, and includes robot obstacles: set
  ``safety_weight=0``, ``safety_weight_per_metre=0.07``,
  ``safety_speed_weight=0.2`` for it.
* ``progress``: the paper's ``r_d`` towards the task's current goal (the
  subgoal): ``+0.018 · exp(1 − t)`` (``t = step / max_steps``) when the
  robot got closer and the task condition holds, −0.03 when the distance is
  unchanged, −0.014 otherwise (paper; the authors' code gives −0.05·e ≈
  −0.136 for moving away: ``progress_away=-0.05 * math.e``).
  With ``progress_per_metre > 0`` (beyond the paper; the training default,
  :class:`~hybridnav.agents.config.TrainConfig`) the positive reward is
  ``progress_per_metre × (metres gained)`` instead: the paper's pays the same
  per step however little the robot gained, so an agent earns most by
  creeping to the goal, and its best actions are the slow turns ``left`` and
  ``right`` (they steer *and* gain every step) — the zig-zag the first agents
  learned. Paid per metre, the whole progress reward of an episode is fixed
  by the distance, and the fastest straight drive earns it soonest.

* ``smooth`` (beyond the paper): ``−smooth_w · |Δw| / w_max − smooth_v ·
  |Δv| / v_max`` for the change of the applied command since the last step
  (``w_max``, ``v_max`` the robot's limits). The paper's six actions stay;
  an agent that flips between left and right (Δw = 1 rad/s every step) pays
  ``0.05 × 1 / 2.84 ≈ 0.018`` per flip, the size of the progress reward.
  ``smooth_w = smooth_v = 0`` is the paper's reward.

Task conditions of the positive progress reward (paper Sec. III-D):
guiding — ρ_vip ≥ 3 m while approaching the VIP (flag 1), ρ_vip ≤ 4 m while
leading it (flag 2); following — ρ_vip ≥ 4 m (flags 3, 4, 5: approach,
follow, let it clear the goal).

Progress is measured by the robot's own motion towards the *current*
subgoal: ``|p_{t-1} − g_t| − |p_t − g_t|``, both distances to the same
subgoal, so a subgoal switch (a flag change) or a walking VIP cause no spike.
An agent that sees the next waypoint instead of the subgoal (the observation's
``waypoints``) is rewarded for progress towards that waypoint: ``reward(episode,
subgoal=waypoint)``.
While the task says *wait* (flags 3 and 4 with the VIP within reach: the
subgoal is the robot's own position) the paper's goal is "none" and the
progress term is ``wait_progress`` (0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridnav.episode import Episode
from hybridnav.settings import boolean, checked_init, number, setting
from hybridnav.sim.pedestrians import PedType
from hybridnav.tasks import TaskFlag

__all__ = ["TERMS", "Reward", "RewardConfig"]

TERMS = ("goal", "collision", "too_close", "safety", "progress", "smooth")
"""Names of the reward terms, in the order of ``info["reward_terms"]``."""

_IS_PERSON = np.array([k in (PedType.ADULT, PedType.CHILD, PedType.ELDER) for k in PedType], dtype=bool)
_WAIT_FLAGS = (TaskFlag.REQUESTING_FOLLOWER, TaskFlag.GUIDE_TO_GOAL)
_WAIT_EPS = 1e-9  # [m] a subgoal this close to the robot is the task's "wait"


@checked_init
@dataclass(frozen=True)
class RewardConfig:
    """Constants of the reward (defaults: the paper's; the authors' code values in the docs)."""

    goal: float = setting(2.0, check=number(ge=0), doc="reward when the episode ends in success (paper r_s = 2)")
    collision: float = setting(
        -4.0, check=number(le=0), doc="reward when the episode ends in a collision (paper r_c = -4)"
    )
    too_close: float = setting(
        -0.15,
        check=number(le=0),
        doc="reward per step while the closest lidar range is below ``too_close_factor`` × robot radius "
        "(paper r_ss = -0.15)",
    )
    too_close_factor: float = setting(1.5, check=number(gt=0), doc="that threshold in robot radii (code: 1.5)")
    safety_weight: float = setting(
        0.08,
        check=number(ge=0),
        doc="``w`` of the safety-zone term ``-w e^(1 - d/d_safe)`` per intruded agent (paper r_sd: 0.08; code: 0)",
    )
    safety_weight_per_metre: float = setting(
        0.0, unit="1/m", check=number(ge=0), doc="added to ``w`` per metre of ``d_safe`` (paper: 0; code: 0.07)"
    )
    safety_speed_weight: float = setting(
        0.0,
        unit="s/m",
        check=number(ge=0),
        doc="per intruded agent, ``-weight × |v|`` more, ``v`` the robot's speed (paper: 0; code: 0.2)",
    )
    safety_includes_robots: bool = setting(
        True,
        check=boolean(),
        doc="machines (forklift, service and random robots) count for the safety term too (code: yes; paper: "
        '"dynamic obstacles")',
    )
    progress: float = setting(0.018, check=number(ge=0), doc="positive progress reward, ``× e^(1 - t)`` (paper: 0.018)")
    progress_still: float = setting(
        -0.03, check=number(le=0), doc="progress term when the distance is unchanged (paper, code: -0.03)"
    )
    progress_away: float = setting(
        -0.014, check=number(le=0), doc="progress term otherwise (paper: -0.014; code: -0.05 e ≈ -0.136)"
    )
    progress_tolerance: float = setting(
        1e-6, unit="m", check=number(ge=0), doc="a distance change within ± this counts as unchanged"
    )
    progress_per_metre: float = setting(
        0.0,
        unit="1/m",
        check=number(ge=0),
        doc="> 0: the positive progress reward per metre gained instead of ``progress`` per step (paper: 0, the "
        "per-step reward)",
    )
    wait_progress: float = setting(
        0.0, check=number(), doc='progress term while the task says wait (the paper\'s goal "none")'
    )
    guide_approach_min: float = setting(
        3.0, unit="m", check=number(gt=0), doc="guiding flag 1: positive progress only while ρ_vip ≥ this (paper: 3)"
    )
    guide_lead_max: float = setting(
        4.0, unit="m", check=number(gt=0), doc="guiding flag 2: positive progress only while ρ_vip ≤ this (paper: 4)"
    )
    follow_min: float = setting(
        4.0,
        unit="m",
        check=number(gt=0),
        doc="following flags 3–5: positive progress only while ρ_vip ≥ this (paper: 4)",
    )
    smooth_w: float = setting(
        0.05, check=number(ge=0), doc="weight of the turn-rate change, per ``w_max`` of change (paper: 0)"
    )
    smooth_v: float = setting(
        0.05, check=number(ge=0), doc="weight of the speed change, per ``v_max`` of change (paper: 0)"
    )


class Reward:
    """The dense reward of one episode; call :meth:`reset` at its start and the reward after every step.

    ``reward(episode) -> (total, terms)``: ``terms`` maps each name of
    :data:`TERMS` to its value, and ``total == sum(terms.values())``.
    """

    def __init__(self, config: RewardConfig | None = None):
        self.config = config if config is not None else RewardConfig()
        self.initial_distance: float | None = None  # [m] robot → subgoal at reset
        self._prev: tuple[float, float] | None = None  # robot position at the previous call
        self._prev_command = (0.0, 0.0)  # (v, w) applied before the last step

    def reset(self, episode: Episode) -> None:
        """Start an episode: remember the robot's position and its distance to the current subgoal."""
        r = episode.world.robot
        self._prev = (r.x, r.y)
        self._prev_command = (r.v, r.w)
        self.initial_distance = math.hypot(r.x - episode.subgoal[0], r.y - episode.subgoal[1])

    def __call__(self, episode: Episode, subgoal: np.ndarray | None = None) -> tuple[float, dict[str, float]]:
        """The reward of the step just taken; progress is towards ``subgoal`` (default: the task's)."""
        if self._prev is None:
            raise RuntimeError("Reward called before reset(episode)")
        c, world = self.config, episode.world
        robot = world.robot
        scan = world.scan()
        terms = {
            "goal": c.goal if episode.outcome == "success" else 0.0,
            "collision": c.collision if episode.outcome == "collision" else 0.0,
            "too_close": c.too_close if len(scan) and scan.min() < c.too_close_factor * robot.config.radius else 0.0,
            "safety": self._safety(episode),
            "progress": self._progress(episode, episode.subgoal if subgoal is None else subgoal),
            "smooth": self._smooth(robot),
        }
        self._prev = (robot.x, robot.y)
        self._prev_command = (robot.v, robot.w)
        return sum(terms.values()), terms

    def _smooth(self, robot) -> float:
        """``-smooth_w |Δw| / w_max - smooth_v |Δv| / v_max`` for the applied command's change over the step."""
        c, limits = self.config, robot.config
        dv, dw = robot.v - self._prev_command[0], robot.w - self._prev_command[1]
        return -(c.smooth_w * abs(dw) / limits.w_max + c.smooth_v * abs(dv) / limits.v_max)

    def _safety(self, episode: Episode) -> float:
        """``-Σ (w + w_m d_safe) e^(1 - d/d_safe) + w_v |v|`` over the agents whose centre is within ``d_safe``."""
        c, world = self.config, episode.world
        peds, robot = world.peds, world.robot
        if len(peds) == 0:
            return 0.0
        d = np.hypot(peds.pos[:, 0] - robot.x, peds.pos[:, 1] - robot.y)
        d_safe = peds.safety_distance
        inside = d < d_safe
        if not c.safety_includes_robots:
            inside &= _IS_PERSON[peds.kind]
        if not inside.any():
            return 0.0
        d, d_safe = d[inside], d_safe[inside]
        weight = c.safety_weight + c.safety_weight_per_metre * d_safe
        return -float(np.sum(weight * np.exp(1.0 - d / d_safe)) + c.safety_speed_weight * abs(robot.v) * len(d))

    def _progress(self, episode: Episode, subgoal: np.ndarray) -> float:
        c, world = self.config, episode.world
        x, y = world.robot.x, world.robot.y
        gx, gy = subgoal[0], subgoal[1]
        now = math.hypot(x - gx, y - gy)
        if episode.flag in _WAIT_FLAGS and now <= _WAIT_EPS:
            return c.wait_progress
        before = math.hypot(self._prev[0] - gx, self._prev[1] - gy)
        change = before - now  # > 0: closer to the same subgoal
        if change > c.progress_tolerance and self._condition(episode):
            if c.progress_per_metre > 0:
                return c.progress_per_metre * change
            return c.progress * math.exp(1.0 - world.steps / episode.max_steps)
        if abs(change) <= c.progress_tolerance:
            return c.progress_still
        return c.progress_away

    def _condition(self, episode: Episode) -> bool:
        """The task's condition for positive progress (always true for navigation, flag 0)."""
        c, flag = self.config, episode.flag
        if flag == TaskFlag.NAVIGATION:
            return True
        rho = episode.task.vip_distance(episode.world)
        if flag == TaskFlag.REQUESTING_GUIDE:
            return rho >= c.guide_approach_min
        if flag == TaskFlag.FOLLOWING_GUIDE:
            return rho <= c.guide_lead_max
        return rho >= c.follow_min
