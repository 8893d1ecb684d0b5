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
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hybridnav.settings import (
    Check,
    Rule,
    boolean,
    checked_init,
    config,
    integer,
    number,
    one_of,
    optional,
    pair,
    sequence,
    setting,
    validate,
)
from hybridnav.sim import catalog, fitted, footprint, maps, recordings
from hybridnav.sim.awareness import CROWD_BEHAVIOUR
from hybridnav.sim.crowd import PEDESTRIAN_FIELDS
from hybridnav.sim.pedestrians import (
    BODY_RADIUS,
    STANDING_STATES,
    Pedestrians,
    PedType,
    SocialForceConfig,
    SocialState,
)
from hybridnav.sim.places import Destinations, places
from hybridnav.sim.replay import REPLAY_MODE, Replayer, parking
from hybridnav.sim.robot import ROBOT_PROFILES, RobotConfig
from hybridnav.sim.world import World, WorldConfig
from hybridnav.tasks import TASKS, VIP_REQUEST_STATE, Task, TaskConfig, make_task

__all__ = [
    "MAX_PEDESTRIANS",
    "PAPER_SCENARIOS",
    "SCENARIOS",
    "Scenario",
    "ScenarioParams",
    "make",
    "rotation",
    "scenario_map",
]

CROWD_MODELS = ("paper", "fitted")
"""The crowd models a scenario's people follow (:class:`ScenarioParams` ``crowd_model``)."""
REFLEX_TIME = 1.0
"""[s] the fitted crowd's short-range reflex (:class:`~hybridnav.sim.pedestrians.SocialForceConfig` ``reflex_time``)."""
PAPER_SCENARIOS = ("random", "crowd", "running")
"""The paper's scenarios (Sec. IV)."""
SCENARIOS = (*PAPER_SCENARIOS, "recorded")
"""Scenario names: the paper's, and ``recorded``, people of a recording (:func:`make`)."""
MAX_PEDESTRIANS = 10_000
"""The largest crowd :func:`make` accepts (checked before anything is allocated; the paper uses 20)."""

_MACHINE_TYPES = frozenset({PedType.FORKLIFT, PedType.SERVICEROBOT, PedType.RANDOMROBOT})
_DEFAULT_MIX = {"adult": 0.5, "child": 0.2, "elder": 0.2, "forklift": 0.05, "servicerobot": 0.05}
# Per-scenario defaults of (speed [m/s], speed_spread [-]): the paper's 0.3 m/s
# walkers, and runners "up to 1.0 m/s" (uniform in [0.5, 1.0]).
_SPEEDS = {"random": (0.3, 0.0), "crowd": (0.3, 0.0), "running": (1.0, 0.5)}


_TYPE_NAMES = sorted(t.name.lower() for t in PedType)


def _is_type_mix(value: Any) -> bool:
    if not isinstance(value, Mapping) or not value or not set(value) <= set(_TYPE_NAMES):
        return False
    weights = list(value.values())
    return all(number(ge=0).accepts(w) for w in weights) and 0 < sum(weights) < math.inf


_TYPE_MIX = Check(f"a table of weights by type from {_TYPE_NAMES}: finite, >= 0, with a positive sum", _is_type_mix)
_MAP = Check("a map name, a ROS .yaml path or a Map", lambda value: isinstance(value, (str, Path, maps.Map)))
_ROBOT = optional(one_of(ROBOT_PROFILES))
_RECORDING = Check(
    f"a shipped recording {list(recordings.RECORDINGS)} or a file path",
    lambda value: isinstance(value, (str, Path)) and (value in recordings.RECORDINGS or Path(value).suffix != ""),
)


def _robot_world(p: ScenarioParams) -> dict[str, Any]:
    """``world`` with the robot ``p.robot`` names, where it names one (everything reads ``world.robot``), and the
    fitted crowd's social force where ``p.crowd_model`` is ``"fitted"`` (:func:`fitted_social_force`)."""
    world = p.world
    if p.robot is not None:
        world = dataclasses.replace(world, robot=ROBOT_PROFILES[p.robot])
    if p.crowd_model == "fitted":
        world = dataclasses.replace(world, social_force=fitted_social_force())
    return {} if world is p.world else {"world": world}


