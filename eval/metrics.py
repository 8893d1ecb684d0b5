"""Per-episode metrics computed from a recorded trajectory (docs/design.md section 6; every metric: docs/metrics.md).

Every metric is a pure, vectorised function of the trajectory dict that
:func:`hybridnav.run_episode` records (``EpisodeResult.trajectory``; ``T`` =
steps + 1 rows, row 0 the start state, row ``k`` the state after step ``k``;
``command[k]`` is the applied command that led to row ``k``, ``command[0]``
zeros). :func:`episode_metrics` gathers them into one flat ``dict[str, float]``
(the columns of an episode's row in the results store), ``nan`` where a metric
is undefined. :data:`METRICS` names every column with its definition and unit.

Conventions:

* *Agents* are all dynamic agents of the world (``peds``: persons, forklifts,
  robots); *persons* are the human types (adult, child, elder). Safety metrics
  (minimum distance, safety-zone intrusion) count every agent; proxemic zones
  count persons only (Hall's zones are defined for people).
* Share-of-time metrics are shares of the recorded states (all ``T`` rows,
  the start included); each row stands for one step of ``dt`` seconds.
* The *task phase* of a VIP task runs from the first row whose flag is 2
  (guiding: VIP following within reach) or 4 (following: VIP guiding to the
  goal), i.e. the moment the robot first came within ``start_distance`` of
  the requesting VIP, to the last row before the VIP starts clearing the goal
  (flag 5) or the end of the episode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from hybridnav.sim.pedestrians import PedType
from hybridnav.tasks import TaskConfig, TaskFlag

__all__ = [
    "INTIMATE",
    "METRICS",
    "PERSONAL",
    "SOCIAL",
    "VIP_BAND",
    "VIP_REARM",
    "clipped_count",
    "collision_attribution",
    "episode_metrics",
    "frozen_time",
    "jerk",
    "metrics_markdown",
    "min_surface_distance",
    "path_length",
    "proxemic_shares",
    "safety_intrusion_ratio",
    "spl",
    "straight_line_distance",
    "success_from_trajectory",
    "surface_distances",
    "task_phase",
    "time_to_goal",
    "turn_flips",
    "vip_metrics",
]

_CONFIG = TaskConfig()
INTIMATE = 0.45  # [m] intimate zone: surface distance below this
PERSONAL = 1.2  # [m] personal zone: [INTIMATE, PERSONAL)
SOCIAL = 3.6  # [m] social zone: [PERSONAL, SOCIAL); public beyond
FROZEN_V = 0.01  # [m/s] |v| below this counts as standing
FROZEN_W = 0.01  # [rad/s] |w| below this counts as not turning
VIP_BAND: dict[str, tuple[float, float]] = {
    # guiding: the VIP follows (flag 2) only while ρ ≤ start_distance; it holds ≈ keep_distance (3.1 m) by itself.
    "guiding": (0.0, _CONFIG.start_distance),
    # following: the robot is told to wait inside start_distance and the VIP waits beyond it, so a good follower
    # hovers at ρ ≈ 4 m; the task's own tolerance (delivery) is start_distance + deliver_margin.
    "following": (0.0, _CONFIG.start_distance + _CONFIG.deliver_margin),
}
"""[m] robot–VIP centre distance band ``lo ≤ ρ ≤ hi`` in which the VIP task is going as intended."""
VIP_REARM = 0.25  # [m] after a lost event, ρ must come back to ≤ hi − this before another one counts

_BY_TYPE = (PedType.ADULT, PedType.CHILD, PedType.ELDER)  # per-type intrusion columns (the people)
_PERSON = np.array([k in (PedType.ADULT, PedType.CHILD, PedType.ELDER) for k in PedType], dtype=bool)
_PHASE_START_FLAGS = (TaskFlag.FOLLOWING_GUIDE, TaskFlag.GUIDE_TO_GOAL)

STOOD_V = 0.02  # [m/s] a robot slower than this stands
STOOD_TIME = 1.0  # [s] how long it stood, in view, for a collision to count as walked into a standing robot
SEEN_FOV_DEG = 200.0  # [deg] the view an agent sees the robot in (the social force's field of view)

METRICS: dict[str, str] = {
    "success": "1 if the episode ended in success, else 0 [-]",
    "time_to_goal": "episode time from start to success [s]; nan unless success",
    "path_length": "distance the robot travelled, sum of |Δ(x, y)| over steps [m]",
    "straight_line": "straight-line distance from the start to the goal [m]",
    "spl": "success × straight_line / max(path_length, straight_line) [-] (straight line, not geodesic)",
    "min_distance": "minimum surface distance to any agent over all steps, centre distance − agent radius − "
    "robot radius [m]; nan without agents",
    "intrusion_ratio": "share of states in which some agent's centre distance < its safety distance + robot radius [-]",
    **{
        f"intrusion_{kind.name.lower()}": f"intrusion_ratio counting agents of type {kind.name.lower()} only [-]; "
        "nan without one"
        for kind in _BY_TYPE
    },
    "zone_intimate": f"share of states with the nearest person's surface distance < {INTIMATE} m [-]",
    "zone_personal": f"share of states with the nearest person's surface distance in [{INTIMATE}, {PERSONAL}) m [-]",
    "zone_social": f"share of states with the nearest person's surface distance in [{PERSONAL}, {SOCIAL}) m [-]",
    "zone_public": f"share of states with the nearest person's surface distance ≥ {SOCIAL} m or no person [-]",
    "jerk_v": "mean |Δ²v| / dt² of the applied linear speed [m/s³]; nan under 3 commands",
    "jerk_v_rms": "RMS of Δ²v / dt² of the applied linear speed [m/s³]",
    "jerk_w": "mean |Δ²w| / dt² of the applied angular rate [rad/s³]",
    "jerk_w_rms": "RMS of Δ²w / dt² of the applied angular rate [rad/s³]",
    "frozen_time": f"time with |v| < {FROZEN_V} m/s and |w| < {FROZEN_W} rad/s while not at the goal and "
    "not told to wait [s]",
    "clipped": "number of steps whose command the world clipped to the robot's limits [-]",
    "vip_reach_time": "VIP tasks: time from the start to the task start (robot within 4 m of the VIP) [s]",
    "vip_distance_mean": "VIP tasks: mean robot–VIP centre distance over the task phase [m]",
    "vip_distance_std": "VIP tasks: standard deviation of the robot–VIP centre distance over the task phase [m]",
    "vip_band_share": "VIP tasks: share of task-phase states with the robot–VIP distance in the task's band "
    "(guiding: ρ ≤ 4 m, following: ρ ≤ 4.5 m) [-]",
    "vip_lost_events": "VIP tasks: times ρ rose above the band (guiding 4 m, following 4.5 m) during the task phase, "
    f"each after having been back within {VIP_REARM} m inside it [-]",
    "vip_speed_corr": "VIP tasks: Pearson correlation of robot and VIP speed (from positions) over the task phase [-]",
    "task_success": "VIP tasks: 1 if the VIP task succeeded (VIP delivered and robot at goal), else 0 [-]",
    "collision_robot_speed": "collisions: the robot's speed towards what it hit at the last step [m/s]; "
    "nan without a collision",
    "collision_agent_speed": "collisions with an agent: the agent's speed towards the robot at the last step "
    "[m/s]; 0 for walls and obstacles, nan without a collision",
    "collision_by_robot": "collisions: 1 if the robot drove into it (its speed towards the other at least the "
    "other's towards it, and above 0.02 m/s; always for walls and obstacles), 0 if an agent walked into a "
    "robot that (nearly) stood or backed off; nan without a collision",
    "collision_into_standing": "collisions with an agent: 1 if it walked into a robot that had stood still "
    f"(|v| < {STOOD_V} m/s) inside its view ({SEEN_FOV_DEG:g}° about its walking direction) for {STOOD_TIME:g} s "
    "or more, else 0; nan without a collision with an agent",
}
"""Every column :func:`episode_metrics` returns, in order, with its definition and unit."""


def _xy(trajectory: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.asarray(trajectory["robot"], dtype=float)[:, :2]


def path_length(trajectory: Mapping[str, np.ndarray]) -> float:
    """Distance the robot travelled [m]: Σ_k |p_k − p_{k−1}| over its recorded positions."""
    xy = _xy(trajectory)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def straight_line_distance(trajectory: Mapping[str, np.ndarray], start: np.ndarray | None = None) -> float:
    """Straight-line distance [m] from the start position (``start[:2]``, else row 0) to the goal."""
    s = _xy(trajectory)[0] if start is None else np.asarray(start, dtype=float)[:2]
    return float(np.hypot(*(np.asarray(trajectory["goal"], dtype=float)[:2] - s)))


def success_from_trajectory(
    trajectory: Mapping[str, np.ndarray], task: str, goal_radius: float = _CONFIG.goal_radius
) -> bool:
    """Whether the trajectory ends in success (used when the outcome is not given).

    The robot's last position is inside ``goal_radius`` of the goal and, for
    guiding, the last flag is 2 (VIP following within reach); for following,
    the last flag is 5 (VIP delivered; an undelivered VIP ends the episode as
    soon as it clears the goal). A collision in that very last step cannot be
    told apart: pass the outcome to :func:`episode_metrics` where known.
    """
    xy, goal = _xy(trajectory)[-1], np.asarray(trajectory["goal"], dtype=float)[:2]
    at_goal = bool(np.hypot(*(xy - goal)) < goal_radius)
    flag = int(np.asarray(trajectory["flag"])[-1])
    return (
        at_goal
        and {
            "navigation": True,
            "guiding": flag == TaskFlag.FOLLOWING_GUIDE,
            "following": flag == TaskFlag.CLEARING_GOAL,
        }[task]
    )


def time_to_goal(trajectory: Mapping[str, np.ndarray], success: bool) -> float:
    """Time from the first to the last recorded state [s] of a successful episode; ``nan`` otherwise."""
    t = np.asarray(trajectory["t"], dtype=float)
    return float(t[-1] - t[0]) if success else float("nan")


def spl(success: bool, path: float, straight: float) -> float:
    """Success weighted by path length [-]: ``success · L / max(path, L)``.

    ``L`` is the straight-line start→goal distance, a lower bound of the
    shortest collision-free path (not the geodesic through the map, and for
    the VIP tasks not via the VIP), so SPL is optimistic about the optimum
    and ≤ 1. ``success`` itself where both are zero.
    """
    if not success:
        return 0.0
    denominator = max(path, straight)
    return float(straight / denominator) if denominator > 0 else 1.0


def surface_distances(trajectory: Mapping[str, np.ndarray], robot_radius: float) -> np.ndarray:
    """``(T, N)`` surface distances [m]: robot–agent centre distance − agent radius − robot radius (< 0: overlap)."""
    peds = np.asarray(trajectory["peds"], dtype=float)
    centre = np.linalg.norm(peds - _xy(trajectory)[:, None, :], axis=-1)
    return centre - np.asarray(trajectory["ped_radius"], dtype=float)[None, :] - robot_radius


def min_surface_distance(trajectory: Mapping[str, np.ndarray], robot_radius: float) -> float:
    """Minimum surface distance [m] to any agent over all states and agents; ``nan`` without agents."""
    d = surface_distances(trajectory, robot_radius)
    return float(d.min()) if d.size else float("nan")


def safety_intrusion_ratio(
    trajectory: Mapping[str, np.ndarray], robot_radius: float, kinds: tuple[int, ...] | None = None
) -> float:
    """Share of states [-] in which the robot's body is inside some agent's safety zone.

    An agent's safety zone is the disc of radius ``ped_safety`` (its type's
    safety radius × its social state's factor, as recorded each step) around
    its centre; the robot intrudes when the centre distance is below
    ``ped_safety + robot_radius`` (its body overlaps the zone). The reward's
    safety term, by contrast, uses centre distance < ``ped_safety``.
    ``kinds``: count only agents of these :class:`PedType` values (``nan``
    when there is none of them).
    """
    peds = np.asarray(trajectory["peds"], dtype=float)
    safety = np.asarray(trajectory["ped_safety"], dtype=float)
    if kinds is not None:
        keep = np.isin(np.asarray(trajectory["ped_kind"]), kinds)
        if not keep.any():
            return float("nan")
        peds, safety = peds[:, keep], safety[:, keep]
    if peds.shape[1] == 0:
        return 0.0
    centre = np.linalg.norm(peds - _xy(trajectory)[:, None, :], axis=-1)
    inside = centre < safety + robot_radius
    return float(inside.any(axis=1).mean())


def proxemic_shares(trajectory: Mapping[str, np.ndarray], robot_radius: float) -> dict[str, float]:
    """Shares of states [-] by the surface distance to the nearest person (Hall's zones).

    ``intimate`` < 0.45 m ≤ ``personal`` < 1.2 m ≤ ``social`` < 3.6 m ≤
    ``public`` (also when no person is present); the four shares sum to 1.
    Non-human agents (forklifts, robots) are not counted.
    """
    d = surface_distances(trajectory, robot_radius)[:, _PERSON[np.asarray(trajectory["ped_kind"], dtype=int)]]
    nearest = d.min(axis=1) if d.shape[1] else np.full(len(d), np.inf)
    zone = np.searchsorted(np.array([INTIMATE, PERSONAL, SOCIAL]), nearest, side="right")
    counts = np.bincount(zone, minlength=4) / max(len(nearest), 1)
    return dict(zip(("zone_intimate", "zone_personal", "zone_social", "zone_public"), counts.tolist(), strict=True))


def jerk(trajectory: Mapping[str, np.ndarray], dt: float) -> dict[str, float]:
    """Jerk of the applied commands: mean |Δ²x| / dt² and RMS of Δ²x / dt², for ``x`` = v [m/s³] and w [rad/s³].

    Over the applied commands ``command[1:]`` (the world has no acceleration
    limit, so they are the robot's velocities step by step); second
    differences divided by ``dt²``. Row 0, the robot at rest before its first
    command, is left out: the start from rest is common to every planner, and
    a robot driving at constant speed has zero jerk. ``nan`` with fewer than 3
    commands.
    """
    cmd = np.asarray(trajectory["command"], dtype=float)[1:]
    if len(cmd) < 3:
        nan = float("nan")
        return {"jerk_v": nan, "jerk_v_rms": nan, "jerk_w": nan, "jerk_w_rms": nan}
    j = np.diff(cmd, n=2, axis=0) / dt**2
    mean, rms = np.abs(j).mean(axis=0), np.sqrt((j**2).mean(axis=0))
    return {
        "jerk_v": float(mean[0]),
        "jerk_v_rms": float(rms[0]),
        "jerk_w": float(mean[1]),
        "jerk_w_rms": float(rms[1]),
    }


def turn_flips(trajectory: Mapping[str, np.ndarray]) -> float:
    """Share of the applied commands (``command[1:]``, as :func:`jerk`) whose turn rate changes sign from the one
    before, both turning (``|w|`` ≥ :data:`FROZEN_W`): a planner that wavers left and right; ``nan`` under 2."""
    w = np.asarray(trajectory["command"], dtype=float)[1:, 1]
    if len(w) < 2:
        return float("nan")
    turning = np.abs(w) >= FROZEN_W
    flips = turning[1:] & turning[:-1] & (np.sign(w[1:]) != np.sign(w[:-1]))
    return float(flips.mean())


def frozen_time(
    trajectory: Mapping[str, np.ndarray], dt: float, goal_radius: float = _CONFIG.goal_radius, eps: float = 1e-6
) -> float:
    """Time the robot stood still without a reason [s].

    Step ``k`` counts (``dt`` seconds) when its applied command has ``|v| <
    0.01 m/s`` and ``|w| < 0.01 rad/s`` while, in the state it was chosen in
    (row ``k − 1``), the robot was not inside ``goal_radius`` of the goal and
    its subgoal was not "wait" (the subgoal equal to the robot's own position
    within ``eps`` metres, following's flags 3/4 inside 4 m of the VIP).
    """
    cmd = np.asarray(trajectory["command"], dtype=float)[1:]
    xy = _xy(trajectory)[:-1]
    still = (np.abs(cmd[:, 0]) < FROZEN_V) & (np.abs(cmd[:, 1]) < FROZEN_W)
    goal = np.asarray(trajectory["goal"], dtype=float)[:2]
    away = np.hypot(*(xy - goal).T) >= goal_radius
    waiting = np.hypot(*(np.asarray(trajectory["subgoal"], dtype=float)[:-1] - xy).T) <= eps
    return float(np.count_nonzero(still & away & ~waiting) * dt)


def clipped_count(trajectory: Mapping[str, np.ndarray]) -> float:
    """Number of steps whose command the world clipped to the robot's limits [-] (row 0 excluded)."""
    return float(np.count_nonzero(np.asarray(trajectory["clipped"], dtype=bool)[1:]))


def task_phase(trajectory: Mapping[str, np.ndarray]) -> slice | None:
    """Rows of the VIP task phase: from the first flag 2 or 4 to before the first flag 5 (``None``: never began)."""
    flag = np.asarray(trajectory["flag"])
    began = np.flatnonzero(np.isin(flag, _PHASE_START_FLAGS))
    if not len(began):
        return None
    cleared = np.flatnonzero(flag[began[0] :] == TaskFlag.CLEARING_GOAL)
    return slice(int(began[0]), int(began[0] + cleared[0]) if len(cleared) else len(flag))


def _exits(rho: np.ndarray, hi: float, rearm: float) -> int:
    """Times ``rho`` rises above ``hi``, re-armed only by ``rho <= hi - rearm`` (starts armed)."""
    state = np.where(rho > hi, 1, np.where(rho <= hi - rearm, 0, -1))  # 1 out, 0 in, -1 keeps the last state
    state[0] = max(state[0], 0)
    last = np.maximum.accumulate(np.where(state >= 0, np.arange(len(state)), 0))
    held = state[last]
    return int(np.count_nonzero((held[:-1] == 0) & (held[1:] == 1)))


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3:
        return float("nan")
    a, b = a - a.mean(), b - b.mean()
    denominator = np.sqrt((a**2).sum() * (b**2).sum())
    return float((a * b).sum() / denominator) if denominator > 1e-12 else float("nan")


def vip_metrics(trajectory: Mapping[str, np.ndarray], task: str, dt: float) -> dict[str, float]:
    """Robot–VIP metrics over the task phase (:func:`task_phase`); all ``nan`` without a VIP or a task phase.

    ρ is the robot–VIP centre distance [m]; the band ``[lo, hi]`` is
    :data:`VIP_BAND` ``[task]``. A lost event is ρ rising above ``hi`` during
    the task phase (which begins with ρ ≤ 4 m); the next one counts only after
    ρ came back to ``≤ hi − VIP_REARM``, so that hovering at the edge of the
    band is not counted every step. (``EpisodeResult.vip_lost_events``, by
    contrast, counts ρ > 10 m, which ends the episode.) Speeds are
    |Δposition| / dt of robot and VIP at each task-phase row after row 0.
    """
    nan = float("nan")
    out = dict.fromkeys(
        ("vip_reach_time", "vip_distance_mean", "vip_distance_std", "vip_band_share", "vip_lost_events"), nan
    )
    out["vip_speed_corr"] = nan
    phase = task_phase(trajectory) if "vip" in trajectory else None
    if phase is None:
        return out
    xy, vip = _xy(trajectory), np.asarray(trajectory["vip"], dtype=float)
    t = np.asarray(trajectory["t"], dtype=float)
    rho = np.hypot(*(vip - xy).T)[phase]
    lo, hi = VIP_BAND.get(task, (0.0, _CONFIG.start_distance))
    inside = (rho >= lo) & (rho <= hi)
    out["vip_reach_time"] = float(t[phase.start] - t[0])
    out["vip_distance_mean"] = float(rho.mean())
    out["vip_distance_std"] = float(rho.std())
    out["vip_band_share"] = float(inside.mean())
    out["vip_lost_events"] = float(_exits(rho, hi, VIP_REARM))
    rows = np.arange(len(t))[phase]
    rows = rows[rows >= 1]
    robot_speed = np.hypot(*(xy[rows] - xy[rows - 1]).T) / dt
    vip_speed = np.hypot(*(vip[rows] - vip[rows - 1]).T) / dt
    out["vip_speed_corr"] = _pearson(robot_speed, vip_speed)
    return out


def collision_attribution(
    trajectory: Mapping[str, np.ndarray], robot_radius: float, dt: float, outcome: str | None
) -> dict[str, float]:
    """Who moved into whom at a collision: the ``collision_*`` columns of :data:`METRICS`.

    At the last recorded step the robot moves at its applied command along
    its heading; an agent at its position change over the step. Each one's
    speed *towards* the other is the component of its velocity along the
    line of centres (negative parts count as 0). What the robot hit is the
    agent of least surface distance if that distance is below 0, else a wall
    or obstacle.
    """
    nan = float("nan")
    out = {
        "collision_robot_speed": nan,
        "collision_agent_speed": nan,
        "collision_by_robot": nan,
        "collision_into_standing": nan,
    }
    if outcome != "collision":
        return out
    robot = np.asarray(trajectory["robot"], dtype=float)
    v = float(np.asarray(trajectory["command"], dtype=float)[-1, 0])
    heading = np.array([math.cos(robot[-1, 2]), math.sin(robot[-1, 2])])
    gaps = surface_distances(trajectory, robot_radius)[-1]
    if gaps.size and gaps.min() < 0:
        j = int(np.argmin(gaps))
        peds = np.asarray(trajectory["peds"], dtype=float)
        towards = peds[-1, j] - robot[-1, :2]
        towards /= max(float(np.linalg.norm(towards)), 1e-9)
        agent_v = (peds[-1, j] - peds[-2, j]) / dt if len(peds) > 1 else np.zeros(2)
        robot_speed = max(0.0, v * float(heading @ towards))
        agent_speed = max(0.0, -float(agent_v @ towards))
        out["collision_into_standing"] = float(_into_standing(robot, trajectory["command"], peds[:, j], dt))
    else:  # a wall or obstacle: whatever the robot did, it drove into it
        robot_speed, agent_speed = abs(v), 0.0
    by_robot = agent_speed == 0.0 or (robot_speed >= agent_speed and robot_speed > 0.02)
    out.update(collision_robot_speed=robot_speed, collision_agent_speed=agent_speed, collision_by_robot=float(by_robot))
    return out


def _into_standing(robot: np.ndarray, command: np.ndarray, agent: np.ndarray, dt: float) -> bool:
    """Whether ``agent`` ``(T, 2)`` walked into ``robot`` ``(T, 3)`` after it had stood still in the agent's view
    for :data:`STOOD_TIME` (the last steps before the collision)."""
    k = round(STOOD_TIME / dt)
    if len(robot) <= k + 1:
        return False
    stood = np.all(np.abs(np.asarray(command, dtype=float)[-k - 1 :, 0]) < STOOD_V)
    walk = agent[-k:] - agent[-k - 1 : -1]  # the agent's steps over that time
    to_robot = robot[-k - 1 : -1, :2] - agent[-k - 1 : -1]
    moving = np.linalg.norm(walk, axis=1) > 1e-9
    cos = np.einsum("ij,ij->i", walk, to_robot) / np.maximum(
        np.linalg.norm(walk, axis=1) * np.linalg.norm(to_robot, axis=1), 1e-12
    )
    in_view = np.where(moving, cos >= math.cos(math.radians(SEEN_FOV_DEG / 2)), True)
    return bool(stood and in_view.all() and moving.any())


def episode_metrics(
    trajectory: Mapping[str, np.ndarray],
    *,
    task: str,
    dt: float,
    robot_radius: float,
    start: np.ndarray,
    outcome: str | None = None,
    goal_radius: float = _CONFIG.goal_radius,
) -> dict[str, float]:
    """All metrics of one episode, keyed and ordered as :data:`METRICS` (floats, ``nan`` where undefined).

    Args:
        trajectory: ``EpisodeResult.trajectory`` (extra keys are ignored).
        task: ``"navigation"``, ``"guiding"`` or ``"following"``.
        dt: the world's step [s].
        robot_radius: the robot's body radius [m].
        start: the robot's start pose ``(x, y[, θ])`` [m].
        outcome: the episode's outcome where known (success is then exact);
            ``None`` derives success from the trajectory
            (:func:`success_from_trajectory`).
        goal_radius: the task's goal radius [m].
    """
    ok = outcome == "success" if outcome is not None else success_from_trajectory(trajectory, task, goal_radius)
    path = path_length(trajectory)
    straight = straight_line_distance(trajectory, start)
    out: dict[str, float] = {
        "success": float(ok),
        "time_to_goal": time_to_goal(trajectory, ok),
        "path_length": path,
        "straight_line": straight,
        "spl": spl(ok, path, straight),
        "min_distance": min_surface_distance(trajectory, robot_radius),
        "intrusion_ratio": safety_intrusion_ratio(trajectory, robot_radius),
        **{
            f"intrusion_{k.name.lower()}": safety_intrusion_ratio(trajectory, robot_radius, (int(k),)) for k in _BY_TYPE
        },
        **proxemic_shares(trajectory, robot_radius),
        **jerk(trajectory, dt),
        "frozen_time": frozen_time(trajectory, dt, goal_radius),
        "clipped": clipped_count(trajectory),
        **vip_metrics(trajectory, task, dt),
        "task_success": float(ok) if task != "navigation" else float("nan"),
        **collision_attribution(trajectory, robot_radius, dt, outcome),
    }
    return {name: out[name] for name in METRICS}


def metrics_markdown() -> str:
    """``docs/metrics.md``: every metric of :data:`METRICS` with its definition (``python -m eval.metrics``)."""
    lines = [
        "<!-- Generated by `python -m eval.metrics > docs/metrics.md`; do not edit by hand. -->",
        "",
        "# Metrics",
        "",
        "Every episode of a benchmark stores these columns (`eval.metrics.episode_metrics`, from the recorded",
        "trajectory); `report.md` tabulates their means with bootstrap 95 % intervals, and the outcome rates",
        "with Wilson 95 % intervals (`eval.stats`). `nan` marks a metric that is undefined for an episode.",
        "",
        "| metric | definition [unit] |",
        "|---|---|",
        *("| `" + name + "` | " + text.replace("|", "\\|") + " |" for name, text in METRICS.items()),
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(metrics_markdown(), end="")
