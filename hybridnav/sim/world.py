"""The world: a map, a crowd, a robot and its lidar, advanced by :meth:`World.step`.

The world owns one ``numpy.random.Generator`` (for new waypoints, and
jumped-ahead copies of it for lidar noise and for the crowd's awareness
draws); with the same initial state and generator seed it replays bit for
bit, whether or not it is scanned. How the crowd reacts to the robot is its
``crowd_behaviour`` (:mod:`hybridnav.sim.awareness`). Pedestrians whose
destination lies behind a wall walk a route to it
(:mod:`hybridnav.sim.routing`). It knows nothing of tasks, rewards or
planners: tasks steer their VIP with :meth:`World.steer` (its
:attr:`Pedestrians.controlled` flag keeps the world off it) and the
``extra_acc`` argument of :meth:`World.step`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, typeof
from numba.typed import List

from hybridnav.settings import checked_init, config, number, setting, validate
from hybridnav.sim.awareness import CROWD_BEHAVIOUR, Awareness, AwarenessConfig, awareness_tables, notice_robot
from hybridnav.sim.crowd import PEDESTRIAN_FIELDS, Crowd, CrowdParams
from hybridnav.sim.geometry import segment_closest_point
from hybridnav.sim.lidar import LidarConfig, cast_rays
from hybridnav.sim.maps import Map
from hybridnav.sim.pedestrians import (
    STANDING_STATES,
    Pedestrians,
    SocialForceConfig,
    SocialState,
    social_force_step,
)
from hybridnav.sim.places import Destinations
from hybridnav.sim.replay import Replayer
from hybridnav.sim.robot import Robot, RobotConfig
from hybridnav.sim.routing import REPLAN_DISTANCE, clear_views, in_clear_view, router

__all__ = ["Collision", "World", "WorldConfig", "crowd_step", "crowd_step_batch", "kernel_list", "robot_clearance"]

_IS_STANDING = np.isin(np.arange(len(SocialState)), [int(s) for s in STANDING_STATES])  # lookup by state


@checked_init
@dataclass(frozen=True)
class WorldConfig:
    """Everything about the world's physics that is not its initial state."""

    dt: float = setting(0.1, unit="s", check=number(gt=0), doc="step (10 Hz, as the paper and the authors' code)")
    robot: RobotConfig = setting(
        default_factory=RobotConfig, check=config(RobotConfig), doc="the robot's body and limits"
    )
    lidar: LidarConfig = setting(default_factory=LidarConfig, check=config(LidarConfig), doc="the lidar")
    social_force: SocialForceConfig = setting(
        default_factory=SocialForceConfig, check=config(SocialForceConfig), doc="the pedestrians' social force model"
    )
    awareness: AwarenessConfig = setting(
        default_factory=AwarenessConfig, check=config(AwarenessConfig), doc="the ``aware`` crowd's numbers"
    )


@dataclass(frozen=True)
class Collision:
    """What the robot hit: ``kind`` is ``"pedestrian"``, ``"wall"`` or ``"obstacle"`` (a solid circle).

    ``index`` is the pedestrian's row, the wall segment's row or the circle's
    row in the map; ``gap`` [m] is the (negative) surface distance.
    """

    kind: str
    index: int
    gap: float


