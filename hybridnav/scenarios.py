"""Scenario generators: the paper's ``random``, ``crowd`` and ``running`` situations.

A :class:`Scenario` is a fully determined initial situation (map, robot
start, goal, crowd) plus the seed of the world's own generator, so that
:meth:`Scenario.build_world` gives the same world, bit for bit, every time
it is called: every planner faces the identical episode.

>>> from hybridnav import scenarios
>>> sc = scenarios.make("crowd", seed=3, n_pedestrians=20, map="station")
>>> world = sc.build_world()
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybridnav.sim import catalog, maps
from hybridnav.sim.awareness import CROWD_BEHAVIOURS
from hybridnav.sim.pedestrians import BODY_RADIUS, Pedestrians, PedType, SocialState
from hybridnav.sim.world import World, WorldConfig
from hybridnav.tasks import TASKS, VIP_REQUEST_STATE, Task, TaskConfig, make_task

__all__ = ["MAX_PEDESTRIANS", "SCENARIOS", "Scenario", "ScenarioParams", "make", "scenario_map"]

SCENARIOS = ("random", "crowd", "running")
"""Scenario names (paper Sec. IV)."""
MAX_PEDESTRIANS = 10_000
"""The largest crowd :func:`make` accepts (checked before anything is allocated; the paper uses 20)."""

_MACHINE_TYPES = frozenset({PedType.FORKLIFT, PedType.SERVICEROBOT, PedType.RANDOMROBOT})
_DEFAULT_MIX = {"adult": 0.5, "child": 0.2, "elder": 0.2, "forklift": 0.05, "servicerobot": 0.05}
# Per-scenario defaults of (speed [m/s], speed_spread [-]): the paper's 0.3 m/s
# walkers, and runners "up to 1.0 m/s" (uniform in [0.5, 1.0]).
_SPEEDS = {"random": (0.3, 0.0), "crowd": (0.3, 0.0), "running": (1.0, 0.5)}


@dataclass(frozen=True)
class ScenarioParams:
    """Parameters of :func:`make`; every field is validated at construction.

    Attributes:
        task: ``navigation``, ``guiding`` or ``following`` (the VIP tasks pick a VIP among the pedestrians).
        map: built-in map name (``"open"``, ``"open WxH"``, ``"station"``, ``"indoor"`` — a new generated
            indoor layout for every seed —, ``"indoor WxH"``), a ROS ``.yaml`` path, or a
            :class:`~hybridnav.sim.maps.Map`.
        crowd_behaviour: how pedestrians react to the robot: ``"aware"`` (by type and social state; default),
            ``"attentive"`` (everyone gives way, the model before awareness) or ``"oblivious"``
            (see :mod:`hybridnav.sim.awareness`).
        distracted_share: ``"aware"`` crowds only: the share in [0, 1] of the people walking alone who talk
            while they walk (on the phone) and so notice the robot late and barely give way
            (``TALKING_AND_WALKING``); walking groups of an aware crowd always talk while they walk. The
            other presets have neither, as before awareness existed.
        n_pedestrians: crowd size, 0..:data:`MAX_PEDESTRIANS`.
        speed: desired speed [m/s], > 0 (scenario default when ``None``).
        speed_spread: speeds are uniform in ``[speed * (1 - spread), speed]``, spread in [0, 1).
        type_mix: relative weights of pedestrian types by name (``adult``, ``child``, ...).
        fixed: use the map's fixed start and goal (qualitative figures) instead of random ones.
        start: explicit robot start ``(x, y, theta)`` [m, m, rad]; overrides ``fixed``.
        goal: explicit goal ``(x, y)`` [m]; overrides ``fixed``.
        min_goal_distance: random start and goal lie at least this far apart [m].
        group_size: ``(min, max)`` members of a ``crowd`` group.
        standing_share: share of ``crowd`` groups that stand and talk, in [0, 1].
        talk_time: ``(min, max)`` [s] a standing group talks before walking on.
        world: physics, robot and lidar settings.
        task_config: the tasks' thresholds.
    """

    task: str = "navigation"
    map: str | Path | maps.Map = "open"
    crowd_behaviour: str = "aware"
    distracted_share: float = 0.5
    n_pedestrians: int = 20
    speed: float | None = None
    speed_spread: float | None = None
    type_mix: Mapping[str, float] = field(default_factory=lambda: dict(_DEFAULT_MIX))
    fixed: bool = False
    start: tuple[float, float, float] | None = None
    goal: tuple[float, float] | None = None
    min_goal_distance: float = 8.0
    group_size: tuple[int, int] = (2, 5)
    standing_share: float = 0.5
    talk_time: tuple[float, float] = (10.0, 60.0)
    world: WorldConfig = field(default_factory=WorldConfig)
    task_config: TaskConfig = field(default_factory=TaskConfig)

    def __post_init__(self) -> None:
        def bad(name: str, value: Any, allowed: str) -> ValueError:
            return ValueError(f"scenario parameter {name}={value!r} is invalid; allowed: {allowed}")

        def real(value: Any) -> bool:
            return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)

        def reals(value: Any, n: int) -> bool:
            try:
                return not isinstance(value, str) and len(value) == n and all(real(v) for v in value)
            except TypeError:  # not a sequence
                return False

        if self.task not in TASKS:
            raise bad("task", self.task, f"one of {list(TASKS)}")
        if self.crowd_behaviour not in CROWD_BEHAVIOURS:
            raise bad("crowd_behaviour", self.crowd_behaviour, f"one of {list(CROWD_BEHAVIOURS)}")
        if isinstance(self.n_pedestrians, bool) or not isinstance(self.n_pedestrians, (int, np.integer)):
            raise bad("n_pedestrians", self.n_pedestrians, "an integer >= 0")
        if self.n_pedestrians < 0:
            raise bad("n_pedestrians", self.n_pedestrians, "an integer >= 0")
        if self.n_pedestrians > MAX_PEDESTRIANS:  # before anything of that size is allocated
            raise bad("n_pedestrians", self.n_pedestrians, f"an integer <= {MAX_PEDESTRIANS} (MAX_PEDESTRIANS)")
        if self.task != "navigation" and self.n_pedestrians < 1:
            raise bad("n_pedestrians", self.n_pedestrians, f"an integer >= 1 for task {self.task!r} (one is the VIP)")
        if self.speed is not None and not (real(self.speed) and self.speed > 0):
            raise bad("speed", self.speed, "a speed > 0 m/s")
        if self.speed_spread is not None and not (real(self.speed_spread) and 0 <= self.speed_spread < 1):
            raise bad("speed_spread", self.speed_spread, "a fraction in [0, 1)")
        names = {t.name.lower() for t in PedType}
        if not isinstance(self.type_mix, Mapping):
            raise bad("type_mix", self.type_mix, f"a table of weights for the types {sorted(names)}")
        unknown = set(self.type_mix) - names
        if unknown:
            raise bad("type_mix", dict(self.type_mix), f"weights for the types {sorted(names)}")
        weights = list(self.type_mix.values())
        if not weights or any(not (real(w) and w >= 0) for w in weights) or not 0 < sum(weights) < math.inf:
            raise bad("type_mix", dict(self.type_mix), "finite non-negative weights with a positive sum")
        if not (real(self.min_goal_distance) and self.min_goal_distance >= 0):
            raise bad("min_goal_distance", self.min_goal_distance, "a distance >= 0 m")
        size = self.group_size
        if not (reals(size, 2) and all(isinstance(v, numbers.Integral) for v in size) and 1 <= size[0] <= size[1]):
            raise bad("group_size", self.group_size, "(min, max) integers with 1 <= min <= max")
        if not (real(self.distracted_share) and 0 <= self.distracted_share <= 1):
            raise bad("distracted_share", self.distracted_share, "a fraction in [0, 1]")
        if not (real(self.standing_share) and 0 <= self.standing_share <= 1):
            raise bad("standing_share", self.standing_share, "a fraction in [0, 1]")
        if not (reals(self.talk_time, 2) and 0 < self.talk_time[0] <= self.talk_time[1]):
            raise bad("talk_time", self.talk_time, "(min, max) seconds with 0 < min <= max")
        if self.start is not None and not reals(self.start, 3):
            raise bad("start", self.start, "(x, y, theta), finite numbers [m, m, rad]")
        if self.goal is not None and not reals(self.goal, 2):
            raise bad("goal", self.goal, "(x, y), finite numbers [m]")


@dataclass(frozen=True, eq=False)
class Scenario:
    """A determined initial situation; :meth:`build_world` makes a fresh world from it.

    Attributes:
        name: scenario name (one of :data:`SCENARIOS`).
        seed: the seed it was made from.
        params: the validated parameters.
        map: the static map.
        start: robot start ``(x, y, theta)`` [m, m, rad].
        goal: the robot's end goal ``(x, y)`` [m].
        pedestrians: the initial crowd (copied into every world built).
        vip: row of the VIP among the pedestrians, ``None`` for navigation.
        world_seed: seed sequence of the world's generator.
        task_seed: seed sequence of the task's generator.
    """

    name: str
    seed: int
    params: ScenarioParams
    map: maps.Map
    start: np.ndarray
    goal: np.ndarray
    pedestrians: Pedestrians
    vip: int | None
    world_seed: np.random.SeedSequence
    task_seed: np.random.SeedSequence

    @property
    def task(self) -> str:
        """The task name."""
        return self.params.task

    def build_world(self) -> World:
        """A new :class:`~hybridnav.sim.world.World` in this scenario's initial state."""
        rng = np.random.Generator(np.random.PCG64(self.world_seed))
        return World(
            self.map, tuple(self.start), self.pedestrians.copy(), rng, self.params.world, self.params.crowd_behaviour
        )

    def build_task(self) -> Task:
        """A new :class:`~hybridnav.tasks.Task` in its initial state (pair it with a new world)."""
        rng = np.random.Generator(np.random.PCG64(self.task_seed))
        return make_task(self.params.task, self.goal, self.params.task_config, rng, self.vip)