def fitted_social_force() -> SocialForceConfig:
    """The fitted crowd's social force: the fit to recorded people (:data:`~hybridnav.sim.fitted.FITTED_SOCIAL_FORCE`)
    with the short-range reflex (:data:`REFLEX_TIME`)."""
    return dataclasses.replace(fitted.FITTED_SOCIAL_FORCE, reflex_time=REFLEX_TIME)


def _one_social_force(p: ScenarioParams) -> bool:
    """The fitted crowd model brings its own social force: ``world.social_force`` is the default or that one."""
    return p.crowd_model != "fitted" or p.world.social_force in (SocialForceConfig(), fitted_social_force())


def _one_robot(p: ScenarioParams) -> bool:
    """``robot`` names no robot, or ``world.robot`` is the paper's default or that one."""
    return p.robot is None or p.world.robot in (RobotConfig(), ROBOT_PROFILES[p.robot])


@checked_init(
    rules=[
        Rule(
            "n_pedestrians",
            ">= 1 unless task is 'navigation' (one pedestrian is the VIP)",
            lambda p: p.task == "navigation" or p.n_pedestrians >= 1,
        ),
        Rule("robot", "None where world.robot is set otherwise (a profile is the whole robot)", _one_robot),
        Rule(
            "crowd_model",
            "not 'fitted' where world.social_force is set otherwise (the fitted model is its own social force)",
            _one_social_force,
        ),
        Rule("span", "(start, end) with start < end", lambda p: p.span[0] < p.span[1]),
    ],
    derive=_robot_world,
)
@dataclass(frozen=True)
class ScenarioParams:
    """Parameters of :func:`make`; every field is validated at construction."""

    task: str = setting(
        "navigation",
        check=one_of(TASKS),
        doc="what the robot is asked to do (the VIP tasks pick a VIP among the pedestrians)",
    )
    map: str | Path | maps.Map = setting(
        "open",
        check=_MAP,
        doc='built-in map name (``"open"``, ``"open WxH"``, ``"station"``, ``"indoor"`` — a new generated indoor '
        'layout for every seed —, ``"indoor WxH"``), a ROS ``.yaml`` path, or a :class:`~hybridnav.sim.maps.Map`',
    )
    max_map_memory: float = setting(
        footprint.MAP_MEMORY,
        unit="bytes",
        check=number(gt=0),
        doc="the most memory the map's grids may take, estimated from its size before any is made "
        "(:mod:`hybridnav.sim.footprint`): a larger map is refused, naming it",
    )
    crowd_behaviour: str = setting(
        "aware",
        check=CROWD_BEHAVIOUR,
        doc='how pedestrians react to the robot: ``"aware"`` (by type and social state), ``"attentive"`` (everyone '
        'gives way, the model before awareness) or ``"oblivious"`` (see :mod:`hybridnav.sim.awareness`)',
    )
    crowd_model: str | None = setting(
        None,
        check=optional(one_of(CROWD_MODELS)),
        doc='``"paper"`` (the paper\'s crowd: desired speeds of the scenario, random free waypoints) or ``"fitted"`` '
        "(fitted to recorded people, :mod:`hybridnav.sim.fitted`: their social force with the short-range reflex, "
        "desired speeds drawn from their distribution — scaled to the median ``speed`` where it is given — and "
        "destinations among the map's places, :mod:`hybridnav.sim.places`, standing groups at its spots); "
        '``None``: ``"fitted"`` for ``recorded``, else ``"paper"``',
    )
    distracted_share: float = setting(
        0.5,
        check=number(ge=0, le=1),
        doc='``"aware"`` crowds only: the share of the people walking alone who talk while they walk (on the phone) '
        "and so notice the robot late and barely give way (``TALKING_AND_WALKING``); walking groups of an aware "
        "crowd always talk while they walk. The other presets have neither, as before awareness existed",
    )
    n_pedestrians: int = setting(20, check=integer(ge=0, le=MAX_PEDESTRIANS), doc="crowd size")
    speed: float | None = setting(
        None, unit="m/s", check=optional(number(gt=0)), doc="desired speed (scenario default when ``None``)"
    )
    speed_spread: float | None = setting(
        None,
        check=optional(number(ge=0, lt=1)),
        doc="speeds are uniform in ``[speed * (1 - spread), speed]`` (scenario default when ``None``)",
    )
    type_mix: Mapping[str, float] = setting(
        default_factory=lambda: dict(_DEFAULT_MIX),
        check=_TYPE_MIX,
        doc="relative weights of pedestrian types by name (``adult``, ``child``, ...)",
    )
    fixed: bool = setting(
        False,
        check=boolean(),
        doc="use the map's fixed start and goal (qualitative figures) instead of random ones",
    )
    start: tuple[float, float, float] | None = setting(
        None,
        unit="m, m, rad",
        check=optional(sequence(number(), what="(x, y, theta)", n=3)),
        doc="explicit robot start; overrides ``fixed``",
    )
    goal: tuple[float, float] | None = setting(
        None, unit="m", check=optional(sequence(number(), what="(x, y)", n=2)), doc="explicit goal; overrides ``fixed``"
    )
    min_goal_distance: float = setting(
        8.0, unit="m", check=number(ge=0), doc="random start and goal lie at least this far apart"
    )
    group_size: tuple[int, int] = setting((2, 5), check=pair(integer(ge=1)), doc="members of a ``crowd`` group")
    standing_share: float = setting(0.5, check=number(ge=0, le=1), doc="share of ``crowd`` groups that stand and talk")
    talk_time: tuple[float, float] = setting(
        (10.0, 60.0), unit="s", check=pair(number(gt=0)), doc="how long a standing group talks before walking on"
    )
    robot: str | None = setting(
        None,
        check=_ROBOT,
        doc='a named robot (:data:`~hybridnav.sim.robot.ROBOT_PROFILES`: ``"paper"``, the paper\'s 0.22 m/s robot; '
        '``"walking"``, a service base at walking pace, 1.2 m/s) that becomes ``world.robot``; ``None``: '
        "``world.robot`` as given (the paper's robot unless ``world`` says otherwise)",
    )
    world: WorldConfig = setting(
        default_factory=WorldConfig, check=config(WorldConfig), doc="physics, robot and lidar settings"
    )
    task_config: TaskConfig = setting(default_factory=TaskConfig, check=config(TaskConfig), doc="the tasks' thresholds")
    recording: str | None = setting(
        None,
        check=optional(_RECORDING),
        doc='``"recorded"`` only: the recording its people walk, a shipped one by name '
        "(:data:`~hybridnav.sim.recordings.RECORDINGS`) or the path of a file in the same ``frame person x y`` "
        "format; ``None``: a shipped one picked by the seed",
    )
    replay: str = setting(
        "reactive",
        check=REPLAY_MODE,
        doc='``"recorded"`` only: ``"exact"`` (people walk their tracks, the robot invisible to them) or '
        '``"reactive"`` (each pursues its track through the social force, steering around the robot) '
        "(:mod:`hybridnav.sim.replay`)",
    )
    window: float = setting(
        60.0,
        unit="s",
        check=number(gt=0),
        doc='``"recorded"`` only: the length of the recording\'s window an episode replays (the seed picks the '
        "recorded sample it starts at); after it ends the scene is empty",
    )
    span: tuple[float, float] = setting(
        (0.0, 1.0),
        check=pair(number(ge=0, le=1)),
        doc='``"recorded"`` only: the part of the recording the window lies in, as fractions of its duration '
        "(``(0, 0.6)``: its first 60 %); splits a recording into parts for training and for testing",
    )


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
        replay: ``recorded`` only: the recording's window its first ``replay.people`` pedestrians walk.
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
    replay: recordings.Replay | None = None

    @property
    def task(self) -> str:
        """The task name."""
        return self.params.task

    def build_world(self) -> World:
        """A new :class:`~hybridnav.sim.world.World` in this scenario's initial state."""
        rng = np.random.Generator(np.random.PCG64(self.world_seed))
        replayer = None
        if self.replay is not None:
            rows = np.arange(self.replay.people)
            replayer = Replayer(self.replay, self.params.replay, rows, self.map.bounds)
        p = self.params
        destinations = Destinations(self.map) if p.crowd_model == "fitted" else None
        peds = self.pedestrians.copy()
        return World(self.map, tuple(self.start), peds, rng, p.world, p.crowd_behaviour, replayer, destinations)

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
    validate("seed", seed, integer(ge=0))
    p = ScenarioParams(**params)
    if name == "recorded":
        return _recorded(int(seed), p if p.crowd_model is not None else dataclasses.replace(p, crowd_model="fitted"))
    if p.recording is not None:
        raise ValueError(f"ScenarioParams.recording={p.recording!r} is for the 'recorded' scenario, not {name!r}")
    speed, spread = _SPEEDS[name]
    speed = p.speed if p.speed is not None else speed
    spread = p.speed_spread if p.speed_spread is not None else spread
    placement_seq, world_seq, task_seq, _, distraction_seq = _streams(seed)
    the_map = scenario_map(p.map, seed, max_memory=p.max_map_memory, cutoff=p.world.social_force.cutoff)
    rng = np.random.Generator(np.random.PCG64(placement_seq))

    robot_r = p.world.robot.radius
    start, goal = _start_goal(the_map, p, rng, robot_r)
    keep_out = KeepOut(the_map, start[:2], goal, robot_r)
    kinds = _sample_kinds(p, rng)
    pos = _place(keep_out, rng, BODY_RADIUS[kinds])
    if p.crowd_model == "fitted":
        pace = fitted.fitted_crowd().speed
        speeds = (pace.with_median(p.speed) if p.speed is not None else pace).draw(rng, len(kinds))
    elif spread > 0:
        speeds = rng.uniform(speed * (1.0 - spread), speed, size=len(kinds))
    else:
        speeds = np.full(len(kinds), speed)
    peds = _behaviour(name, the_map, keep_out, p, rng, pos, kinds, speeds)
    if p.crowd_model == "fitted":
        _to_places(peds, the_map, keep_out, rng)
    if p.crowd_behaviour == "aware":
        _distract(peds, p.distracted_share, np.random.Generator(np.random.PCG64(distraction_seq)))
    vip = _choose_vip(p, rng, peds, start) if p.task != "navigation" else None
    return Scenario(name, int(seed), p, the_map, start, goal, peds, vip, world_seq, task_seq)


