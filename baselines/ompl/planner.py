"""Following an OMPL path: the ``ompl`` planner (:class:`OMPLPlanner`) and the ``ompl+<local>`` hybrid.

:class:`OMPLGlobalPlanner` hands the next waypoint of its path to any local planner (see :mod:`baselines.ompl`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from baselines.ompl.paths import OMPLPathPlanner, path_length
from baselines.ompl.settings import (
    GlobalPlannerSettings,
    OMPLPlannerSettings,
    build_settings,
)
from hybridnav.interface import Command, EpisodeInfo, Observation, Planner
from hybridnav.settings import instance, validate
from hybridnav.sim.clearance import ClearanceGrid
from hybridnav.sim.robot import RobotConfig, wrap_angle

__all__ = ["OMPLGlobalPlanner", "OMPLPlanner"]


class _Polyline:
    """A path ``(K, 2)`` with arc lengths: closest points and points at a distance along it."""

    def __init__(self, points: np.ndarray):
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        seg = np.diff(self.points, axis=0)
        self._seg = seg
        self._len2 = np.einsum("ij,ij->i", seg, seg)
        self.s = np.concatenate([[0.0], np.cumsum(np.sqrt(self._len2))])  # [m] arc length at each vertex
        self.length = float(self.s[-1])

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]

    def project(self, p: np.ndarray, s_lo: float = 0.0, s_hi: float = math.inf) -> tuple[float, float]:
        """Arc length and distance [m] of the point of the path nearest to ``p`` with arc length in [s_lo, s_hi]."""
        if len(self._seg) == 0:
            return 0.0, float(np.hypot(*(p - self.points[0])))
        u = np.einsum("ij,ij->i", p - self.points[:-1], self._seg) / np.where(self._len2 > 0, self._len2, 1.0)
        u = np.clip(u, 0.0, 1.0)
        s = self.s[:-1] + u * np.sqrt(self._len2)
        s = np.clip(s, s_lo, max(s_lo, s_hi))
        # Points at the clipped arc lengths, and their distances to p.
        q = np.column_stack([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])])
        d = np.hypot(*(q - p).T)
        k = int(np.argmin(d))
        return float(s[k]), float(d[k])

    def at(self, s: np.ndarray | float) -> np.ndarray:
        """Points [m] at arc lengths ``s`` (clamped to the path)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return np.stack([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])], axis=-1)


class _Route:
    """The path a planner follows, its goal and the robot's progress along it."""

    def __init__(self, points: np.ndarray, goal: np.ndarray, time: float):
        self.line = _Polyline(points)
        self.goal = np.asarray(goal, dtype=float).copy()  # [m] the subgoal it was planned for
        self.time = time  # [s] when it was planned
        self.s = 0.0  # [m] the robot's progress

    def update(self, p: np.ndarray) -> float:
        """Advance the progress to the robot at ``p``; returns the robot's distance from the path [m]."""
        self.s, dist = self.line.project(p, self.s - 0.5, self.s + 2.5)
        return dist

    @property
    def remaining(self) -> float:
        """Path length still ahead of the robot [m]."""
        return self.line.length - self.s

    def target(self, grid: ClearanceGrid, mask: np.ndarray, p: np.ndarray, distance: float, skip: float) -> np.ndarray:
        """The farthest path point up to ``distance`` [m] ahead that ``p`` sees along ``mask`` cells.

        The first ``skip`` [m] of the sight line is not checked (the robot may be inside the margin).
        """
        line = self.line
        for ahead in np.linspace(distance, 0.25 * distance, 4):
            q = line.at(self.s + ahead)
            if grid.line_free(mask, p, q, skip=skip):
                return q
        return line.at(self.s + 0.25 * distance)


def _keeps(route: _Route | None, path: np.ndarray, reason: str) -> bool:
    """Whether a periodic replan should keep following ``route`` rather than the new ``path``."""
    return reason == "periodic" and route is not None and path_length(path) >= route.remaining - 0.05


# ---------------------------------------------------------------------------------------------- ompl
def _replan_reason(route, time: float, retry_at: float, pos: np.ndarray, sub: np.ndarray, cfg) -> str | None:
    """Why a route must be planned again now (``None``: keep it); ``route.update`` runs only when reached."""
    if route is None:
        return "first" if time >= retry_at else None
    if np.hypot(*(sub - route.goal)) > cfg.subgoal_tolerance:
        return "subgoal_moved"
    if time - route.time >= cfg.replan_period:
        return "periodic"
    if route.update(pos) > cfg.stray_distance:
        return "strayed"
    return None


