"""The lookahead: which of an agent's actions keep the robot out of contact over the next seconds.

Beyond the paper. The trained policies react to the present observation, and most of their collisions were
people walking into a robot that (nearly) stood (``docs/results.md``). The lookahead checks each of the
agent's actions against where people will be:

* **Candidates.** Each action is held for :attr:`Lookahead.hold` seconds, then any action (the same set)
  for the rest of the :attr:`Lookahead.horizon`: ``A × A`` command sequences, rolled out with the robot's
  own kinematics (:func:`~hybridnav.sim.robot.unicycle_step`) every :attr:`Lookahead.dt`. Where the robot's
  accelerations are limited (``RobotConfig.a_max``, ``alpha_max``, given as ``limits``), the rollout starts
  from its present command and each step's command changes towards the sequence's as fast as they allow
  (:func:`~hybridnav.sim.robot.rate_limit`, as the world applies it); without them (the paper's robot) a
  command takes effect at once.
* **People** move on at their present (perceived) velocity; a contact is a gap below
  :attr:`Lookahead.margin` between the bodies.
* **The static world** is the lidar's returns that do not lie on a perceived person (those are predicted
  as people); a contact is a return within ``robot radius + margin`` of the robot's centre.
* An action's **time to contact** is the latest first contact over its continuations (the horizon when
  one of them stays clear throughout).
* **Turned people** (:attr:`Lookahead.turn`, 45° over 2 s by default; 0 turns it off): each person is
  also predicted turned by ``±turn`` at the same speed over the first :attr:`Lookahead.turn_horizon`
  seconds, and actions that stay clear of the turned people as well are preferred: the collisions left
  with the plain check follow changes of course that constant velocity cannot foresee (what the turned
  people gave, held-out: ``docs/results.md``).

:meth:`Lookahead.choose` keeps the policy's most likely action when it stays clear for the whole horizon;
otherwise it takes the most likely action that does, and when none does, the action whose contact comes
latest (the policy's preference among equals). The policy still decides wherever its choice is safe on
these predictions, which is most steps. It checks that action's continuations first and builds the full
tables only where they are not clear (the same decisions, at about 0.15 instead of 0.4 ms:
``benchmarks/lookahead_speed.py``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybridnav.interface import Observation
from hybridnav.settings import checked_init, number, setting
from hybridnav.sim.robot import RobotConfig, rate_limit, unicycle_step

__all__ = ["Lookahead", "first_contacts", "static_points"]

_PERSON_LIDAR_SLACK = 0.15  # [m] a lidar return this close to a perceived person's body is that person


@njit(cache=True)
def first_contacts(
    paths: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    points: np.ndarray,
    robot_radius: float,
    margin: float,
    dt: float,
) -> np.ndarray:
    """The index of the first step of each robot path in contact, or the path's length when none is.

    ``paths`` ``(S, T, 2)`` [m]: robot centres at the times ``dt, 2 dt, ..., T dt`` [s]; ``pos``, ``vel``,
    ``radius`` ``(N, 2)``, ``(N, 2)``, ``(N,)``: the people now [m, m/s, m], moving on at constant
    velocity; ``points`` ``(P, 2)`` [m]: static obstacles. Contact: a body gap below ``margin`` [m] to a
    person, or a point closer than ``robot_radius + margin`` to the robot's centre.
    """
    n_paths, n_steps = paths.shape[0], paths.shape[1]
    out = np.full(n_paths, n_steps, dtype=np.int64)
    reach = robot_radius + margin
    for s in range(n_paths):
        for t in range(n_steps):
            x, y = paths[s, t, 0], paths[s, t, 1]
            time = (t + 1) * dt
            hit = False
            for i in range(pos.shape[0]):
                dx = pos[i, 0] + vel[i, 0] * time - x
                dy = pos[i, 1] + vel[i, 1] * time - y
                if math.hypot(dx, dy) - radius[i] < reach:
                    hit = True
                    break
            if not hit:
                for j in range(points.shape[0]):
                    if math.hypot(points[j, 0] - x, points[j, 1] - y) < reach:
                        hit = True
                        break
            if hit:
                out[s] = t
                break
    return out


@njit(cache=True)
def static_points(
    pose: np.ndarray,
    ranges: np.ndarray,
    angles: np.ndarray,
    range_max: float,
    pos: np.ndarray,
    radius: np.ndarray,
    slack: float,
    reach: float,
) -> np.ndarray:
    """The lidar returns ``(P, 2)`` [m, world frame] that are static: not on a person, within ``reach``.

    A beam returns where its range is below ``range_max``; the return lies on a person (``pos``, ``radius``
    ``(N, 2)``, ``(N,)``) when its gap to that person's body is at most ``slack`` [m], and is in reach when it
    lies closer than ``reach`` [m] to the robot's centre (``pose`` ``(x, y, theta)``).
    """
    out = np.empty((ranges.shape[0], 2))
    k = 0
    for b in range(ranges.shape[0]):
        r = ranges[b]
        if not r < range_max:
            continue
        angle = pose[2] + angles[b]
        x, y = pose[0] + r * math.cos(angle), pose[1] + r * math.sin(angle)
        if not math.hypot(x - pose[0], y - pose[1]) < reach:
            continue
        on_person = False
        for i in range(pos.shape[0]):
            if math.hypot(x - pos[i, 0], y - pos[i, 1]) - radius[i] <= slack:
                on_person = True
                break
        if not on_person:
            out[k, 0], out[k, 1] = x, y
            k += 1
    return out[:k]


@njit(cache=True)
def _placed(local: np.ndarray, rows: np.ndarray, x: float, y: float, c: float, s: float) -> np.ndarray:
    """The rows ``rows`` of paths ``local`` ``(A, A, T, 2)`` rotated by the heading (``c``, ``s``: its cosine and
    sine) and moved to ``(x, y)``."""
    out = np.empty((rows.shape[0], *local.shape[1:]))
    for k in range(rows.shape[0]):
        a = rows[k]
        for b in range(local.shape[1]):
            for t in range(local.shape[2]):
                lx, ly = local[a, b, t, 0], local[a, b, t, 1]
                out[k, b, t, 0] = x + c * lx - s * ly
                out[k, b, t, 1] = y + s * lx + c * ly
    return out


@dataclass(frozen=True, eq=False)
class _Scene:
    """One decision's inputs to the check: the robot's pose and radius, the people it predicts, the static points."""

    pose: np.ndarray  # (3,)
    robot_radius: float  # [m]
    pos: np.ndarray  # (N, 2) [m]
    vel: np.ndarray  # (N, 2) [m/s]
    radius: np.ndarray  # (N,) [m]
    points: np.ndarray  # (P, 2) [m]
    ramp: tuple[float, float, float, float] | None = None  # see _local_paths


@functools.lru_cache(maxsize=64)
def _local_paths(
    actions: tuple[tuple[float, float], ...],
    n_steps: int,
    n_hold: int,
    dt: float,
    ramp: tuple[float, float, float, float] | None = None,
) -> np.ndarray:
    """:meth:`Lookahead.paths` from the pose ``(0, 0, 0)``, rolled out with :func:`unicycle_step` (read-only).

    ``ramp`` ``(v0, w0, dv, dw)``: the robot runs ``(v0, w0)`` now and each step's command changes by at most
    ``(dv, dw)`` towards the sequence's (:func:`rate_limit`); ``None``: the sequence's commands at once.
    """
    a = np.array(actions)
    n = len(a)
    v = np.repeat(a[:, 0], n).reshape(n, n)  # [a, b] = v of a, until the hold is over
    w = np.repeat(a[:, 1], n).reshape(n, n)
    x, y, theta = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    if ramp is not None:
        v_run, w_run = np.full((n, n), ramp[0]), np.full((n, n), ramp[1])  # the commands the robot runs
    out = np.empty((n, n, n_steps, 2))
    for t in range(n_steps):
        if t == n_hold:
            v, w = np.broadcast_to(a[:, 0], (n, n)), np.broadcast_to(a[:, 1], (n, n))
        if ramp is None:
            x, y, theta = unicycle_step(x, y, theta, v, w, dt, sin=np.sin, cos=np.cos)
        else:
            v_run, w_run = rate_limit(v, v_run, ramp[2]), rate_limit(w, w_run, ramp[3])
            x, y, theta = unicycle_step(x, y, theta, v_run, w_run, dt, sin=np.sin, cos=np.cos)
        out[:, :, t, 0], out[:, :, t, 1] = x, y
    out.flags.writeable = False
    return out


@checked_init
@dataclass(frozen=True)
class Lookahead:
    """The constant-velocity contact check over an agent's actions (see the module docstring)."""

    horizon: float = setting(6.0, unit="s", check=number(gt=0), doc="how far ahead contacts are checked")
    hold: float = setting(
        0.6, unit="s", check=number(gt=0), doc="how long the first action is held before any other may follow"
    )
    margin: float = setting(0.05, unit="m", check=number(ge=0), doc="body gap below which a prediction is a contact")
    dt: float = setting(0.1, unit="s", check=number(gt=0), doc="time step of the prediction")
    people: bool = setting(
        True, doc="predict perceived people (off: every lidar return is static, for an agent that sees no people)"
    )
    turn: float = setting(
        45.0,
        unit="deg",
        check=number(ge=0, le=180),
        doc="each person is also predicted turned by ±this at the same speed over :attr:`turn_horizon`; an action "
        "that stays clear of those too is preferred (0: off)",
    )
    turn_horizon: float = setting(2.0, unit="s", check=number(gt=0), doc="how far ahead the turned people are checked")

    def paths(
        self,
        pose: np.ndarray,
        actions: np.ndarray,
        first: np.ndarray | None = None,
        velocity: np.ndarray | None = None,
        limits: RobotConfig | None = None,
    ) -> np.ndarray:
        """Robot centres ``(A, A, T, 2)`` [m] of every first action ``a`` held :attr:`hold`, then ``b``.

        The kinematics do not depend on where the robot is or which way it faces, so the paths are rolled
        out once from the origin (:func:`_local_paths`, cached) and moved onto ``pose`` here. ``first``
        (indices into ``actions``): only those first actions' rows, ``(len(first), A, T, 2)``. ``limits``
        with acceleration limits: the rollout starts at the command ``velocity`` ``(v, w)`` (the robot's
        present one) and changes it as fast as those limits allow.
        """
        return self._paths(pose, actions, first, self._ramp(velocity, limits))

    def _paths(
        self,
        pose: np.ndarray,
        actions: np.ndarray,
        first: np.ndarray | None,
        ramp: tuple[float, float, float, float] | None,
    ) -> np.ndarray:
        """:meth:`paths` with :func:`_local_paths`' ``ramp``."""
        n_hold = min(self._n_steps, max(1, round(self.hold / self.dt)))
        table = tuple(map(tuple, np.asarray(actions, float).tolist()))
        local = _local_paths(table, self._n_steps, n_hold, self.dt, ramp)
        rows = np.arange(len(local)) if first is None else np.asarray(first, dtype=np.int64)
        return _placed(local, rows, float(pose[0]), float(pose[1]), math.cos(pose[2]), math.sin(pose[2]))

    def _ramp(
        self, velocity: np.ndarray | None, limits: RobotConfig | None
    ) -> tuple[float, float, float, float] | None:
        """:func:`_local_paths`' ``ramp`` for a robot of ``limits`` running ``velocity`` (``None``: no limits)."""
        if limits is None or not limits.accelerates:
            return None
        if velocity is None:
            raise ValueError("Lookahead: a robot with acceleration limits needs its present velocity (v, w)")
        v0, w0 = (float(c) for c in velocity)
        return v0, w0, limits.a_max * self.dt, limits.alpha_max * self.dt

    def contact_times(self, obs: Observation, actions: np.ndarray, limits: RobotConfig | None = None) -> np.ndarray:
        """Each action's time to contact [s] (the horizon when a continuation stays clear throughout)."""
        return self.contact_steps(obs, actions, limits=limits).max(axis=1) * self.dt

    def contact_steps(
        self, obs: Observation, actions: np.ndarray, turn: float = 0.0, limits: RobotConfig | None = None
    ) -> np.ndarray:
        """``(A, A)``: the first step in contact of each first action held :attr:`hold`, then each continuation
        (the number of steps of the horizon when the sequence stays clear throughout).

        ``turn`` [deg]: each person is predicted three times, at its velocity and at it turned by ``±turn``; a
        contact with any of them counts. ``limits``: the robot's, whose accelerations the rollout keeps
        (from ``obs.robot_velocity``; :meth:`paths`).
        """
        return self._steps(self._scene(obs, actions, limits), actions, turn, None)

    def _scene(self, obs: Observation, actions: np.ndarray, limits: RobotConfig | None = None) -> _Scene:
        """What the check predicts from ``obs``: the people it sees and the static points in its reach."""
        humans = obs.humans
        people = self.people and len(humans) > 0
        if people:
            pos, vel = np.ascontiguousarray(humans.pos, float), np.ascontiguousarray(humans.vel, float)
            radius = np.ascontiguousarray(humans.radius, float)
        else:
            pos, vel, radius = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
        ramp = self._ramp(obs.robot_velocity, limits)
        speed = float(np.abs(actions[:, 0]).max())
        if ramp is not None:  # it may run faster now than any action
            speed = max(speed, abs(ramp[0]))
        reach = speed * self._n_steps * self.dt + obs.robot_radius + self.margin
        pose = np.asarray(obs.robot_pose, float)
        points = static_points(
            pose,
            np.asarray(obs.lidar_ranges, float),
            np.asarray(obs.lidar_angles, float),
            float(obs.lidar_range_max),
            pos,
            radius,
            _PERSON_LIDAR_SLACK,
            reach,
        )
        return _Scene(pose, float(obs.robot_radius), pos, vel, radius, points, ramp)

    def _steps(self, scene: _Scene, actions: np.ndarray, turn: float, first: np.ndarray | None) -> np.ndarray:
        """:meth:`contact_steps` in ``scene`` (built by this check or one with a longer reach), of the first actions
        ``first`` only (indices into ``actions``; ``None``: all), ``(len(first), A)``."""
        paths = self._paths(scene.pose, actions, first, scene.ramp)
        n, n_next, n_steps, _ = paths.shape
        pos, vel, radius = scene.pos, scene.vel, scene.radius
        if turn and len(pos):
            c, s = math.cos(math.radians(turn)), math.sin(math.radians(turn))
            vx, vy = vel[:, 0], vel[:, 1]
            turned = [np.stack([c * vx - k * s * vy, k * s * vx + c * vy], axis=1) for k in (1, -1)]
            pos, vel, radius = np.tile(pos, (3, 1)), np.concatenate([vel, *turned]), np.tile(radius, 3)
        steps = first_contacts(
            paths.reshape(n * n_next, n_steps, 2),
            pos,
            vel,
            radius,
            scene.points,
            scene.robot_radius,
            self.margin,
            self.dt,
        )
        return steps.reshape(n, n_next)

    def _clear(
        self, scene: _Scene, actions: np.ndarray, first: np.ndarray | None, steps: np.ndarray | None = None
    ) -> np.ndarray:
        """Whether each first action (``first``, default all) has a continuation clear for the whole horizon and,
        with :attr:`turn` and people in view, of the turned people too; ``steps``: those rows' contact steps, if
        known."""
        steps = self._steps(scene, actions, 0.0, first) if steps is None else steps
        clear = steps >= round(self.horizon / self.dt)
        if self.turn and len(scene.pos) and clear.any():
            turned = self._turn_check._steps(scene, actions, self.turn, first)
            clear &= turned >= round(self.turn_horizon / self.dt)
        return clear.any(axis=1)

    @property
    def _n_steps(self) -> int:
        """Prediction steps of the horizon (at least one)."""
        return max(1, round(self.horizon / self.dt))

    @functools.cached_property
    def _turn_check(self) -> Lookahead:
        """This check over :attr:`turn_horizon` instead of :attr:`horizon`: the turned people's (built once)."""
        return dataclasses.replace(self, horizon=self.turn_horizon)

    def choose(
        self, logits: np.ndarray, obs: Observation, actions: np.ndarray, limits: RobotConfig | None = None
    ) -> int:
        """The action to take: the policy's (``logits``, one per row of ``actions``) where it stays clear, else
        the most likely one that does, else the one whose contact comes latest. With :attr:`turn`, the actions
        that also stay clear of the turned people (over :attr:`turn_horizon`) come first, in the same way.
        ``limits``: the robot's, whose accelerations the rollout keeps (:meth:`paths`)."""
        preferred = int(np.argmax(logits))
        scene = self._scene(obs, actions, limits)
        # The policy's action alone first: where it stays clear (most decisions), it is the answer on every level.
        if self._clear(scene, actions, np.array([preferred]))[0]:
            return preferred
        steps = self._steps(scene, actions, 0.0, None)
        ttc = steps.max(axis=1)
        levels = [ttc >= ttc.max()]  # the actions with the latest contact (all that stay clear, if any do)
        if self.turn and len(scene.pos):
            levels.insert(0, self._clear(scene, actions, None, steps))
        for level in levels:
            if level.any():
                return preferred if level[preferred] else int(np.argmax(np.where(level, logits, -np.inf)))
        raise AssertionError("unreachable: the latest contact is some action's")
