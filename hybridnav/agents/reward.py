"""The paper's dense reward (eq. 1–3), term by term, and a smoothness term: :class:`Reward`, :class:`RewardConfig`.

Per step, after ``episode.step(...)``,
``R = r_goal + r_collision + r_too_close + r_safety + r_progress + r_smooth``:

* ``goal``: +2 once, when the episode ends in success (the task decides:
  the end goal reached, with the VIP delivered or following); ``lost``
  (beyond the paper, 0 by default) once when it ends with the VIP lost. The
  paper prices a collision and nothing else that ends an episode, so that
  letting a VIP walk away, which fails the task as a collision does, ends it
  for free.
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
  ``safety_speed_weight=0.2`` for it. ``safety_zone="yield"`` (beyond the
  paper, off by default) sizes ``d_safe`` by how little the state gives way to
  the robot in the ``aware`` crowd (:func:`zone_factors`) instead of the
  authors' state factors, which give talking-and-walking people (who barely
  yield and cause most collisions) a smaller zone than walking ones (what a
  trial gave: ``docs/results.md``).
  ``contact_weight`` (beyond the paper, 0 by default) adds to the term, per
  person (the VIP aside) whose disc would touch the robot's within
  ``contact_horizon`` seconds if both kept their velocities,
  ``−contact_weight × (1 − t / contact_horizon)``, ``t`` that time (0 when
  they touch): it prices standing in someone's way before they are near,
  which distance alone does not (its trials: ``docs/results.md``).
* ``progress``: the paper's ``r_d`` towards the task's current goal (the
  subgoal): ``+0.018 · exp(1 − t)`` (``t = step / max_steps``) when the
  robot got closer and the task condition holds, −0.03 when the distance is
  unchanged, −0.014 otherwise (paper; the authors' code gives −0.05·e ≈
  −0.136 for moving away: ``progress_away=-0.05 * math.e``).
  With ``progress_per_metre > 0`` (beyond the paper; the training default,
  :class:`~hybridnav.agents.config.TrainConfig`) the term is
  ``progress_per_metre × (metres gained)`` instead, ``−progress_away_per_metre
  × (metres lost)`` for metres lost (and for metres gained while the task
  condition below fails), and ``progress_still`` when the distance is
  unchanged. The paper's pays the same per step however little the robot
  gained, so an agent earns most by creeping to the goal, and its best
  actions are the slow turns ``left`` and ``right`` (they steer *and* gain
  every step) — the zig-zag the first agents learned. Paid per metre, the
  progress of an episode is fixed by the distance, and the fastest drive
  earns it soonest. Losses dearer than gains: at the same rate both ways (a
  potential-based shaping) driving in small circles gains as much as it
  loses and never collides (the trials: ``docs/results.md``).

* ``smooth`` (beyond the paper): ``−smooth_w · |Δw| / w_max − smooth_v ·
  |Δv| / v_max − smooth_flip · [w turned from one side to the other]`` for
  the change of the applied command since the last step (``w_max``,
  ``v_max`` the robot's limits). The paper's six actions stay; an agent that
  flips between left and right (Δw = 1 rad/s every step) pays ``0.05 × 1 /
  2.84 ≈ 0.018`` per flip through ``smooth_w``, plus ``smooth_flip``.
  ``smooth_w = smooth_v = smooth_flip = 0`` is the paper's reward. A price on
  every change of command strong enough to stop the flipping freezes the
  policy on one action (``docs/results.md``); the flip term prices the
  zig-zag alone: holding a turn, or going from a turn to straight, costs
  nothing more.

Task conditions of the positive progress reward (paper Sec. III-D):
guiding — ρ_vip ≥ 3 m while approaching the VIP (flag 1), ρ_vip ≤ 4 m while
leading it (flag 2); following — ρ_vip ≥ 4 m (flags 3, 4, 5: approach,
follow, let it clear the goal). Where the task tells the robot to wait closer
to the VIP than that (``TaskConfig.follow_distance``: a recorded VIP, who does
not wait for its follower, is followed within 1.5 m), approaching and
following (flags 3, 4) pay down to that distance: the paper's 4 m would
charge every metre the robot closes on such a VIP.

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
from numba import njit

from hybridnav.episode import Episode
from hybridnav.settings import boolean, checked_init, number, one_of, setting
from hybridnav.sim.awareness import AwarenessConfig
from hybridnav.sim.pedestrians import SAFETY_RADIUS, STATE_FACTOR, PedType, SocialState
from hybridnav.tasks import TaskConfig, TaskFlag

__all__ = ["TERMS", "Reward", "RewardConfig", "follow_distance", "outcome_code", "reward_batch", "reward_terms"]

TERMS = ("goal", "collision", "too_close", "safety", "progress", "smooth")
"""Names of the reward terms, in the order of ``info["reward_terms"]``."""

_IS_PERSON = np.array([k in (PedType.ADULT, PedType.CHILD, PedType.ELDER) for k in PedType], dtype=bool)

SAFETY_ZONES = ("paper", "yield")
"""How the safety term's ``d_safe`` depends on the social state (:attr:`RewardConfig.safety_zone`)."""