def _streams(seed: int) -> list[np.random.SeedSequence]:
    """A scenario's random streams: placement, world, task, map layout, distracted walkers.

    The last two came later; spawned after the first three, they leave those as they were.
    """
    return np.random.SeedSequence(int(seed)).spawn(5)


def scenario_map(
    the_map: str | Path | maps.Map,
    seed: int,
    *,
    max_memory: float = footprint.MAP_MEMORY,
    cutoff: float = footprint.CUTOFF,
) -> maps.Map:
    """The map a scenario of ``seed`` runs on: ``the_map`` as :func:`hybridnav.sim.catalog.get` makes it.

    A generated map (``"indoor"``) draws its layout from the scenario's own
    layout stream, so the same seed always gives the same floor. A map whose grids would take more than
    ``max_memory`` [bytes] (for a crowd interacting up to ``cutoff`` [m]) is refused before it is made.
    """
    return catalog.get(the_map, seed=int(_streams(seed)[3].generate_state(1)[0]), max_memory=max_memory, cutoff=cutoff)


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


def _to_places(peds: Pedestrians, the_map: maps.Map, keep_out: KeepOut, rng: np.random.Generator) -> None:
    """The fitted crowd: walkers (and walking groups, together) head for places; standing groups move to spots.

    A standing group moves (kept in its shape) onto a spot where its members fit clear of the robot's start and
    goal, and of everyone else; where no spot has room it stays where it was placed.
    """
    d = Destinations(the_map)
    walking = ~np.isin(peds.state, [int(s) for s in STANDING_STATES])
    grouped = peds.group >= 0
    for i in np.flatnonzero(walking & ~grouped):
        peds.goal[i] = d.draw(rng, float(peds.radius[i]), peds.pos[i])
    spots = places(the_map)
    spots = spots[spots[:, 2] == maps.SPOT, :2]
    for g in np.unique(peds.group[grouped]):
        members = np.flatnonzero(peds.group == g)
        centre = peds.pos[members].mean(axis=0)
        if walking[members].all():
            peds.goal[members] = d.draw(rng, float(peds.radius[members].max()), centre)
            continue
        others = np.setdiff1d(np.arange(len(peds)), members)
        for spot in rng.permutation(spots) if len(spots) else ():
            moved = peds.pos[members] - centre + spot
            ok = keep_out.allows(moved, float(peds.radius[members].max()) + 0.05).all()
            if ok and len(others):
                gap = np.linalg.norm(moved[:, None] - peds.pos[others][None], axis=-1)
                ok = bool(np.all(gap >= peds.radius[members][:, None] + peds.radius[others][None] + 0.2))
            if ok:
                peds.pos[members] = moved
                peds.goal[members] = moved
                break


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