class OMPLPlanner:
    """The ``ompl`` baseline: an OMPL path to the subgoal, replanned around pedestrians, followed by pure pursuit.

    Each step: stop if the subgoal is the robot's own position (the task
    says wait); replan when there is no path yet (after ``retry_period``
    once planning failed), when the subgoal moved more than
    ``subgoal_tolerance`` from the path's end, every ``replan_period``, when
    the robot strayed from the path, or when a pedestrian disc (radius +
    robot radius + ``ped_margin``, at its position now and extrapolated up to
    ``prediction_time``) lies on the next ``check_distance`` of the path.
    A new path keeps clear of those discs where that makes it at most
    ``max_detour`` times as long as the path on the static map; otherwise
    the static path is followed and the speed limit waits for the
    pedestrians. A periodic replan keeps the current path unless the new one
    is shorter. Driving: pure pursuit to the farthest visible path point
    within ``waypoint_distance``, turning on the spot beyond ``turn_in_place``, at
    full speed unless a pedestrian is on the path within ``slow_distance``
    (stop within ``stop_distance``). No path → zero command. Speeds and turn
    rates are the robot's (``EpisodeInfo.robot``); where it brakes at a finite
    ``a_max``, the slow-down zone reaches at least ``v_max² / a_max`` beyond
    ``stop_distance`` (slowing down as it demands is a deceleration the robot has).

    :attr:`stats` counts, since the last ``reset``, the plans and why they
    were made, ``no_path`` failures, ``static_fallback`` (pedestrians not
    avoided by the path) and ``stops`` (steps stopped for a pedestrian);
    ``paths.times`` holds the time of every plan [s].

    ``OMPLPlanner(**settings)`` takes the fields of
    :class:`OMPLPlannerSettings` and of :class:`PathSettings` by name, or a
    ready ``settings=OMPLPlannerSettings(...)``.
    """

    def __init__(self, settings: OMPLPlannerSettings | None = None, **overrides: Any):
        self.settings: OMPLPlannerSettings = build_settings("OMPLPlanner", OMPLPlannerSettings, settings, overrides)
        self.paths: OMPLPathPlanner | None = None
        self.stats: dict[str, int] = {}
        self._limits = RobotConfig()
        self._route: _Route | None = None
        self._retry_at = 0.0
        self._last_plan = -math.inf
        self._drive_mask: np.ndarray | None = None

    def reset(self, info: EpisodeInfo) -> None:
        self._limits = info.robot
        self.paths = OMPLPathPlanner(info.map, info.robot.radius, self.settings.path, seed=info.seed)
        # Waypoints need a line of sight with half the margin (the robot itself may sit in the margin).
        self._drive_mask = self.paths.grid.free_mask(info.robot.radius + 0.5 * self.settings.path.margin)
        self.stats = dict.fromkeys(
            ("plans", "no_path", "blocked", "subgoal_moved", "strayed", "periodic", "static_fallback", "stops"), 0
        )
        self._route = None
        self._retry_at = 0.0
        self._last_plan = -math.inf

    def act(self, obs: Observation) -> Command:
        if self.paths is None:
            raise RuntimeError("OMPLPlanner.act called before reset(info)")
        cfg = self.settings
        pos, theta = np.asarray(obs.robot_pose[:2], dtype=float), float(obs.robot_pose[2])
        sub = np.asarray(obs.subgoal, dtype=float)
        if np.hypot(*(sub - pos)) < cfg.wait_tolerance:
            return Command(0.0, 0.0)
        plan_discs, hard_discs = self._discs(obs, pos)
        route = self._route
        reason = _replan_reason(route, obs.time, self._retry_at, pos, sub, cfg)
        if (
            reason is None
            and obs.time - self._last_plan >= cfg.min_replan_interval
            and self._blocked(route, plan_discs)
        ):
            reason = "blocked"
        if reason is not None:
            self._replan(obs.time, pos, sub, plan_discs, reason)
        route = self._route
        if route is None:
            return Command(0.0, 0.0)
        route.update(pos)
        return self._pursue(route, pos, theta, hard_discs)

    # -------------------------------------------------------------------------------- internals
    def _discs(self, obs: Observation, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keep-out discs for the robot centre: for planning (predicted) and for the speed limit (now)."""
        cfg, h = self.settings, obs.humans
        r_robot = obs.robot_radius
        if len(h) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        near = np.hypot(*(h.pos - pos).T) <= cfg.obstacle_range
        p, v, r = h.pos[near], h.vel[near], h.radius[near]
        taus = np.linspace(0.0, cfg.prediction_time, 3) if cfg.prediction_time > 0 else np.zeros(1)
        centres = (p[None, :, :] + taus[:, None, None] * v[None, :, :]).reshape(-1, 2)
        plan = np.column_stack([centres, np.tile(r + r_robot + cfg.ped_margin, len(taus))])
        # The speed limit looks at where pedestrians are and will be in half a second.
        soon = np.vstack([h.pos, h.pos + 0.5 * h.vel])
        hard = np.column_stack([soon, np.tile(h.radius + r_robot + cfg.safety_margin, 2)])
        return plan, hard

    def _blocked(self, route: _Route, discs: np.ndarray) -> bool:
        if len(discs) == 0:
            return False
        ahead = route.line.at(route.s + np.arange(0.1, self.settings.check_distance, 0.1))
        if len(ahead) == 0:
            return False
        d = np.hypot(ahead[:, None, 0] - discs[None, :, 0], ahead[:, None, 1] - discs[None, :, 1])
        return bool(np.any(d < discs[None, :, 2]))

    def _replan(self, t: float, pos: np.ndarray, sub: np.ndarray, discs: np.ndarray, reason: str) -> None:
        assert self.paths is not None
        self.stats["plans"] += 1
        if reason != "first":
            self.stats[reason] += 1
        self._last_plan = t
        path = self.paths.plan(pos, sub)
        if path is not None and len(discs):
            # Around the pedestrians where that is not a long detour; else wait for them on the static path.
            around = self.paths.plan(pos, sub, discs)
            if around is not None and path_length(around) <= self.settings.max_detour * path_length(path):
                path = around
            else:
                self.stats["static_fallback"] += 1
        if path is None:
            self.stats["no_path"] += 1
            self._route = None
            self._retry_at = t + self.settings.retry_period
        elif _keeps(self._route, path, reason):
            assert self._route is not None
            self._route.time = t
        else:
            self._route = _Route(path, sub, t)

    def _pursue(self, route: _Route, pos: np.ndarray, theta: float, discs: np.ndarray) -> Command:
        cfg, lim = self.settings, self._limits
        assert self.paths is not None and self._drive_mask is not None
        target = route.target(self.paths.grid, self._drive_mask, pos, cfg.waypoint_distance, 2.0 * cfg.path.resolution)
        dx, dy = target - pos
        dist = math.hypot(dx, dy)
        if dist < 1e-6:
            return Command(0.0, 0.0)
        alpha = float(wrap_angle(math.atan2(dy, dx) - theta))
        if abs(alpha) > cfg.turn_in_place:
            return Command(0.0, math.copysign(min(lim.w_max, cfg.turn_gain * abs(alpha)), alpha))
        v = lim.v_max * self._speed_factor(route, discs)
        if v <= 0:
            self.stats["stops"] += 1
            return Command(0.0, float(np.clip(cfg.turn_gain * alpha, -lim.w_max, lim.w_max)))
        kappa = 2.0 * math.sin(alpha) / dist  # [1/m] pure pursuit: the arc through the target
        w = v * kappa
        if abs(w) > lim.w_max:
            w = math.copysign(lim.w_max, w)
            v = lim.w_max / abs(kappa)
        return Command(v, w)

    def _speed_factor(self, route: _Route, discs: np.ndarray) -> float:
        """1 on a clear path; down to 0 as a pedestrian on the path ahead gets within stop_distance."""
        cfg, lim = self.settings, self._limits
        if len(discs) == 0:
            return 1.0
        # Following the linear slow-down from v_max takes v_max² / (its length) of deceleration.
        slow = max(cfg.slow_distance, cfg.stop_distance + lim.v_max**2 / lim.a_max)
        steps = np.arange(0.1, slow + 1e-9, 0.05)
        ahead = route.line.at(route.s + steps)
        # Past the path's end the robot has arrived: only the path up to it counts.
        steps = np.minimum(steps, route.line.length - route.s)
        d = np.hypot(ahead[:, None, 0] - discs[None, :, 0], ahead[:, None, 1] - discs[None, :, 1])
        hit = np.any(d < discs[None, :, 2], axis=1)
        if not hit.any():
            return 1.0
        first = float(steps[int(np.argmax(hit))])
        return float(np.clip((first - cfg.stop_distance) / (slow - cfg.stop_distance), 0.0, 1.0))


# ---------------------------------------------------------------------------------------------- ompl+<local>
class OMPLGlobalPlanner:
    """``ompl+<local>``: an OMPL path on the static map whose next waypoint is the local planner's subgoal.

    Each step the local planner gets the observation with ``subgoal``
    replaced by the farthest point of the path within ``waypoint_distance`` that
    the robot sees along free space. The task's subgoal is passed on
    unchanged when the robot is to wait (it is the robot's position), when
    the straight line to it is free with the planning clearance, when the
    rest of the path is within ``waypoint_distance``, or while no path is found
    (counted in :attr:`stats`; retried after ``retry_period``). Replans when
    the task's subgoal moved more than ``subgoal_tolerance``, when the robot
    strayed more than ``stray_distance`` from the path, and every
    ``replan_period``. Pedestrians are the local planner's business.
    :attr:`stats` counts, since the last ``reset``, plans and why, ``no_path``
    failures and ``direct`` steps (subgoal in sight, passed on unchanged).

    ``OMPLGlobalPlanner(local, **settings)`` takes the fields of
    :class:`GlobalPlannerSettings` and of :class:`PathSettings` by name, or a
    ready ``settings=GlobalPlannerSettings(...)``.
    """

    def __init__(self, local: Planner, settings: GlobalPlannerSettings | None = None, **overrides: Any):
        self.local = validate("OMPLGlobalPlanner.local", local, instance(Planner))
        self.settings: GlobalPlannerSettings = build_settings(
            "OMPLGlobalPlanner", GlobalPlannerSettings, settings, overrides
        )
        self.paths: OMPLPathPlanner | None = None
        self.stats: dict[str, int] = {}
        self._route: _Route | None = None
        self._retry_at = 0.0

    def reset(self, info: EpisodeInfo) -> None:
        self.paths = OMPLPathPlanner(info.map, info.robot.radius, self.settings.path, seed=info.seed)
        self.stats = dict.fromkeys(("plans", "no_path", "subgoal_moved", "strayed", "periodic", "direct"), 0)
        self._route = None
        self._retry_at = 0.0
        self.local.reset(info)

    def act(self, obs: Observation) -> Command:
        return self.local.act(self.local_observation(obs))

    def local_observation(self, obs: Observation) -> Observation:
        """The observation handed to the local planner (its ``subgoal`` the next waypoint)."""
        if self.paths is None:
            raise RuntimeError("OMPLGlobalPlanner.act called before reset(info)")
        cfg, grid = self.settings, self.paths.grid
        pos = np.asarray(obs.robot_pose[:2], dtype=float)
        sub = np.asarray(obs.subgoal, dtype=float)
        if np.hypot(*(sub - pos)) < cfg.wait_tolerance:
            return obs
        if grid.line_free(self.paths.mask, pos, sub, skip=cfg.path.margin + grid.resolution):
            self.stats["direct"] += 1
            return obs
        route = self._route
        reason = _replan_reason(route, obs.time, self._retry_at, pos, sub, cfg)
        if reason is not None:
            self.stats["plans"] += 1
            if reason != "first":
                self.stats[reason] += 1
            path = self.paths.plan(pos, sub)
            if path is None:
                self.stats["no_path"] += 1
                self._route = None
                self._retry_at = obs.time + cfg.retry_period
            elif _keeps(route, path, reason):
                assert route is not None
                route.time = obs.time
            else:
                self._route = _Route(path, sub, obs.time)
        route = self._route
        if route is None:
            return obs
        route.update(pos)
        if route.line.length - route.s <= cfg.waypoint_distance and np.hypot(*(route.line.end - sub)) < 1e-9:
            return obs
        waypoint = route.target(grid, self.paths.mask, pos, cfg.waypoint_distance, cfg.path.margin + grid.resolution)
        return dataclasses.replace(obs, subgoal=waypoint)