def zone_factors(zone: str) -> np.ndarray:
    """The safety distance's factor per :class:`SocialState` under ``zone`` (see :attr:`RewardConfig.safety_zone`).

    ``"paper"``: the authors' :data:`~hybridnav.sim.pedestrians.STATE_FACTOR`. ``"yield"``: walking's 1.1 times
    ``2 - yield``, the yield being the state's share of the robot force in the ``aware`` crowd
    (:class:`~hybridnav.sim.awareness.AwarenessConfig`): walking 1.1, group walking 1.65, talking 1.76, running
    1.87, talking while walking 1.98; the VIP's states keep the authors' factors.
    """
    if zone == "paper":
        return STATE_FACTOR.copy()
    factors = STATE_FACTOR[SocialState.WALKING] * (2.0 - np.asarray(AwarenessConfig().state_yield))
    vip = np.arange(len(SocialState)) >= SocialState.REQUESTING_GUIDE
    return np.where(vip, STATE_FACTOR, factors)


_WAIT_FLAGS = (int(TaskFlag.REQUESTING_FOLLOWER), int(TaskFlag.GUIDE_TO_GOAL))
_NAVIGATION, _REQUESTING_GUIDE, _FOLLOWING_GUIDE = (
    int(TaskFlag.NAVIGATION),
    int(TaskFlag.REQUESTING_GUIDE),
    int(TaskFlag.FOLLOWING_GUIDE),
)
_WAIT_EPS = 1e-9  # [m] a subgoal this close to the robot is the task's "wait"