@njit(cache=True)
def robot_clearance(x, y, r, ped_pos, ped_r, circles, segments):
    """Smallest surface distances [m] from a robot disc to pedestrians and to the static map.

    Returns ``(ped_gap, ped_index, static_gap, static_kind, static_index)``
    with ``static_kind`` 0 for a wall segment, 1 for a solid circle, -1 if
    the map is empty; gaps are ``inf`` where there is nothing.
    """
    ped_gap = np.inf
    ped_index = -1
    for i in range(ped_pos.shape[0]):
        g = math.sqrt((ped_pos[i, 0] - x) ** 2 + (ped_pos[i, 1] - y) ** 2) - ped_r[i] - r
        if g < ped_gap:
            ped_gap = g
            ped_index = i
    static_gap = np.inf
    static_kind = -1
    static_index = -1
    for m in range(segments.shape[0]):
        qx, qy = segment_closest_point(x, y, segments[m, 0], segments[m, 1], segments[m, 2], segments[m, 3])
        g = math.sqrt((qx - x) ** 2 + (qy - y) ** 2) - r
        if g < static_gap:
            static_gap, static_kind, static_index = g, 0, m
    for m in range(circles.shape[0]):
        g = math.sqrt((circles[m, 0] - x) ** 2 + (circles[m, 1] - y) ** 2) - circles[m, 2] - r
        if g < static_gap:
            static_gap, static_kind, static_index = g, 1, m
    return ped_gap, ped_index, static_gap, static_kind, static_index


@njit(cache=True)
def crowd_step(crowd, awareness, params, robot, segments, circles, clearance):
    """The crowd's part of one world's step, in place: awareness, social force, stuck clocks and timers.

    ``crowd``, ``awareness`` and ``params`` are the world's
    (:class:`~hybridnav.sim.crowd.Crowd`, :class:`~hybridnav.sim.awareness.Awareness`,
    :class:`~hybridnav.sim.crowd.CrowdParams`; the awareness is updated where
    ``params.aware``); ``robot`` is ``(x, y, theta, v, w)`` after its move;
    ``segments`` and ``circles`` the static map's. Writes the robot's
    :func:`robot_clearance` into ``clearance`` ``(5,)``. Returns whether any
    pedestrian needs a new waypoint or route step (arrived, routed, stuck, or
    a timed state ended): :meth:`World.end_step` does that.
    """
    pos, vel, radius, state, controlled = crowd.pos, crowd.vel, crowd.radius, crowd.state, crowd.controlled
    n = pos.shape[0]
    x, y, theta, v = robot[0], robot[1], robot[2], robot[3]
    events = False
    if n > 0:
        walking = np.empty(n, dtype=np.bool_)
        walking_group = np.empty(n, dtype=np.int64)  # cohesion is for walking together; talkers hold their spots
        for i in range(n):
            walking[i] = not controlled[i] and not _IS_STANDING[state[i]]
            walking_group[i] = crowd.group[i] if walking[i] else -1
        if params.aware:
            notice_robot(crowd, awareness, params, x, y, segments, circles)
        social_force_step(
            crowd,
            params,
            walking_group,
            np.array([x, y, v * math.cos(theta), v * math.sin(theta)]),
            segments,
            circles,
        )
        speed, stuck, timer, dt = crowd.speed, crowd.stuck, crowd.timer, params.dt
        for i in range(n):
            # A walker slower than 20 % of its speed for stuck_time gives up its waypoint (World.end_step).
            slow = 0.2 * speed[i]
            if vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1] < slow * slow and walking[i]:
                stuck[i] = stuck[i] + dt
            else:
                stuck[i] = 0.0
            # An arrival is an event for a walker (a new waypoint); a routed pedestrian is one on every step
            # (its next corner may have come into view); a VIP standing on its spot arrives on every step
            # and needs nothing.
            if stuck[i] > params.stuck_time or crowd.routed[i] or (crowd.arrived[i] and walking[i]):
                events = True
            if not controlled[i] and math.isfinite(timer[i]):
                timer[i] -= dt
                if timer[i] <= 0.0:
                    events = True
    ped_gap, ped_index, static_gap, static_kind, static_index = robot_clearance(
        x, y, params.robot_radius, pos, radius, circles, segments
    )
    clearance[0], clearance[1], clearance[2] = ped_gap, ped_index, static_gap
    clearance[3], clearance[4] = static_kind, static_index
    return events