def make(name: str, seed: int = 0, **params: Any) -> Scenario:
    """Make a scenario by name with a seed; see :class:`ScenarioParams` for ``params``.

    Raises ``ValueError`` naming the parameter for an unknown scenario or
    parameter, a value out of range, or a crowd that does not fit the map.
    """
    if name not in SCENARIOS:
        raise ValueError(f"scenario {name!r} is unknown; allowed: {list(SCENARIOS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"scenario parameter seed={seed!r} is invalid; allowed: an integer >= 0")
    allowed = {f.name for f in dataclasses.fields(ScenarioParams)}
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ValueError(f"scenario parameter {unknown[0]!r} is unknown; allowed: {sorted(allowed)}")
    p = ScenarioParams(**params)
    speed, spread = _SPEEDS[name]
    speed = p.speed if p.speed is not None else speed
    spread = p.speed_spread if p.speed_spread is not None else spread
    placement_seq, world_seq, task_seq, _, distraction_seq = _streams(seed)
    the_map = scenario_map(p.map, seed)
    rng = np.random.Generator(np.random.PCG64(placement_seq))

    robot_r = p.world.robot.radius
    start, goal = _start_goal(the_map, p, rng, robot_r)
    keep_out = KeepOut(the_map, start[:2], goal, robot_r)
    kinds = _sample_kinds(p, rng)
    pos = _place(keep_out, rng, BODY_RADIUS[kinds])
    speeds = rng.uniform(speed * (1.0 - spread), speed, size=len(kinds)) if spread > 0 else np.full(len(kinds), speed)
    peds = _behaviour(name, the_map, keep_out, p, rng, pos, kinds, speeds)
    if p.crowd_behaviour == "aware":
        _distract(peds, p.distracted_share, np.random.Generator(np.random.PCG64(distraction_seq)))
    vip = _choose_vip(p, rng, peds, start) if p.task != "navigation" else None
    return Scenario(name, int(seed), p, the_map, start, goal, peds, vip, world_seq, task_seq)


def _streams(seed: int) -> list[np.random.SeedSequence]:
    """A scenario's random streams: placement, world, task, map layout, distracted walkers.

    The last two came later; spawned after the first three, they leave those as they were.
    """
    return np.random.SeedSequence(int(seed)).spawn(5)


def scenario_map(the_map: str | Path | maps.Map, seed: int) -> maps.Map:
    """The map a scenario of ``seed`` runs on: ``the_map`` as :func:`hybridnav.sim.catalog.get` makes it.

    A generated map (``"indoor"``) draws its layout from the scenario's own
    layout stream, so the same seed always gives the same floor.
    """
    return catalog.get(the_map, seed=int(_streams(seed)[3].generate_state(1)[0]))


# ------------------------------------------------------------------ placement
_FIXED = {
    "station": ((2.5, 2.0, math.atan2(15.5, 25.0)), (27.5, 17.5)),
}


def _start_goal(
    the_map: maps.Map, p: ScenarioParams, rng: np.random.Generator, robot_r: float
) -> tuple[np.ndarray, np.ndarray]:
    clearance = robot_r + 0.2
    if p.fixed and (p.start is None or p.goal is None):
        if the_map.name in _FIXED:
            start, goal = _FIXED[the_map.name]
        elif the_map.name.startswith("open "):
            xmin, ymin, xmax, ymax = the_map.bounds
            start = (xmin + 2.0, ymin + 2.0, math.atan2(ymax - ymin - 4.0, xmax - xmin - 4.0))
            goal = (xmax - 2.0, ymax - 2.0)
        else:
            raise ValueError(
                f"scenario parameter fixed=True: map {the_map.name!r} has no fixed start and goal; pass start and goal"
            )
        start = p.start if p.start is not None else start
        goal = p.goal if p.goal is not None else goal
    else:
        start, goal = p.start, p.goal
        for _ in range(200):
            if start is None:
                xy = the_map.sample_free(rng, 1, clearance)[0]
                s = (xy[0], xy[1], rng.uniform(-math.pi, math.pi))
            else:
                s = start
            g = the_map.sample_free(rng, 1, clearance)[0] if goal is None else goal
            if math.dist(s[:2], g) >= p.min_goal_distance or (start is not None and goal is not None):
                start, goal = s, g
                break
        else:
            raise ValueError(
                f"scenario parameter min_goal_distance={p.min_goal_distance} m: no start and goal that far apart "
                f"found in map {the_map.name!r}; allowed: less than the map's free extent"
            )
    start_arr, goal_arr = np.array(start, dtype=float), np.array(goal, dtype=float)
    for what, xy in (("start", start_arr[:2]), ("goal", goal_arr)):
        if not the_map.is_free(xy, robot_r)[0]:
            raise ValueError(
                f"scenario parameter {what}={tuple(xy.tolist())} is not free space for the robot in map "
                f"{the_map.name!r}; allowed: a point inside the bounds {the_map.bounds} at least {robot_r:g} m "
                f"from every wall and outside every obstacle"
            )
    return start_arr, goal_arr


@dataclass(frozen=True)
class KeepOut:
    """Where pedestrians may be placed: free map space, ``keep_clear`` [m] away from the robot's start and goal."""

    map: maps.Map
    start: np.ndarray
    goal: np.ndarray
    robot_radius: float
    keep_clear: float = 1.5

    def allows(self, points: np.ndarray, clearance: float) -> np.ndarray:
        return (
            self.map.is_free(points, clearance)
            & (np.linalg.norm(points - self.start, axis=1) >= self.keep_clear + self.robot_radius)
            & (np.linalg.norm(points - self.goal, axis=1) >= self.keep_clear)
        )


def _sample_kinds(p: ScenarioParams, rng: np.random.Generator) -> np.ndarray:
    names = list(p.type_mix)
    w = np.array([p.type_mix[k] for k in names], dtype=float)
    idx = rng.choice(len(names), size=p.n_pedestrians, p=w / w.sum())
    return np.array([PedType[names[i].upper()] for i in idx], dtype=np.int64)


def _place(keep_out: KeepOut, rng: np.random.Generator, radii: np.ndarray, gap: float = 0.2) -> np.ndarray:
    """Collision-free positions for bodies of ``radii``, apart by ``gap`` [m], where ``keep_out`` allows."""
    the_map = keep_out.map
    n = len(radii)
    if n == 0:
        return np.zeros((0, 2))
    # A random packing rarely fills more than about half of the plane.
    need = float(np.sum(np.pi * (radii + gap / 2) ** 2))
    if need > 0.4 * the_map.area:
        raise ValueError(
            f"scenario parameter n_pedestrians={n} does not fit map {the_map.name!r} "
            f"({the_map.area:.0f} m² in its bounds, the crowd needs {need:.0f} m² at 40 % packing); "
            f"allowed: at most about {int(n * 0.4 * the_map.area / need)}"
        )
    pos = np.empty((n, 2))
    placed = 0
    for _ in range(200):
        clearance = float(radii.max()) + 0.05
        cand = the_map.sample_free(rng, 4 * (n - placed) + 16, clearance)
        cand = cand[keep_out.allows(cand, clearance)]
        for c in cand:
            r = radii[placed]
            if placed and np.any(np.linalg.norm(pos[:placed] - c, axis=1) < radii[:placed] + r + gap):
                continue
            pos[placed] = c
            placed += 1
            if placed == n:
                return pos
    raise ValueError(
        f"scenario parameter n_pedestrians={n}: placed only {placed} collision-free in map {the_map.name!r}; "
        f"allowed: fewer pedestrians or a larger map"
    )


# ------------------------------------------------------------------ behaviour
def _behaviour(
    name: str,
    the_map: maps.Map,
    keep_out: KeepOut,
    p: ScenarioParams,
    rng: np.random.Generator,
    pos: np.ndarray,
    kinds: np.ndarray,
    speeds: np.ndarray,
) -> Pedestrians:
    """States, waypoints, groups and timers for the scenario."""
    n = len(pos)
    moving = SocialState.RUNNING if name == "running" else SocialState.WALKING
    state = np.full(n, moving, dtype=np.int64)
    group = np.full(n, -1, dtype=np.int64)
    timer = np.full(n, np.inf)
    clearance = float(BODY_RADIUS.max())
    roam = the_map.sample_free(rng, n, clearance) if n else np.zeros((0, 2))
    goal = roam.copy()
    if name == "crowd":
        pos, group, state, timer, goal = _groups(p, rng, pos, kinds, goal, keep_out)
    # Forklifts and robots drive alone to their own waypoints.
    machine = np.isin(kinds, list(_MACHINE_TYPES))
    state[machine], group[machine], timer[machine], goal[machine] = SocialState.DRIVING, -1, np.inf, roam[machine]
    return Pedestrians.create(pos, speeds, kinds, state, goal=goal, group=_renumber(group), timer=timer)


def _groups(
    p: ScenarioParams,
    rng: np.random.Generator,
    pos: np.ndarray,
    kinds: np.ndarray,
    goal: np.ndarray,
    keep_out: KeepOut,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Crowd: gather pedestrians into clustered groups; some stand and talk."""
    n = len(pos)
    pos = pos.copy()
    group = np.full(n, -1, dtype=np.int64)
    state = np.full(n, SocialState.WALKING, dtype=np.int64)
    timer = np.full(n, np.inf)
    i, g = 0, 0
    lo, hi = p.group_size
    while i < n:
        size = min(int(rng.integers(lo, hi + 1)), n - i)
        members = np.arange(i, i + size)
        i += size
        if size == 1:
            continue
        # Members on a ring (a standing circle / a walking cluster) around the first
        # member for whom it is free and clear of the others and of each other;
        # where there is no room for it, the members walk alone.
        ring = 0.45 + 0.15 * size
        angles = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(size) / size
        offsets = ring * np.column_stack([np.cos(angles), np.sin(angles)])
        others = np.setdiff1d(np.arange(n), members)
        rr = BODY_RADIUS[kinds]
        clustered = False
        for centre in pos[members]:
            spots = centre + offsets
            ok = keep_out.allows(spots, float(rr[members].max()) + 0.05)
            if ok.all() and len(others):
                d = np.linalg.norm(spots[:, None] - pos[others][None], axis=-1)
                ok &= np.all(d >= rr[members][:, None] + rr[others][None] + 0.2, axis=1)
            if ok.all():
                # Big bodies (forklifts) or many members can be too wide for the ring's spacing.
                d = np.linalg.norm(spots[:, None] - spots[None], axis=-1) + np.diag(np.full(size, np.inf))
                ok &= np.all(d >= rr[members][:, None] + rr[members][None] + 0.2, axis=1)
            if ok.all():
                pos[members] = spots
                clustered = True
                break
        standing = rng.random() < p.standing_share
        talk_time = rng.uniform(*p.talk_time) if standing else np.inf
        if not clustered:
            continue
        group[members] = g
        g += 1
        if standing:
            state[members] = SocialState.GROUP_TALKING
            timer[members] = talk_time
            goal[members] = pos[members]
        else:
            state[members] = SocialState.GROUP_WALKING
            goal[members] = goal[members[0]]
    return pos, group, state, timer, goal


def _distract(peds: Pedestrians, share: float, rng: np.random.Generator) -> None:
    """People walking alone talk while they walk (on the phone) with probability ``share``; walking groups always do."""
    person = ~np.isin(peds.kind, list(_MACHINE_TYPES))
    solo = np.flatnonzero(person & (peds.state == SocialState.WALKING))
    peds.state[solo[rng.random(len(solo)) < share]] = SocialState.TALKING_AND_WALKING
    peds.state[peds.state == SocialState.GROUP_WALKING] = SocialState.TALKING_AND_WALKING


def _choose_vip(p: ScenarioParams, rng: np.random.Generator, peds: Pedestrians, start: np.ndarray) -> int:
    """Pick the VIP: a person (not a machine), preferably alone and beyond reach of the robot's start.

    It becomes an adult that stands requesting its service, steered by the task.
    """
    person = ~np.isin(peds.kind, list(_MACHINE_TYPES))
    far = np.linalg.norm(peds.pos - start[:2], axis=1) > p.task_config.start_distance + 1.0
    for mask in (person & far & (peds.group < 0), person & far, person, np.ones(len(peds), dtype=bool)):
        if mask.any():
            vip = int(rng.choice(np.flatnonzero(mask)))
            break
    peds.kind[vip] = PedType.ADULT
    peds.state[vip] = VIP_REQUEST_STATE[p.task]
    peds.goal[vip] = peds.pos[vip]
    peds.timer[vip] = np.inf
    peds.controlled[vip] = True
    peds.group[vip] = -1
    peds.group[:] = _renumber(peds.group)
    return vip


def _renumber(group: np.ndarray) -> np.ndarray:
    """Group ids 0..G-1 without gaps; groups left with one member dissolve."""
    ids, counts = np.unique(group[group >= 0], return_counts=True)
    lookup = {int(old): new for new, old in enumerate(ids[counts >= 2])}
    return np.array([lookup.get(int(g), -1) for g in group], dtype=np.int64)