@checked_init
@dataclass(frozen=True)
class RewardConfig:
    """Constants of the reward (defaults: the paper's; the authors' code values in the docs)."""

    goal: float = setting(2.0, check=number(ge=0), doc="reward when the episode ends in success (paper r_s = 2)")
    collision: float = setting(
        -4.0, check=number(le=0), doc="reward when the episode ends in a collision (paper r_c = -4)"
    )
    lost: float = setting(
        0.0, check=number(le=0), doc="reward when the episode ends with the VIP lost (beyond the paper; paper: 0)"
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
    safety_zone: str = setting(
        "paper",
        check=one_of(SAFETY_ZONES),
        doc="``d_safe`` = the type's safety radius × a factor of the social state: ``\"paper\"``, the authors' "
        'factors (walking 1.1, talking while walking 0.9); ``"yield"`` (beyond the paper), larger the less the '
        "state gives way to the robot in the aware crowd (walking 1.1, talking while walking 1.98: "
        ":func:`zone_factors`)",
    )
    contact_weight: float = setting(
        0.0,
        check=number(ge=0),
        doc="per person (not the VIP) on a course to touch the robot within ``contact_horizon`` at constant "
        "velocities, ``-weight × (1 - t / horizon)`` in the safety term (beyond the paper; 0: off)",
    )
    contact_horizon: float = setting(
        2.0, unit="s", check=number(gt=0), doc="how far ahead ``contact_weight`` looks for a contact"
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
        doc="> 0: the progress term per metre gained instead of ``progress`` per step, and "
        "``progress_away_per_metre`` per metre lost instead of ``progress_away`` (paper: 0, the per-step terms)",
    )
    progress_away_per_metre: float = setting(
        0.0, unit="1/m", check=number(ge=0), doc="with ``progress_per_metre``: the cost per metre lost"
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
        doc="following flags 3–5: positive progress only while ρ_vip ≥ this (paper: 4); flags 3–4: or ≥ the task's "
        "follow distance where that is smaller (``TaskConfig.follow_distance``, a recorded VIP's 1.5 m)",
    )
    smooth_w: float = setting(
        0.05, check=number(ge=0), doc="weight of the turn-rate change, per ``w_max`` of change (paper: 0)"
    )
    smooth_v: float = setting(
        0.05, check=number(ge=0), doc="weight of the speed change, per ``v_max`` of change (paper: 0)"
    )
    smooth_flip: float = setting(
        0.0, check=number(ge=0), doc="cost of a step whose turn rate changed sides, left to right or back (paper: 0)"
    )


_OUTCOME_CODES = {"success": 1, "collision": 2, "vip_lost": 3}  # the outcomes the reward reads, as the kernels' codes
# Indices of the constants in Reward.params (the order of _params); the per-state zone factors from _ZONE on.
(_GOAL, _COLLISION, _TOO_CLOSE, _TOO_CLOSE_FACTOR, _SW, _SW_M, _SW_V, _SW_ROBOTS, _PROGRESS, _STILL, _AWAY, _TOL,
 _WAIT, _GUIDE_MIN, _LEAD_MAX, _FOLLOW_MIN, _SMOOTH_W, _SMOOTH_V, _PER_METRE, _AWAY_PER_METRE,
 _FLIP, _CONTACT_W, _CONTACT_H, _LOST, _ZONE) = range(25)  # fmt: skip


def _params(c: RewardConfig) -> np.ndarray:
    return np.array(
        [
            c.goal,
            c.collision,
            c.too_close,
            c.too_close_factor,
            c.safety_weight,
            c.safety_weight_per_metre,
            c.safety_speed_weight,
            float(c.safety_includes_robots),
            c.progress,
            c.progress_still,
            c.progress_away,
            c.progress_tolerance,
            c.wait_progress,
            c.guide_approach_min,
            c.guide_lead_max,
            c.follow_min,
            c.smooth_w,
            c.smooth_v,
            c.progress_per_metre,
            c.progress_away_per_metre,
            c.smooth_flip,
            c.contact_weight,
            c.contact_horizon,
            c.lost,
            *zone_factors(c.safety_zone),
        ]
    )


def follow_distance(task: TaskConfig) -> float:
    """[m] the distance within which ``task`` tells a follower to wait, where it sets one of its own
    (``TaskConfig.follow_distance``); ``inf`` otherwise (the reward's ``follow_min`` holds)."""
    return math.inf if task.follow_distance is None else float(task.follow_distance)


def outcome_code(outcome: str | None) -> int:
    """The code of an episode's outcome that the reward kernels take (0: running, or no reward of its own)."""
    return _OUTCOME_CODES.get(outcome, 0) if outcome is not None else 0


@njit(cache=True)
def _contacts(x, y, theta, v, robot_radius, pos, vel, radius, kind, vip, horizon) -> float:
    """Σ (1 − t / horizon) over the people (the VIP aside) whose disc touches the robot's at a time ``t`` <
    ``horizon`` at constant velocities (``t`` = 0 while they touch)."""
    vx, vy = v * math.cos(theta), v * math.sin(theta)
    total = 0.0
    for j in range(pos.shape[0]):
        if j == vip or not _IS_PERSON[kind[j]]:
            continue
        rx, ry = pos[j, 0] - x, pos[j, 1] - y
        ux, uy = vel[j, 0] - vx, vel[j, 1] - vy
        reach = radius[j] + robot_radius
        gap = rx * rx + ry * ry - reach * reach
        if gap <= 0.0:
            t = 0.0
        else:
            a, b = ux * ux + uy * uy, rx * ux + ry * uy  # |r + u t|² = reach²: a t² + 2 b t + gap = 0
            disc = b * b - a * gap
            if b >= 0.0 or disc < 0.0:  # moving apart, or passing clear
                continue
            t = (-b - math.sqrt(disc)) / a
        if t < horizon:
            total += 1.0 - t / horizon
    return total


@njit(cache=True)
def reward_terms(
    terms: np.ndarray,
    c: np.ndarray,
    outcome: int,
    scan: np.ndarray,
    robot: np.ndarray,
    robot_radius: float,
    v_max: float,
    w_max: float,
    prev: np.ndarray,
    prev_command: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    kind: np.ndarray,
    state: np.ndarray,
    subgoal: np.ndarray,
    flag: int,
    vip: int,
    follow_distance: float,
    steps: int,
    max_steps: int,
) -> float:
    """One step's reward: writes the terms (:data:`TERMS` order) into ``terms`` and returns their sum.

    ``c``: :attr:`Reward.params`; ``robot``: ``(x, y, theta, v, w)``;
    ``prev``/``prev_command``: the robot's position and command at the last
    call, updated here; ``pos``/``vel``/``radius``/``kind``/``state``: the pedestrians; ``vip``:
    the VIP's row (-1: none); ``follow_distance``: the task's (:func:`follow_distance`); ``outcome``:
    :func:`outcome_code`.
    """
    x, y, v, w = robot[0], robot[1], robot[3], robot[4]
    terms[0] = c[_GOAL] if outcome == 1 else c[_LOST] if outcome == 3 else 0.0
    terms[1] = c[_COLLISION] if outcome == 2 else 0.0
    closest = np.inf
    for k in range(scan.shape[0]):
        closest = min(closest, scan[k])
    terms[2] = c[_TOO_CLOSE] if scan.shape[0] and closest < c[_TOO_CLOSE_FACTOR] * robot_radius else 0.0
    # safety: -sum (w + w_m d_safe) e^(1 - d/d_safe) + w_v |v| over the agents whose centre is within d_safe
    total, count = 0.0, 0
    for j in range(pos.shape[0]):
        d = math.hypot(pos[j, 0] - x, pos[j, 1] - y)
        d_safe = SAFETY_RADIUS[kind[j]] * c[_ZONE + state[j]]
        if d < d_safe and (c[_SW_ROBOTS] != 0.0 or _IS_PERSON[kind[j]]):
            total += (c[_SW] + c[_SW_M] * d_safe) * math.exp(1.0 - d / d_safe)
            count += 1
    terms[3] = -(total + c[_SW_V] * abs(v) * count) if count else 0.0
    if c[_CONTACT_W] > 0.0:
        contacts = _contacts(x, y, robot[2], v, robot_radius, pos, vel, radius, kind, vip, c[_CONTACT_H])
        terms[3] -= c[_CONTACT_W] * contacts
    # progress towards the current subgoal, under the task's condition
    gx, gy = subgoal[0], subgoal[1]
    now = math.hypot(x - gx, y - gy)
    if (flag == _WAIT_FLAGS[0] or flag == _WAIT_FLAGS[1]) and now <= _WAIT_EPS:
        terms[4] = c[_WAIT]
    else:
        change = math.hypot(prev[0] - gx, prev[1] - gy) - now  # > 0: closer to the same subgoal
        if flag == _NAVIGATION:
            condition = True
        else:
            rho = math.hypot(pos[vip, 0] - x, pos[vip, 1] - y)
            if flag == _REQUESTING_GUIDE:
                condition = rho >= c[_GUIDE_MIN]
            elif flag == _FOLLOWING_GUIDE:
                condition = rho <= c[_LEAD_MAX]
            elif flag == _WAIT_FLAGS[0] or flag == _WAIT_FLAGS[1]:
                condition = rho >= min(c[_FOLLOW_MIN], follow_distance)
            else:
                condition = rho >= c[_FOLLOW_MIN]
        gained = change > c[_TOL] and condition
        if abs(change) <= c[_TOL]:
            terms[4] = c[_STILL]
        elif c[_PER_METRE] > 0.0:
            terms[4] = c[_PER_METRE] * abs(change) if gained else -c[_AWAY_PER_METRE] * abs(change)
        elif gained:
            terms[4] = c[_PROGRESS] * math.exp(1.0 - steps / max_steps)
        else:
            terms[4] = c[_AWAY]
    terms[5] = -(c[_SMOOTH_W] * abs(w - prev_command[1]) / w_max + c[_SMOOTH_V] * abs(v - prev_command[0]) / v_max)
    if w * prev_command[1] < 0.0:
        terms[5] -= c[_FLIP]
    prev[0], prev[1] = x, y
    prev_command[0], prev_command[1] = v, w
    return 0.0 + terms[0] + terms[1] + terms[2] + terms[3] + terms[4] + terms[5]


@njit(cache=True)
def reward_batch(
    rewards: np.ndarray,
    terms: np.ndarray,
    c: np.ndarray,
    outcome: np.ndarray,
    scans: np.ndarray,
    robot: np.ndarray,
    robot_radius: np.ndarray,
    v_max: np.ndarray,
    w_max: np.ndarray,
    prev: np.ndarray,
    prev_command: np.ndarray,
    n_peds: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    kind: np.ndarray,
    state: np.ndarray,
    subgoal: np.ndarray,
    flag: np.ndarray,
    vip: np.ndarray,
    follow_distance: np.ndarray,
    steps: np.ndarray,
    max_steps: np.ndarray,
) -> None:
    """:func:`reward_terms` of ``B`` episodes at once (row ``b`` of each stacked, padded array is episode ``b``)."""
    for b in range(rewards.shape[0]):
        n = n_peds[b]
        rewards[b] = reward_terms(
            terms[b],
            c,
            outcome[b],
            scans[b],
            robot[b],
            robot_radius[b],
            v_max[b],
            w_max[b],
            prev[b],
            prev_command[b],
            pos[b, :n],
            vel[b, :n],
            radius[b, :n],
            kind[b, :n],
            state[b, :n],
            subgoal[b],
            flag[b],
            vip[b],
            follow_distance[b],
            steps[b],
            max_steps[b],
        )


class Reward:
    """The dense reward of one episode; call :meth:`reset` at its start and the reward after every step.

    ``reward(episode) -> (total, terms)``: ``terms`` maps each name of
    :data:`TERMS` to its value, and ``total == sum(terms.values())``. The
    arithmetic is :func:`reward_terms` (:func:`reward_batch` runs it for many
    episodes at once).
    """

    def __init__(self, config: RewardConfig | None = None):
        self.config = config if config is not None else RewardConfig()
        #: The constants in the order the kernels read them.
        self.params = _params(self.config)
        self.initial_distance: float | None = None  # [m] robot → subgoal at reset
        self._prev = np.zeros(2)  # robot position at the previous call
        self._prev_command = np.zeros(2)  # (v, w) applied before the last step
        self._started = False
        self._terms = np.zeros(len(TERMS))

    def configure(self, config: RewardConfig) -> None:
        """Use ``config`` from the next step on (the same :attr:`params` array, rewritten: batches keep reading it)."""
        self.config = config
        self.params[:] = _params(config)

    def reset(self, episode: Episode) -> None:
        """Start an episode: remember the robot's position and its distance to the current subgoal."""
        r = episode.world.robot
        self._prev[:] = r.x, r.y
        self._prev_command[:] = r.v, r.w
        self._started = True
        self.initial_distance = math.hypot(r.x - episode.subgoal[0], r.y - episode.subgoal[1])

    def __call__(self, episode: Episode, subgoal: np.ndarray | None = None) -> tuple[float, dict[str, float]]:
        """The reward of the step just taken; progress is towards ``subgoal`` (default: the task's)."""
        if not self._started:
            raise RuntimeError("Reward called before reset(episode)")
        world, task = episode.world, episode.task
        robot, peds = world.robot, world.peds
        total = reward_terms(
            self._terms,
            self.params,
            outcome_code(episode.outcome),
            world.scan(),
            np.array([robot.x, robot.y, robot.theta, robot.v, robot.w]),
            robot.config.radius,
            robot.config.v_max,
            robot.config.w_max,
            self._prev,
            self._prev_command,
            peds.pos,
            peds.vel,
            peds.radius,
            peds.kind,
            peds.state,
            np.asarray(episode.subgoal if subgoal is None else subgoal, dtype=float),
            int(episode.flag),
            -1 if task.vip is None else task.vip,
            follow_distance(task.config),
            world.steps,
            episode.max_steps,
        )
        return total, dict(zip(TERMS, self._terms.tolist(), strict=True))