@njit(cache=True)
def crowd_step_batch(events, worlds):
    """:func:`crowd_step` of many worlds at once: ``worlds`` is their :func:`kernel_list`, ``events[b]`` gets
    world ``b``'s result.

    Each world's :meth:`World.begin_step` comes before and its :meth:`World.end_step` after.
    """
    for b in range(len(worlds)):
        crowd, awareness, params, robot, segments, circles, clearance = worlds[b]
        events[b] = crowd_step(crowd, awareness, params, robot, segments, circles, clearance)


def kernel_list(worlds: Sequence[World]) -> List:
    """The worlds' :meth:`World.kernel_args` as a numba typed list, what :func:`crowd_step_batch` reads.

    One argument for all worlds: numba unboxes a typed list at once, where it unboxes a tuple's every array
    on every call.
    """
    args = [w.kernel_args() for w in worlds]
    out = List.empty_list(typeof(args[0]))
    for a in args:
        out.append(a)
    return out


class World:
    """State of one episode's world, stepped at ``config.dt``.

    Args:
        map: the static map.
        robot_pose: initial ``(x, y, theta)`` [m, m, rad].
        pedestrians: the initial crowd (taken over, not copied).
        rng: the world's generator (waypoints, lidar noise, awareness draws).
        config: physics, robot, lidar settings.
        crowd_behaviour: how the crowd reacts to the robot, one of
            :data:`~hybridnav.sim.awareness.CROWD_BEHAVIOURS`.
        replay: moves the crowd's recorded rows along a recording (:mod:`hybridnav.sim.replay`), or ``None``.
        destinations: where walkers go next (:class:`~hybridnav.sim.places.Destinations`: the map's places;
            who reaches an exit leaves, and someone enters at another); ``None``: uniformly random free points.
    """

    def __init__(
        self,
        map: Map,
        robot_pose: tuple[float, float, float],
        pedestrians: Pedestrians,
        rng: np.random.Generator,
        config: WorldConfig | None = None,
        crowd_behaviour: str = "aware",
        replay: Replayer | None = None,
        destinations: Destinations | None = None,
    ) -> None:
        pedestrians.validate()
        self.crowd_behaviour = validate("crowd_behaviour", crowd_behaviour, CROWD_BEHAVIOUR)
        self.map = map
        self.config = config or WorldConfig()
        self.robot = Robot(self.config.robot, robot_pose)
        self.peds = pedestrians
        self.rng = rng
        # Lidar noise draws from its own stream (the world's, jumped ahead), so that
        # scanning at some steps and not others never changes the crowd's waypoints.
        bits = rng.bit_generator
        self._noise_rng = np.random.Generator(bits.jumped()) if hasattr(bits, "jumped") else rng
        self.time = 0.0  # [s]
        self.steps = 0
        self.last_clipped = False
        self.collision: Collision | None = None
        sf = self.config.social_force
        n = len(pedestrians)
        grouped = pedestrians.group >= 0
        sizes = np.bincount(pedestrians.group[grouped], minlength=pedestrians.n_groups)
        reach = np.full(n, sf.goal_radius)
        reach[grouped] += sf.group_spacing * sizes[pedestrians.group[grouped]]
        aware = crowd_behaviour == "aware"
        awareness = Awareness.unaware(n)
        # Each pedestrian's robot force relative to a pedestrian's: fixed for the
        # attentive and oblivious presets, updated every step for the aware one.
        robot_gain = np.full(n, sf.robot_factor if crowd_behaviour == "attentive" else 0.0)
        robot_brake = np.zeros(n, dtype=np.bool_)
        if aware:
            aware_rng = np.random.Generator(bits.jumped(2)) if hasattr(bits, "jumped") else rng
            heading = pedestrians.goal - pedestrians.pos
            norm = np.linalg.norm(heading, axis=1)
            angle = aware_rng.uniform(-math.pi, math.pi, size=n)  # standing pedestrians look anywhere
            facing = np.column_stack([np.cos(angle), np.sin(angle)])
            walking = norm > 1e-9
            facing[walking] = heading[walking] / norm[walking, None]
            awareness = Awareness.draw(self.config.awareness, pedestrians.kind, facing, aware_rng)
            robot_brake = np.asarray(self.config.awareness.type_brakes, dtype=np.bool_)[pedestrians.kind]
        self._awareness = awareness
        self._crowd = Crowd(
            *(getattr(pedestrians, name) for name in PEDESTRIAN_FIELDS),
            radius=pedestrians.radius,  # fixed for a world's life (kinds do not change); groups too
            reach=reach,
            extra=np.zeros((n, 2)),
            arrived=np.zeros(n, dtype=np.bool_),
            stuck=np.zeros(n),
            routed=np.zeros(n, dtype=np.bool_),  # which entries of _route are not None (an index for every step)
            robot_gain=robot_gain,
            robot_brake=robot_brake,
            scripted=np.zeros(n, dtype=np.bool_),
        )
        self._extra_set = False  # whether crowd.extra holds a nonzero step's values
        self.replay = replay
        self.destinations = destinations
        if replay is not None:
            replay.apply(self._crowd, 0, self.robot.position)
        xmin, ymin, xmax, ymax = map.bounds
        ac = self.config.awareness
        self._crowd_params = CrowdParams(
            dt=float(self.config.dt),
            tau=float(sf.tau),
            ped_strength=float(sf.ped_strength),
            ped_range=float(sf.ped_range),
            dt_lookahead=float(sf.dt_lookahead),
            cos_half_fov=math.cos(math.radians(sf.fov_deg / 2.0)),
            out_of_view_weight=float(sf.out_of_view_weight),
            # The attentive preset keeps the wall decay of the model before indoor maps (bit-for-bit replay).
            wall_strength=float(sf.wall_strength),
            wall_range=float(sf.attentive_wall_range if crowd_behaviour == "attentive" else sf.wall_range),
            group_strength=float(sf.group_strength),
            group_spacing=float(sf.group_spacing),
            arrival_radius=float(sf.arrival_radius),
            v_max_factor=float(sf.v_max_factor),
            min_speed_cap=float(sf.min_speed_cap),
            cutoff=float(sf.cutoff),
            projection_iterations=int(sf.projection_iterations),
            robot_factor=float(sf.robot_factor),
            stuck_time=float(sf.stuck_time),
            grid_origin=np.array([xmin, ymin], dtype=float),
            grid_shape=np.array(
                [max(1, math.ceil((xmax - xmin) / sf.cutoff)), max(1, math.ceil((ymax - ymin) / sf.cutoff))],
                dtype=np.int64,
            ),
            n_groups=int(pedestrians.n_groups),
            aware=aware,
            robot_radius=float(self.config.robot.radius),
            tables=awareness_tables(ac),
            forget_time=float(ac.forget_time),
            reflex_time=float(sf.reflex_time),
            robot_reflex=crowd_behaviour != "oblivious",
            reflex_strength=float(sf.reflex_strength),
            reflex_range=float(sf.reflex_range),
            reflex_people_strength=float(sf.reflex_people_strength),
        )
        self._robot_state = np.zeros(5)
        self._last_clearance = np.zeros(5)
        self._kernel: List | None = None  # kernel_list([self]); None: to be gathered (an array was rebound)
        self._events = np.zeros(1, dtype=np.bool_)
        # Routes: waypoints still to walk after the current one (None: the current one is the destination).
        self._route: list[np.ndarray | None] = [None] * n
        self._steer_target: list[np.ndarray | None] = [None] * n
        for i in np.flatnonzero(~pedestrians.controlled):
            self._walk_to(int(i), pedestrians.goal[i].copy())
        self._scan: np.ndarray | None = None
        self._scan_step = -1
        self._check_collision()

    # ------------------------------------------------------------------ stepping
    def step(self, v: float, w: float, extra_acc: np.ndarray | None = None) -> Collision | None:
        """Advance by ``dt``: the robot applies ``(v, w)`` (clipped to its limits), the crowd moves.

        ``extra_acc`` ``(N, 2)`` [m/s²] is added to the pedestrians' social
        force (tasks use it). Returns the robot's collision after the step, or
        ``None``; :attr:`last_clipped` tells whether the command was clipped.

        A step is :meth:`begin_step`, :meth:`step_crowd` (the kernel
        :func:`crowd_step`) and :meth:`end_step`; :func:`crowd_step_batch`
        runs the kernel for many worlds at once, between their own
        ``begin_step`` and ``end_step``.
        """
        self.begin_step(v, w, extra_acc)
        return self.end_step(self.step_crowd())

    @property
    def crowd(self) -> Crowd:
        """The crowd's arrays (:class:`~hybridnav.sim.crowd.Crowd`): its first fields are :attr:`peds`' arrays.

        Assigning a crowd (the batch does, to rebind its arrays to views of
        stacked ones) rebinds :attr:`peds`' arrays with it.
        """
        return self._crowd

    @crowd.setter
    def crowd(self, crowd: Crowd) -> None:
        self._crowd = crowd
        for name in PEDESTRIAN_FIELDS:
            setattr(self.peds, name, getattr(crowd, name))
        self._kernel = None

    @property
    def awareness(self) -> Awareness:
        """The per-person state of the ``aware`` preset (:class:`~hybridnav.sim.awareness.Awareness`).

        For the other presets it stays as it starts: nobody notices the robot.
        """
        return self._awareness

    @property
    def crowd_params(self) -> CrowdParams:
        """The crowd kernels' constants (:class:`~hybridnav.sim.crowd.CrowdParams`)."""
        return self._crowd_params

    @property
    def robot_state(self) -> np.ndarray:
        """The robot's ``(x, y, theta, v, w)`` after the step's move, as the kernels read it.

        Assignable (the batch rebinds it to a view of a stacked array); changed in place otherwise.
        """
        return self._robot_state

    @robot_state.setter
    def robot_state(self, value: np.ndarray) -> None:
        self._robot_state = value
        self._kernel = None

    @property
    def last_clearance(self) -> np.ndarray:
        """The robot's :func:`robot_clearance` after the step, as :func:`crowd_step` writes it."""
        return self._last_clearance

    def kernel_args(self) -> tuple:
        """The arguments of :func:`crowd_step` for this world's step."""
        return (
            self._crowd,
            self._awareness,
            self._crowd_params,
            self._robot_state,
            self.map.segments,
            self.map.circles,
            self._last_clearance,
        )

    def step_crowd(self) -> bool:
        """The crowd's part of :meth:`step`, between :meth:`begin_step` and :meth:`end_step`: :func:`crowd_step`."""
        if self._kernel is None:
            self._kernel = kernel_list([self])
        crowd_step_batch(self._events, self._kernel)
        return bool(self._events[0])

    def begin_step(self, v: float, w: float, extra_acc: np.ndarray | None = None) -> None:
        """The part of :meth:`step` before the crowd moves: the robot moves, the crowd's extra force is set."""
        self.last_clipped = self.robot.step(v, w, self.config.dt)
        r = self.robot
        self._robot_state[:] = r.x, r.y, r.theta, r.v, r.w
        if self.replay is not None:
            self.replay.apply(self._crowd, self.steps + 1, self._robot_state)
        if extra_acc is not None:
            self._crowd.extra[:] = extra_acc
            self._extra_set = True
        elif self._extra_set:
            self._crowd.extra[:] = 0.0
            self._extra_set = False

    def end_step(self, events: bool) -> Collision | None:
        """The part of :meth:`step` after :func:`crowd_step` (which said whether pedestrians need new waypoints)."""
        if events:
            self._crowd_events()
        self.time = (self.steps + 1) * self.config.dt
        self.steps += 1
        return self._collision(self._last_clearance)

    def _crowd_events(self) -> None:
        """Waypoints reached, routes advanced, stuck walkers and ended standing states: new waypoints."""
        p, c, sf = self.peds, self._crowd, self.config.social_force
        # Walkers that stay nearly still (blocked by a wall between them and their
        # waypoint, or deadlocked with another walker) give up and pick a new waypoint.
        stuck = c.stuck > sf.stuck_time
        if c.routed.any():
            c.arrived[:] &= ~self._advance_routes(c.arrived)
        renew = c.arrived | stuck
        if renew.any():
            renew &= ~p.controlled & ~_IS_STANDING[p.state]
            if renew.any():
                self._new_waypoints(renew)
            c.stuck[stuck] = 0.0
        expired = p.timer <= 0.0
        if expired.any():
            expired &= np.isfinite(p.timer) & ~p.controlled
            if expired.any():
                self._end_standing(expired)

    def _new_waypoints(self, mask: np.ndarray) -> None:
        """Send the masked pedestrians (and their whole groups) to new destinations (:meth:`_destination`)."""
        p = self.peds
        for g in np.unique(p.group[mask & (p.group >= 0)]):
            members = p.group == g
            destination = self._destination(float(p.radius[members].max()), p.pos[members].mean(axis=0))
            for i in np.flatnonzero(members):
                self._walk_to(int(i), destination)
        loners = np.flatnonzero(mask & (p.group < 0))
        for i in loners:
            if self.destinations is not None and self.destinations.at_exit(p.pos[i]):
                self._reenter(int(i))
            self._walk_to(int(i), self._destination(float(p.radius[i]), p.pos[i]))

    def _destination(self, clearance: float, here: np.ndarray) -> np.ndarray:
        """A new destination for a walker (or group) at ``here``: a place, or a random free point."""
        if self.destinations is None:
            return self.map.sample_free(self.rng, 1, clearance=clearance)[0]
        return self.destinations.draw(self.rng, clearance, here)

    def _reenter(self, i: int) -> None:
        """Pedestrian ``i`` left at an exit: someone new comes in at another (row ``i``, moved, at rest, unaware)."""
        p = self.peds
        others = np.vstack([np.delete(p.pos, i, axis=0), self.robot.position[None]])
        p.pos[i] = self.destinations.entry(self.rng, float(p.radius[i]), p.pos[i], others)
        p.vel[i] = 0.0
        self._awareness.seen[i] = 0.0
        self._awareness.memory[i] = 0.0

    def _walk_to(self, i: int, destination: np.ndarray) -> None:
        """Pedestrian ``i`` heads for ``destination``: straight where it is in clear view, else along a route.

        Without a route (no way there for its body) it heads straight and,
        blocked, gives up after ``stuck_time`` like any stuck walker.
        """
        p = self.peds
        route = None
        if not in_clear_view(self.map, p.pos[i], destination, self._crowd.radius[i]):
            route = router(self.map, self._crowd.radius[i]).route(p.pos[i], destination)
        self._set_route(i, destination[None] if route is None else route)

    def _set_route(self, i: int, route: np.ndarray) -> None:
        """Pedestrian ``i`` heads for ``route[0]``, then the rest of ``route`` ``(K, 2)``, the last its destination."""
        self.peds.goal[i] = route[0]
        self._route[i] = route[1:] if len(route) > 1 else None
        self._crowd.routed[i] = self._route[i] is not None

    def is_routed(self, i: int) -> bool:
        """Whether pedestrian ``i`` walks a route (its current waypoint is a corner, not its destination)."""
        return bool(self._crowd.routed[i])

    def _advance_routes(self, arrived: np.ndarray) -> np.ndarray:
        """Routed pedestrians head for their next waypoint once it is in clear view or they reached the corner.

        Returns which pedestrians advanced.
        """
        p = self.peds
        advanced = np.zeros(len(p), dtype=bool)
        routed = np.flatnonzero(self._crowd.routed)
        if not len(routed):
            return advanced
        nxt = np.array([self._route[i][0] for i in routed])
        view = clear_views(p.pos[routed], nxt, self._crowd.radius[routed], self.map.segments, self.map.circles)
        for i in routed[arrived[routed] | view]:
            self._set_route(int(i), self._route[i])
            advanced[i] = True
        return advanced

    def steer(self, i: int, target: np.ndarray) -> None:
        """Send a controlled pedestrian (a task's VIP) towards ``target`` [m], routed around walls.

        Straight where the target is in clear view; otherwise along a route
        (advanced by the world like any other), planned again when the target
        has moved by more than :data:`~hybridnav.sim.routing.REPLAN_DISTANCE` or the route's last corner is reached.
        """
        p = self.peds
        target = np.asarray(target, dtype=float)
        if in_clear_view(self.map, p.pos[i], target, self._crowd.radius[i]):
            self._steer_target[i] = None
            self._set_route(i, target[None])
            return
        last = self._steer_target[i]
        at_corner = math.dist(p.pos[i], p.goal[i]) < self._crowd.reach[i]
        if last is None or math.dist(last, target) > REPLAN_DISTANCE or (at_corner and not self._crowd.routed[i]):
            self._steer_target[i] = target.copy()
            self._walk_to(i, target)

    def _end_standing(self, mask: np.ndarray) -> None:
        """Timed standing states end: the pedestrians (and groups) walk on to new waypoints."""
        p = self.peds
        p.timer[mask] = np.inf
        p.state[mask] = np.where(p.group[mask] >= 0, SocialState.GROUP_WALKING, SocialState.WALKING)
        self._new_waypoints(mask)

    # ---------------------------------------------------------------- sensing
    def cast(self) -> np.ndarray:
        """Noiseless lidar ranges [m] from the current state, computed afresh (no cache, no noise draw)."""
        lc, r = self.config.lidar, self.robot
        return cast_rays(
            r.x,
            r.y,
            r.theta,
            math.radians(lc.angle_min_deg),
            lc.increment,
            lc.n_beams,
            lc.range_max,
            self.peds.pos,
            self._crowd.radius,
            self.map.circles,
            self.map.segments,
        )

    def scan(self) -> np.ndarray:
        """The robot's lidar ranges [m] at the current step (computed once per step, with the configured noise)."""
        if self._scan_step != self.steps or self._scan is None:
            self.take_scan(self.cast())
        return self._scan

    def take_scan(self, ranges: np.ndarray) -> None:
        """Take ``ranges``, this step's :meth:`cast` (done by a batch kernel, say), as the step's scan.

        The configured noise is added in place; :meth:`scan` returns ``ranges``
        until the next step.
        """
        lc = self.config.lidar
        if lc.noise_std > 0:
            ranges[:] = np.clip(ranges + self._noise_rng.normal(0.0, lc.noise_std, lc.n_beams), 0.0, lc.range_max)
        self._scan, self._scan_step = ranges, self.steps

    def clearances(self) -> tuple[float, int, float, int, int]:
        """Robot surface distances: see :func:`robot_clearance`."""
        r = self.robot
        return robot_clearance(
            r.x, r.y, r.config.radius, self.peds.pos, self.peds.radius, self.map.circles, self.map.segments
        )

    def _check_collision(self) -> Collision | None:
        return self._collision(self.clearances())

    def _collision(self, clearance: tuple[float, int, float, int, int] | np.ndarray) -> Collision | None:
        ped_gap, ped_i, static_gap, static_kind, static_i = clearance
        if ped_gap < 0.0 and ped_gap <= static_gap:
            self.collision = Collision("pedestrian", int(ped_i), float(ped_gap))
        elif static_gap < 0.0:
            self.collision = Collision("wall" if static_kind == 0 else "obstacle", int(static_i), float(static_gap))
        else:
            self.collision = None
        return self.collision
