"""Pedestrians: types, social states, and a vectorised social force model.

The motion model is Helbing & Molnár (1995), made body-aware: each
pedestrian relaxes towards its desired velocity (towards its current
waypoint, slowing down on arrival) with relaxation time ``tau``, and is
repelled by other pedestrians (elliptical potential of the semi-minor axis
``b``, shifted by the sum of the body radii so that ``b - R`` is the
surface gap of two standing bodies), by walls and pillars (exponential in
the surface distance) and by the robot (a pedestrian-like body with a
stronger factor, as pedsim's robot force). Group members are pulled towards
their group's centroid (pedsim's group coherence). Interactions are cut off
at ``cutoff`` and found with a uniform cell grid, so a step costs O(N).

After integration every pedestrian is projected out of walls and solid
circles; a per-step displacement below the body radius guarantees that no
centre ever crosses a wall, so the projection always pushes back to the
side it came from; where the passes do not settle (an acute corner) the
pedestrian stays where it was: pedestrians never end a step inside a wall or
obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import IntEnum

import numpy as np
from numba import njit

from hybridnav.settings import checked_init, integer, number, setting
from hybridnav.sim.geometry import segment_clear, segment_closest_point

__all__ = [
    "BODY_RADIUS",
    "MOVING_STATES",
    "SAFETY_RADIUS",
    "STANDING_STATES",
    "STATE_FACTOR",
    "PedType",
    "Pedestrians",
    "SocialForceConfig",
    "SocialState",
    "social_force_step",
]


class PedType(IntEnum):
    """Kinds of dynamic agents (the authors' pedsim types)."""

    ADULT = 0
    CHILD = 1
    ELDER = 2
    FORKLIFT = 3
    SERVICEROBOT = 4
    RANDOMROBOT = 5


# Indexed by PedType (authors' code).
BODY_RADIUS = np.array([0.32, 0.25, 0.30, 0.70, 0.60, 0.40])  # [m]
SAFETY_RADIUS = np.array([1.0, 1.2, 1.5, 1.8, 1.6, 1.8])  # [m]


class SocialState(IntEnum):
    """Social states (the authors' pedsim states; the last five are the VIP's)."""

    WALKING = 0
    GROUP_WALKING = 1
    TALKING = 2
    RUNNING = 3
    WAITING = 4
    DRIVING = 5
    LISTENING = 6
    TELLING_STORY = 7
    GROUP_TALKING = 8
    TALKING_AND_WALKING = 9
    REQUESTING_GUIDE = 10
    FOLLOWING_GUIDE = 11
    REQUESTING_FOLLOWER = 12
    GUIDE_TO_GOAL = 13
    CLEARING_GOAL = 14


# Safety-distance factor per SocialState (authors' code). Group walking and
# waiting have no value there: they take walking's and talking's.
STATE_FACTOR = np.array([1.1, 1.1, 0.6, 1.4, 0.6, 1.4, 0.8, 0.8, 0.8, 0.9, 0.5, 2.0, 2.0, 2.0, 2.0])

STANDING_STATES = frozenset(
    {
        SocialState.TALKING,
        SocialState.WAITING,
        SocialState.LISTENING,
        SocialState.TELLING_STORY,
        SocialState.GROUP_TALKING,
        SocialState.REQUESTING_GUIDE,
        SocialState.REQUESTING_FOLLOWER,
    }
)
"""States in which a pedestrian holds its spot (its waypoint is where it stands)."""

MOVING_STATES = frozenset(SocialState) - STANDING_STATES


@checked_init
@dataclass(frozen=True)
class SocialForceConfig:
    """Social force parameters (accelerations are per unit mass).

    Pedestrian terms follow Helbing & Molnár 1995 (V0 = 2.1 m²/s², sigma =
    0.3 m, so ``ped_strength = V0 / sigma``; tau = 0.5 s; dt_lookahead = 2 s;
    a 200° field of view with weight 0.5 outside; v_max = 1.3 v0). The wall
    strength is lower than HM's U0/R = 50 m/s² because it acts on the
    *surface* distance and the paper's pedestrians walk at 0.3 m/s, not
    1.34 m/s: with HM's value they cannot pass a 1.6 m door. Its decay
    length is 0.1 m: with 0.2 m the frames of a 1 m door push a walker at
    0.3 m/s back harder than its own drive (0.6 m/s²) and it never passes;
    the ``attentive`` crowd preset, kept to replay results of the model
    before generated indoor maps, uses ``attentive_wall_range`` (0.2 m, the
    old value). The robot factor is pedsim's robot/social force ratio, 16/7.
    """

    tau: float = setting(0.5, unit="s", check=number(gt=0), doc="relaxation time of the desired force")
    ped_strength: float = setting(7.0, unit="m/s²", check=number(ge=0), doc="repulsion at zero surface gap (V0/sigma)")
    ped_range: float = setting(0.3, unit="m", check=number(gt=0), doc="sigma, decay length of pedestrian repulsion")
    dt_lookahead: float = setting(2.0, unit="s", check=number(gt=0), doc="HM's step Δt of the elliptical potential")
    fov_deg: float = setting(200.0, unit="deg", check=number(gt=0), doc="field of view")
    out_of_view_weight: float = setting(0.5, check=number(ge=0, le=1), doc="weight of interactions outside the view")
    wall_strength: float = setting(3.0, unit="m/s²", check=number(ge=0), doc="wall/pillar repulsion at contact")
    wall_range: float = setting(
        0.1,
        unit="m",
        check=number(gt=0),
        doc="decay length of wall repulsion (short enough for a person to pass a 1 m door)",
    )
    attentive_wall_range: float = setting(
        0.2, unit="m", check=number(gt=0), doc="the same under the attentive preset: the model before indoor maps"
    )
    robot_factor: float = setting(
        16.0 / 7.0,
        check=number(ge=0),
        doc="robot repulsion relative to a pedestrian's (one who gives way fully)",
    )
    group_strength: float = setting(1.0, unit="m/s²", check=number(ge=0), doc="pull towards the group centroid")
    group_spacing: float = setting(
        0.5,
        unit="m",
        check=number(gt=0),
        doc="per member beyond the first, slack before the pull acts (walking groups)",
    )
    arrival_radius: float = setting(
        0.5, unit="m", check=number(gt=0), doc="inside it the desired speed falls linearly to zero"
    )
    goal_radius: float = setting(
        0.3,
        unit="m",
        check=number(gt=0),
        doc="a waypoint counts as reached inside it (groups: plus ``group_spacing`` × size)",
    )
    v_max_factor: float = setting(1.3, check=number(ge=1), doc="speed cap relative to the desired speed")
    min_speed_cap: float = setting(
        0.1,
        unit="m/s",
        check=number(gt=0),
        doc="desired speed below which the cap no longer shrinks (pushed bystanders)",
    )
    stuck_time: float = setting(
        5.0, unit="s", check=number(gt=0), doc="a walker slower than 20 % of its speed this long gets a new waypoint"
    )
    cutoff: float = setting(
        3.0, unit="m", check=number(gt=0), doc="centre distance beyond which interactions are ignored"
    )
    projection_iterations: int = setting(3, check=integer(ge=1), doc="wall/obstacle push-out passes per step")
    reflex_time: float = setting(
        0.0,
        unit="s",
        check=number(ge=0),
        doc="a walker with a body on its course within this much walking (someone, or the robot in view) avoids it, "
        "whether or not it noticed the robot (0: no reflex, the paper's crowd; the ``oblivious`` preset has none "
        "for the robot)",
    )
    reflex_strength: float = setting(
        21.0,
        unit="m/s²",
        check=number(ge=0),
        doc="the reflex's push off the robot at zero surface gap, and its sidestep's (in place of the robot force "
        "where the reflex acts)",
    )
    reflex_range: float = setting(
        0.3, unit="m", check=number(gt=0), doc="decay length of the reflex's push (the paper's ``ped_range``)"
    )
    reflex_people_strength: float = setting(
        3.0,
        unit="m/s²",
        check=number(ge=0),
        doc="the same push off another person on the walker's course, and its sidestep's (0: the reflex is for "
        "the robot alone); people pass each other closer than they pass a robot",
    )


@dataclass(eq=False)
class Pedestrians:
    """The crowd's state, one row per pedestrian (all arrays share length N).

    Attributes:
        pos: ``(N, 2)`` positions [m].
        vel: ``(N, 2)`` velocities [m/s].
        goal: ``(N, 2)`` current waypoints [m] (standing pedestrians: their spot).
        speed: ``(N,)`` desired speeds [m/s].
        kind: ``(N,)`` :class:`PedType` values.
        state: ``(N,)`` :class:`SocialState` values.
        group: ``(N,)`` group index, ``-1`` for none; groups are numbered 0..G-1.
        timer: ``(N,)`` seconds left in a timed state (``inf``: untimed).
        controlled: ``(N,)`` True for pedestrians steered from outside the
            world (a task's VIP): the world never reassigns their waypoint,
            state or timer.
    """

    pos: np.ndarray
    vel: np.ndarray
    goal: np.ndarray
    speed: np.ndarray
    kind: np.ndarray
    state: np.ndarray
    group: np.ndarray
    timer: np.ndarray
    controlled: np.ndarray

    @classmethod
    def empty(cls) -> Pedestrians:
        return cls.create(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    @classmethod
    def create(
        cls,
        pos: np.ndarray,
        speed: np.ndarray,
        kind: np.ndarray,
        state: np.ndarray,
        goal: np.ndarray | None = None,
        group: np.ndarray | None = None,
        timer: np.ndarray | None = None,
    ) -> Pedestrians:
        """Pedestrians at rest; waypoints default to their positions, no groups, untimed."""
        pos = np.array(pos, dtype=float).reshape(-1, 2)
        n = len(pos)

        def column(value, default, dtype):
            arr = np.full(n, default, dtype=dtype) if value is None else np.array(value, dtype=dtype).reshape(n)
            return arr

        peds = cls(
            pos=pos,
            vel=np.zeros((n, 2)),
            goal=pos.copy() if goal is None else np.array(goal, dtype=float).reshape(n, 2),
            speed=column(speed, 0.0, float),
            kind=column(kind, 0, np.int64),
            state=column(state, 0, np.int64),
            group=column(group, -1, np.int64),
            timer=column(timer, np.inf, float),
            controlled=np.zeros(n, dtype=bool),
        )
        peds.validate()
        return peds

    def copy(self) -> Pedestrians:
        """An independent copy of every array."""
        return Pedestrians(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def __len__(self) -> int:
        return len(self.pos)

    def validate(self) -> None:
        """Check shapes and value ranges; raises ``ValueError`` naming the field."""
        n = len(self.pos)
        for name, shape in (("pos", (n, 2)), ("vel", (n, 2)), ("goal", (n, 2))):
            if getattr(self, name).shape != shape:
                raise ValueError(f"Pedestrians.{name} must have shape {shape}, got {getattr(self, name).shape}")
        for name in ("speed", "kind", "state", "group", "timer", "controlled"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"Pedestrians.{name} must have shape ({n},), got {getattr(self, name).shape}")
        if np.any(self.speed < 0) or not np.all(np.isfinite(self.speed)):
            raise ValueError("Pedestrians.speed must be finite and >= 0 m/s")
        if n and (self.kind.min() < 0 or self.kind.max() >= len(PedType)):
            raise ValueError(f"Pedestrians.kind must be in 0..{len(PedType) - 1} (PedType)")
        if n and (self.state.min() < 0 or self.state.max() >= len(SocialState)):
            raise ValueError(f"Pedestrians.state must be in 0..{len(SocialState) - 1} (SocialState)")
        groups = self.group[self.group >= 0]
        if len(groups) and set(np.unique(groups)) != set(range(groups.max() + 1)):
            raise ValueError("Pedestrians.group indices must be -1 or numbered 0..G-1 without gaps")

    @property
    def radius(self) -> np.ndarray:
        """Body radii [m] by type."""
        return BODY_RADIUS[self.kind]

    @property
    def safety_distance(self) -> np.ndarray:
        """Safety distance [m]: the type's safety radius × the state's factor."""
        return SAFETY_RADIUS[self.kind] * STATE_FACTOR[self.state]

    @property
    def n_groups(self) -> int:
        return int(self.group.max()) + 1 if len(self.group) and self.group.max() >= 0 else 0


@njit(cache=True)
def _pair_force(
    rx: float, ry: float, svx: float, svy: float, gap_shift: float, strength: float, sigma: float
) -> tuple[float, float]:
    """Force on a pedestrian at ``r`` from a body at the origin moving with ``s = v Δt``.

    HM 1995: 2b = sqrt((|r| + |r - s|)² - |s|²), F = strength · exp(-(b - R)/sigma) · ∇b.
    """
    d = np.sqrt(rx * rx + ry * ry)
    if d < 1e-9:
        return 0.0, 0.0
    qx = rx - svx
    qy = ry - svy
    dq = np.sqrt(qx * qx + qy * qy)
    s2 = svx * svx + svy * svy
    sum_d = d + dq
    b2 = sum_d * sum_d - s2
    if b2 < 1e-12 or dq < 1e-9:
        # Degenerate ellipse (the other body moves straight at us faster than
        # the look-ahead covers): fall back to the circular potential.
        b = d
        gx = rx / d
        gy = ry / d
    else:
        b = 0.5 * np.sqrt(b2)
        k = sum_d / (4.0 * b)
        gx = k * (rx / d + qx / dq)
        gy = k * (ry / d + qy / dq)
    mag = strength * np.exp(min((gap_shift - b) / sigma, 5.0))
    return mag * gx, mag * gy


_ROBOT_MARGIN = 0.2  # [m] the reflex gives the robot this much room beyond touching (people: none)
_SOLID_MARGIN = 0.02  # [m] a standing robot in view is solid to walkers with the reflex this far beyond its body


@njit(cache=True)
def _reflex_side(px, py, vx, vy, r, ox, oy, ovx, ovy, other_r, margin, reflex_time):
    """Whether a body at ``o`` moving with ``ov`` is on the course of a walker at ``p`` moving with ``v`` within
    ``reflex_time`` of walking: 0.0 if not, else the side the walker steps to (+1.0: its right, -1.0: its left),
    away from the body.

    On its course, relative to the body: ahead, closer sideways than the two bodies' radii plus ``margin``,
    and the gap between them shorter than what the walker closes in ``reflex_time`` (someone walking ahead at
    the walker's pace is on no course).
    """
    speed = math.sqrt(vx * vx + vy * vy)
    wx, wy = vx - ovx, vy - ovy
    closing = math.sqrt(wx * wx + wy * wy)
    if speed < 0.1 or closing < 0.1:
        return 0.0
    dx = ox - px
    dy = oy - py
    ux, uy = wx / closing, wy / closing
    along = dx * ux + dy * uy
    if along <= 0.0:
        return 0.0
    across = ux * dy - uy * dx  # > 0: the body is on the walker's left
    reach = r + other_r
    if abs(across) > reach + margin or math.sqrt(dx * dx + dy * dy) - reach > reflex_time * closing:
        return 0.0
    return 1.0 if across >= 0.0 else -1.0


@njit(cache=True)
def _in_view(ox, oy, sx, sy, tx, ty, cos_half_fov):
    """Whether the point ``t`` lies in the view of a walker at ``o`` stepping ``s`` (where they really go, walls
    included; no step: whichever way they face)."""
    rx, ry = tx - ox, ty - oy
    step, dist = math.sqrt(sx * sx + sy * sy), math.sqrt(rx * rx + ry * ry)
    return step < 1e-12 or dist < 1e-12 or sx * rx + sy * ry >= cos_half_fov * step * dist


@njit(cache=True)
def _reflex(fx, fy, side, ex, ey):
    """The reflex's sidestep added to its push ``(fx, fy)``: as hard as the push, across the walking direction
    ``e``, to ``side`` (+1: right)."""
    push = math.sqrt(fx * fx + fy * fy)
    return fx + side * push * ey, fy - side * push * ex


@njit(cache=True)
def social_force_step(crowd, params, group, robot, segments, circles):
    """Advance the crowd by ``params.dt`` in place; sets ``crowd.arrived[i]`` for waypoints reached.

    ``crowd`` (:class:`~hybridnav.sim.crowd.Crowd`) and ``params``
    (:class:`~hybridnav.sim.crowd.CrowdParams`) are the world's; ``group``
    ``(N,)`` the group each one keeps together with (-1: none), which may
    differ from ``crowd.group`` (talkers hold their spots); ``robot`` is
    ``(x, y, vx, vy)``. ``crowd.robot_gain`` [-] is each pedestrian's robot
    force relative to a pedestrian's (0: it ignores the robot; see
    :mod:`hybridnav.sim.awareness`); where ``crowd.robot_brake[i]`` is True
    only the braking part of that force acts (its component against the
    desired direction: machines slow down and stop for the robot but hold
    their course); ``crowd.reach`` [m] is the radius within which each
    waypoint counts as reached; ``crowd.extra`` ``(N, 2)`` is added to each
    pedestrian's acceleration (tasks use it for their VIP forces).
    """
    pos, vel, goal, speed, radius = crowd.pos, crowd.vel, crowd.goal, crowd.speed, crowd.radius
    extra_acc, robot_gain, robot_brake, reach, arrived = (
        crowd.extra,
        crowd.robot_gain,
        crowd.robot_brake,
        crowd.reach,
        crowd.arrived,
    )
    dt, tau, arrival_radius, cutoff = params.dt, params.tau, params.arrival_radius, params.cutoff
    ped_strength, ped_range, dt_lookahead = params.ped_strength, params.ped_range, params.dt_lookahead
    cos_half_fov, out_of_view_weight = params.cos_half_fov, params.out_of_view_weight
    wall_strength, wall_range = params.wall_strength, params.wall_range
    group_strength, group_spacing, n_groups = params.group_strength, params.group_spacing, params.n_groups
    v_max_factor, min_speed_cap = params.v_max_factor, params.min_speed_cap
    grid_origin, grid_shape, robot_radius = params.grid_origin, params.grid_shape, params.robot_radius
    scripted = crowd.scripted
    reflex_time, reflex_strength, reflex_range = params.reflex_time, params.reflex_strength, params.reflex_range
    reflex_people = params.reflex_people_strength
    n = pos.shape[0]
    acc = np.zeros((n, 2))
    # --- desired force with arrival slow-down, and field-of-view directions
    ex = np.zeros(n)
    ey = np.zeros(n)
    for i in range(n):
        gx = goal[i, 0] - pos[i, 0]
        gy = goal[i, 1] - pos[i, 1]
        dist = np.sqrt(gx * gx + gy * gy)
        v0 = speed[i]
        if dist > 1e-9:
            ex[i] = gx / dist
            ey[i] = gy / dist
            v0 = v0 * min(1.0, dist / arrival_radius)
        acc[i, 0] = (v0 * ex[i] - vel[i, 0]) / tau + extra_acc[i, 0]
        acc[i, 1] = (v0 * ey[i] - vel[i, 1]) / tau + extra_acc[i, 1]

    # --- neighbour grid (counting sort of pedestrians into cells)
    nx = grid_shape[0]
    ny = grid_shape[1]
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = int((pos[i, 0] - grid_origin[0]) / cutoff)
        cy = int((pos[i, 1] - grid_origin[1]) / cutoff)
        cx = min(nx - 1, max(0, cx))
        cy = min(ny - 1, max(0, cy))
        cell[i] = cx * ny + cy
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1

    cutoff2 = cutoff * cutoff
    for i in range(n):
        if scripted[i]:
            continue  # moved from outside (a replayed track): no force acts on it
        ci = cell[i] // ny
        cj = cell[i] % ny
        for ii in range(max(0, ci - 1), min(nx, ci + 2)):
            for jj in range(max(0, cj - 1), min(ny, cj + 2)):
                c = ii * ny + jj
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j == i:
                        continue
                    rx = pos[i, 0] - pos[j, 0]
                    ry = pos[i, 1] - pos[j, 1]
                    if rx * rx + ry * ry > cutoff2:
                        continue
                    side = 0.0
                    if reflex_time > 0.0 and reflex_people > 0.0:
                        side = _reflex_side(
                            pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1], radius[i],
                            pos[j, 0], pos[j, 1], vel[j, 0], vel[j, 1], radius[j], 0.0, reflex_time,
                        )  # fmt: skip
                    strength, decay = (ped_strength, ped_range) if side == 0.0 else (reflex_people, reflex_range)
                    fx, fy = _pair_force(
                        rx,
                        ry,
                        vel[j, 0] * dt_lookahead,
                        vel[j, 1] * dt_lookahead,
                        radius[i] + radius[j],
                        strength,
                        decay,
                    )
                    if side != 0.0:
                        fx, fy = _reflex(fx, fy, side, ex[i], ey[i])
                    # Outside the field of view (other body behind us) counts less.
                    elif -(rx * ex[i] + ry * ey[i]) < cos_half_fov * np.sqrt(rx * rx + ry * ry):
                        fx *= out_of_view_weight
                        fy *= out_of_view_weight
                    acc[i, 0] += fx
                    acc[i, 1] += fy
        # --- the robot
        strength, decay = ped_strength * robot_gain[i], ped_range
        side = 0.0
        if reflex_time > 0.0 and params.robot_reflex:
            side = _reflex_side(
                pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1], radius[i],
                robot[0], robot[1], robot[2], robot[3], robot_radius, _ROBOT_MARGIN, reflex_time,
            )  # fmt: skip
            if side != 0.0 and segment_clear(pos[i, 0], pos[i, 1], robot[0], robot[1], 0.0, segments, circles):
                strength, decay = reflex_strength, reflex_range
            else:
                side = 0.0
        if strength > 0.0:
            rx = pos[i, 0] - robot[0]
            ry = pos[i, 1] - robot[1]
            if rx * rx + ry * ry <= cutoff2:
                fx, fy = _pair_force(
                    rx,
                    ry,
                    robot[2] * dt_lookahead,
                    robot[3] * dt_lookahead,
                    radius[i] + robot_radius,
                    strength,
                    decay,
                )
                if robot_brake[i]:
                    along = min(0.0, fx * ex[i] + fy * ey[i])
                    fx = along * ex[i]
                    fy = along * ey[i]
                elif side != 0.0:
                    fx, fy = _reflex(fx, fy, side, ex[i], ey[i])
                acc[i, 0] += fx
                acc[i, 1] += fy
        # --- walls and pillars: exponential in the surface distance
        for m in range(segments.shape[0]):
            qx, qy = segment_closest_point(
                pos[i, 0], pos[i, 1], segments[m, 0], segments[m, 1], segments[m, 2], segments[m, 3]
            )
            dx = pos[i, 0] - qx
            dy = pos[i, 1] - qy
            d = np.sqrt(dx * dx + dy * dy)
            if d > cutoff or d < 1e-9:
                continue
            mag = wall_strength * np.exp(min((radius[i] - d) / wall_range, 5.0)) / d
            acc[i, 0] += mag * dx
            acc[i, 1] += mag * dy
        for m in range(circles.shape[0]):
            dx = pos[i, 0] - circles[m, 0]
            dy = pos[i, 1] - circles[m, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if d - circles[m, 2] > cutoff or d < 1e-9:
                continue
            mag = wall_strength * np.exp(min((radius[i] + circles[m, 2] - d) / wall_range, 5.0)) / d
            acc[i, 0] += mag * dx
            acc[i, 1] += mag * dy

    # --- group coherence
    if n_groups > 0:
        cen = np.zeros((n_groups, 2))
        cnt = np.zeros(n_groups)
        for i in range(n):
            g = group[i]
            if g >= 0:
                cen[g, 0] += pos[i, 0]
                cen[g, 1] += pos[i, 1]
                cnt[g] += 1.0
        for i in range(n):
            g = group[i]
            if g < 0 or cnt[g] < 2.0:
                continue
            dx = cen[g, 0] / cnt[g] - pos[i, 0]
            dy = cen[g, 1] / cnt[g] - pos[i, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if d > group_spacing * (cnt[g] - 1.0):
                acc[i, 0] += group_strength * dx / d
                acc[i, 1] += group_strength * dy / d

    # --- integrate (semi-implicit Euler), cap speed and per-step displacement
    # With the reflex, a standing robot in view of a walker's step is solid to them, as walls are: no one steps into
    # a standing body they can see (the reflex's push and sidestep come first; this is its last resort).
    robot_stands = reflex_time > 0.0 and params.robot_reflex and robot[2] * robot[2] + robot[3] * robot[3] < 0.0025
    for i in range(n):
        if scripted[i]:
            continue
        vx = vel[i, 0] + acc[i, 0] * dt
        vy = vel[i, 1] + acc[i, 1] * dt
        sp = np.sqrt(vx * vx + vy * vy)
        # Speed cap: v_max_factor × desired speed, and a displacement below
        # 0.9 body radius per step (which keeps centres from crossing walls).
        cap = min(v_max_factor * max(speed[i], min_speed_cap), 0.9 * radius[i] / dt)
        if sp > cap:
            vx *= cap / sp
            vy *= cap / sp
        ox = pos[i, 0]
        oy = pos[i, 1]
        px = ox + vx * dt
        py = oy + vy * dt
        # --- project out of walls and solid circles
        settled = False
        for _ in range(params.projection_iterations + 1):
            moved = False
            for m in range(segments.shape[0]):
                qx, qy = segment_closest_point(px, py, segments[m, 0], segments[m, 1], segments[m, 2], segments[m, 3])
                dx = px - qx
                dy = py - qy
                d = np.sqrt(dx * dx + dy * dy)
                # 1e-12 m slack: a body just placed at contact distance counts as out.
                if d < radius[i] - 1e-12:
                    if d < 1e-12:
                        # Exactly on the wall: go back to where we came from.
                        px, py = ox, oy
                    else:
                        px = qx + dx / d * radius[i]
                        py = qy + dy / d * radius[i]
                    moved = True
            for m in range(circles.shape[0]):
                dx = px - circles[m, 0]
                dy = py - circles[m, 1]
                d = np.sqrt(dx * dx + dy * dy)
                rr = radius[i] + circles[m, 2]
                if d < rr - 1e-12 and d > 1e-12:
                    px = circles[m, 0] + dx / d * rr
                    py = circles[m, 1] + dy / d * rr
                    moved = True
            if robot_stands:
                dx = px - robot[0]
                dy = py - robot[1]
                d = np.sqrt(dx * dx + dy * dy)
                rr = radius[i] + robot_radius + _SOLID_MARGIN
                touching = d < rr - 1e-12 and d > 1e-12
                if touching and _in_view(ox, oy, px - ox, py - oy, robot[0], robot[1], cos_half_fov):
                    px = robot[0] + dx / d * rr
                    py = robot[1] + dy / d * rr
                    moved = True
            if not moved:
                settled = True
                break
        if not settled:
            # The passes push back and forth (an acute corner, a pillar by a
            # wall) without clearing every obstacle: stay at the last free spot.
            px, py = ox, oy
        if px != ox + vx * dt or py != oy + vy * dt:
            vx = (px - ox) / dt
            vy = (py - oy) / dt
        pos[i, 0] = px
        pos[i, 1] = py
        vel[i, 0] = vx
        vel[i, 1] = vy
        gx = goal[i, 0] - px
        gy = goal[i, 1] - py
        arrived[i] = gx * gx + gy * gy < reach[i] * reach[i]