def rotation(
    episodes: int,
    seed0: int,
    names: tuple[str, ...],
    tasks: tuple[str, ...],
    map_names: tuple[str, ...] = ("open",),
    params: Mapping[str, Any] | None = None,
) -> Iterator[Scenario]:
    """``episodes`` scenarios of seeds ``seed0, seed0 + 1, ...`` with the parameters ``params``: episode ``k``
    runs task ``k mod len(tasks)`` on the next (scenario, map) pair in turn, so that every combination gets its
    share (the agents' teacher's demonstrations draw their episodes so); a ``recorded`` scenario's map is its
    recording's scene, one pair."""
    conditions = [(name, m) for name in names for m in ((None,) if name == "recorded" else map_names)]
    for k in range(episodes):
        name, the_map = conditions[(k // len(tasks)) % len(conditions)]
        where = {} if the_map is None else {"map": the_map}
        yield make(name, seed=seed0 + k, task=tasks[k % len(tasks)], **{**(params or {}), **where})


# ------------------------------------------------------------------ recorded people
_SCENE_MARGIN = 1.0  # [m] the scene's walls stand this far beyond where anyone was recorded
_VIP_WINDOWS = 500  # windows the following task tries for a VIP
_VIP_TIME = 5.0  # [s] the least time the following task's VIP walks in the scene
_FOLLOW_DISTANCE = 1.5  # [m] the follower of a recorded VIP is told to wait within this (TaskConfig.follow_distance)
_VIP_PACE = 1.1  # a recorded VIP walks on average at most this times the robot's top speed
_CLEAR_TIME = 1.0  # [s] nobody's recorded track comes near the follower's start in the window's first seconds


def _recorded(seed: int, p: ScenarioParams) -> Scenario:
    """People of a recording in its scene: a window of ``p.window`` seconds of ``p.recording`` (``None``: one of the
    shipped recordings), both picked by the seed.

    The map is the recorded ground's bounding box, walled ``_SCENE_MARGIN`` beyond it (ground nobody walked
    on is free: the recordings' views are cut by the camera's frame, not by walls). Its people are the first
    rows of the crowd (walking adults; :class:`~hybridnav.sim.replay.Replayer` moves them).

    - navigation and guiding: the robot starts and ends on walked ground, at least ``p.min_goal_distance``
      apart, across the scene's main flow where the ground allows (:func:`_across_flow`), clear of everyone
      at the start; the guiding task's VIP is one more, simulated, person standing near the robot's start.
    - following: the VIP is a recorded person who walks on through the window (:func:`_recorded_vip`); the
      robot starts behind them, and the goal is where they are a second before they leave (or the window
      ends). The task's route is the VIP's own track: ``subgoal_distance`` 0, ``vip_goal_radius`` 1 m; the VIP does
      not wait, so the robot follows closer (``follow_distance`` 1.5 m) and the VIP walks no faster than it can.
    """
    for field, value, allowed in (("map", p.map, "open"), ("fixed", p.fixed, False)):
        if value != allowed:
            raise ValueError(
                f"ScenarioParams.{field}={value!r} is invalid for the 'recorded' scenario; allowed: {allowed!r} "
                "(its map is the recording's scene, its start and goal are drawn on the walked ground)"
            )
    placement_seq, world_seq, task_seq, _, _ = _streams(seed)
    rng = np.random.Generator(np.random.PCG64(placement_seq))
    name = p.recording if p.recording is not None else recordings.RECORDINGS[rng.integers(len(recordings.RECORDINGS))]
    rec = recordings.load(name) if name in recordings.RECORDINGS else recordings.read(name)
    # The window lies in the span and starts at a recorded sample, so that the recording's own samples are steps
    # of the replay. The following task draws windows until one has a VIP (a person walking far enough without
    # leaving).
    begin, end = p.span[0] * rec.duration, p.span[1] * rec.duration
    lowest = math.ceil(begin / rec.sample_period - 1e-9)  # the span's first sample
    window = min(p.window, end - lowest * rec.sample_period)
    xmin, ymin, xmax, ymax = rec.bounds
    m = _SCENE_MARGIN
    bounds = (xmin - m, ymin - m, xmax + m, ymax + m)
    for _ in range(_VIP_WINDOWS if p.task == "following" else 1):
        first = lowest + int(rng.integers(0, max(int((end - window) // rec.sample_period) - lowest, 0) + 1))
        replay = rec.sample(first * rec.sample_period, window, p.world.dt)
        if p.task != "following" or (chosen := _recorded_vip(replay, p, rng, bounds)) is not None:
            break
    else:
        raise ValueError(
            f"recording {rec.name!r}: in {_VIP_WINDOWS} windows of {window:g} s nobody walks "
            f"{p.min_goal_distance:g} m or more without leaving, no faster than {_VIP_PACE:g} × the "
            f"robot's {p.world.robot.v_max:g} m/s on average (robot='walking' keeps their pace), for the following "
            "task's VIP "
            "(ScenarioParams.min_goal_distance, window)"
        )
    box = np.array([[bounds[0], bounds[1]], [bounds[2], bounds[1]], [bounds[2], bounds[3]], [bounds[0], bounds[3]]])
    the_map = maps.Map(name=f"recorded {rec.name}", bounds=bounds, segments=maps.polygon_segments(box))
    n = replay.people
    pos0 = np.where(replay.present[0][:, None], replay.pos[0], parking(the_map.bounds, n))
    speeds = np.nan_to_num(np.nanmean(np.linalg.norm(replay.vel, axis=2), axis=0))
    peds = Pedestrians.create(pos0, speeds, np.full(n, PedType.ADULT), np.full(n, SocialState.WALKING))
    peds.controlled[:] = True
    vip = None
    if p.task == "following":
        vip, start, goal = chosen
        peds.state[vip] = VIP_REQUEST_STATE[p.task]
        tc = dataclasses.replace(
            p.task_config, subgoal_distance=(0.0, 0.0), vip_goal_radius=1.0, follow_distance=_FOLLOW_DISTANCE
        )
        p = dataclasses.replace(p, task_config=tc)
    else:
        walked = rec.walked()
        start, goal = _across_flow(rec, walked, p, rng, replay)
        if p.task == "guiding":
            peds = _with_vip(peds, walked, p, rng, start)
            vip = n
    return Scenario("recorded", seed, p, the_map, start, goal, peds, vip, world_seq, task_seq, replay)


def _recorded_vip(
    replay: recordings.Replay, p: ScenarioParams, rng: np.random.Generator, bounds: tuple[float, ...]
) -> tuple[int, np.ndarray, np.ndarray] | None:
    """The following task's VIP among the recorded people, the robot's start behind them, and the goal (``None``:
    nobody in the window will do).

    The VIP is in the scene from the window's start without a break for ``_VIP_TIME`` or more, walks on average
    no faster than ``_VIP_PACE`` × the robot's top speed (a recorded VIP does not wait for its follower) and
    ends at least ``p.min_goal_distance`` from where they began (picked at random among those); the goal is
    their position a second before they leave or the window ends; the robot starts 1.5 to 3 m behind them,
    facing their way, inside the scene's walls ``bounds`` ``(xmin, ymin, xmax, ymax)`` and clear of everyone's
    recorded track over the window's first ``_CLEAR_TIME`` (an exact replay's people walk into a robot they
    cannot see).
    """
    steps, dt = replay.steps, replay.dt
    present = replay.present
    gone = np.argmin(np.vstack([present, np.zeros((1, replay.people), dtype=bool)]), axis=0)  # first absent step
    last = np.maximum(gone - 1 - round(1.0 / dt), 0)
    idx = np.arange(replay.people)
    walked_far = np.linalg.norm(replay.pos[last, idx] - replay.pos[0, idx], axis=1) >= p.min_goal_distance
    speed = np.linalg.norm(np.nan_to_num(replay.vel), axis=2)
    steps_in = np.arange(steps)[:, None] <= last[None, :]
    pace = _VIP_PACE * p.world.robot.v_max
    keeps_pace = (speed * steps_in).sum(axis=0) <= pace * np.maximum(steps_in.sum(axis=0), 1)
    lasts = gone * dt >= min(_VIP_TIME, (steps - 1) * dt)
    candidates = np.flatnonzero(present[0] & lasts & walked_far & keeps_pace)
    robot_r = p.world.robot.radius
    early = replay.pos[: round(_CLEAR_TIME / dt) + 1][present[: round(_CLEAR_TIME / dt) + 1]]  # (x, y) of everyone
    inside = np.array(bounds[:2]) + robot_r + 0.1, np.array(bounds[2:]) - robot_r - 0.1
    for j in rng.permutation(candidates):
        heading = replay.pos[min(round(1.0 / dt), last[j]), j] - replay.pos[0, j]
        if np.linalg.norm(heading) < 1e-6:
            continue
        u = heading / np.linalg.norm(heading)
        for behind in (1.5, 2.0, 2.5, 3.0):
            spot = replay.pos[0, j] - behind * u
            clear = np.min(np.linalg.norm(early - spot, axis=1)) >= robot_r + 0.5
            if clear and (inside[0] <= spot).all() and (spot <= inside[1]).all():
                start = np.array([spot[0], spot[1], math.atan2(u[1], u[0])])
                return int(j), start, replay.pos[last[j], j].copy()
    return None


def _across_flow(
    rec: recordings.Recording,
    walked: recordings.Walked,
    p: ScenarioParams,
    rng: np.random.Generator,
    replay: recordings.Replay,
) -> tuple[np.ndarray, np.ndarray]:
    """A start ``(x, y, theta)`` and goal ``(x, y)`` on walked ground, ``p.min_goal_distance`` or more apart.

    Their line crosses the main flow (within 30°, widened by 15° steps where no such pair fits the ground),
    and the start is at least 1 m clear of everyone at the window's first step.
    """
    if p.start is not None and p.goal is not None:
        return np.array(p.start, dtype=float), np.array(p.goal, dtype=float)
    robot_r = p.world.robot.radius
    flow = rec.main_flow()
    across = np.array([-flow[1], flow[0]])
    here = replay.pos[0][replay.present[0]]
    ys, xs = np.nonzero(walked.grid)
    cells = np.column_stack([xs, ys]) * walked.cell + np.asarray(walked.origin) + walked.cell / 2
    for spread in (30.0, 45.0, 60.0, 75.0, 90.0):
        for _ in range(200):
            a, b = cells[rng.integers(len(cells), size=2)]
            d = b - a
            length = float(np.linalg.norm(d))
            if length < p.min_goal_distance:
                continue
            if abs(float(d @ across)) / length < np.cos(np.radians(spread)):
                continue
            if len(here) and np.min(np.linalg.norm(here - a, axis=1)) < robot_r + 1.0:
                continue
            return np.array([a[0], a[1], math.atan2(d[1], d[0])]), b.copy()
    raise ValueError(
        f"recording {rec.name!r}: no start and goal {p.min_goal_distance:g} m apart on walked ground "
        "(ScenarioParams.min_goal_distance)"
    )


def _with_vip(
    peds: Pedestrians, walked: recordings.Walked, p: ScenarioParams, rng: np.random.Generator, start: np.ndarray
) -> Pedestrians:
    """``peds`` and one more: the guiding task's VIP, standing on walked ground just beyond reach of the robot."""
    reach = p.task_config.start_distance + 1.0
    spot = None
    for _ in range(200):
        angle = rng.uniform(-math.pi, math.pi)
        cand = start[:2] + (reach + rng.uniform(0.0, 1.0)) * np.array([math.cos(angle), math.sin(angle)])
        if walked.contains(cand[None])[0]:
            spot = cand
            break
    if spot is None:
        spot = start[:2] + reach * np.array([math.cos(start[2]), math.sin(start[2])])
    vip = Pedestrians.create(spot[None], [1.0], [PedType.ADULT], [VIP_REQUEST_STATE[p.task]])
    vip.controlled[:] = True
    return Pedestrians(**{f: np.concatenate([getattr(peds, f), getattr(vip, f)]) for f in PEDESTRIAN_FIELDS})
