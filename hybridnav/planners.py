"""The planner interface: :class:`Planner`, :class:`Observation`, :class:`Command`, and the registry.

Anything with ``reset(info)`` and ``act(obs) -> Command`` is a planner.
Planners are made by name with :func:`make_planner`: built-ins and
planners registered with :func:`register_planner`, planners that other
packages (hybridnav's ``baselines``, or a user's own) declare in the
``hybridnav.planners`` entry-point group, or ``"package.module:ClassName"``.
``"<global>+<local>"`` names a global planner that hands a local planner its
subgoals (e.g. ``"ompl+mpc"``): the global part is looked up as
``"<global>+"`` and called with the local planner.

A ``"package.module:Name"`` must be a class with ``reset`` and ``act``
methods, or a factory registered as a planner; anything else (``os:abort``,
``sys:exit``) is refused before it is called. Importing the module runs its
code: a planner name, like a protocol file that lists it, is trusted code.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hybridnav.settings import checked_init
from hybridnav.sim.maps import Map
from hybridnav.sim.robot import RobotConfig, wrap_angle

__all__ = [
    "Command",
    "EpisodeInfo",
    "Humans",
    "Observation",
    "Planner",
    "ReferencePlanner",
    "available_planners",
    "make_planner",
    "register_planner",
    "registered_factories",
]


@dataclass(frozen=True)
class Command:
    """A velocity command: linear ``v`` [m/s] and angular ``w`` [rad/s]."""

    v: float
    w: float


@dataclass(frozen=True)
class EpisodeInfo:
    """What a planner may know before an episode starts."""

    scenario: str
    task: str
    seed: int
    map: Map  # the static map (walls, pillars)
    goal: np.ndarray  # [m] the end goal
    dt: float  # [s] control period
    max_time: float  # [s] the episode's time limit
    robot: RobotConfig  # radius and command limits


@dataclass(frozen=True, eq=False)
class Humans:
    """The perceived dynamic agents (people and robots), one row each.

    ``kind`` and ``state`` hold :class:`~hybridnav.sim.pedestrians.PedType` and
    :class:`~hybridnav.sim.pedestrians.SocialState` values; ``id`` is stable
    over an episode.
    """

    pos: np.ndarray  # (N, 2) [m]
    vel: np.ndarray  # (N, 2) [m/s]
    radius: np.ndarray  # (N,) [m]
    kind: np.ndarray  # (N,)
    state: np.ndarray  # (N,)
    safety_distance: np.ndarray  # (N,) [m]
    id: np.ndarray  # (N,)

    def __len__(self) -> int:
        return len(self.pos)


@dataclass(frozen=True, eq=False)
class Observation:
    """What a planner sees at one step (world frame unless stated).

    Attributes:
        time: episode time [s].
        step: step index.
        robot_pose: ``(x, y, theta)`` [m, m, rad].
        robot_velocity: ``(v, w)`` [m/s, rad/s], the last applied command.
        robot_radius: [m].
        goal: the end goal ``(x, y)`` [m].
        subgoal: where the task wants the robot now ``(x, y)`` [m] (its own position: wait).
        flag: the task flag 0..5 (see :mod:`hybridnav.tasks`).
        lidar_ranges: ``(B,)`` [m].
        lidar_angles: ``(B,)`` beam angles relative to the heading [rad].
        lidar_range_max: [m].
        humans: the perceived agents: within perception range and in line of sight (walls and pillars hide them).
        vip: row of the VIP in ``humans``, or ``None``.
    """

    time: float
    step: int
    robot_pose: np.ndarray
    robot_velocity: np.ndarray
    robot_radius: float
    goal: np.ndarray
    subgoal: np.ndarray
    flag: int
    lidar_ranges: np.ndarray
    lidar_angles: np.ndarray
    lidar_range_max: float
    humans: Humans
    vip: int | None


@runtime_checkable
class Planner(Protocol):
    """A planner: told about the episode once, then asked for a command every step."""

    def reset(self, info: EpisodeInfo) -> None: ...

    def act(self, obs: Observation) -> Command: ...


@checked_init
@dataclass
class ReferencePlanner:
    """A simple built-in planner: turn towards the subgoal and drive; slow down and turn away near obstacles.

    Not a baseline of the paper: it exists so that everything runs before
    any learned or classical planner is installed.
    """

    turn_gain: float = 1.5  # [1/s] w = gain × heading error
    slow_distance: float = 1.0  # [m] front clearance below which it slows down
    stop_distance: float = 0.5  # [m] front clearance below which it turns on the spot
    front_deg: float = 35.0  # [deg] half-width of the "front" sector
    _limits: RobotConfig = field(default_factory=RobotConfig, repr=False)

    def reset(self, info: EpisodeInfo) -> None:
        self._limits = info.robot

    def act(self, obs: Observation) -> Command:
        x, y, theta = obs.robot_pose
        dx, dy = obs.subgoal[0] - x, obs.subgoal[1] - y
        if math.hypot(dx, dy) < 0.05:
            return Command(0.0, 0.0)
        error = float(wrap_angle(math.atan2(dy, dx) - theta))
        w = self.turn_gain * error
        front = np.abs(wrap_angle(obs.lidar_angles)) <= math.radians(self.front_deg)
        clearance = float(obs.lidar_ranges[front].min() - obs.robot_radius) if front.any() else math.inf
        v = self._limits.v_max * max(0.0, math.cos(error))
        if clearance < self.stop_distance:
            # Turn towards the side with more room.
            left = obs.lidar_ranges[(obs.lidar_angles % (2 * math.pi)) < math.pi].mean()
            right = obs.lidar_ranges[(obs.lidar_angles % (2 * math.pi)) >= math.pi].mean()
            return Command(0.0, self._limits.w_max * 0.5 * (1.0 if left >= right else -1.0))
        if clearance < self.slow_distance:
            v *= (clearance - self.stop_distance) / (self.slow_distance - self.stop_distance)
        return Command(v, w)


def _shipped_agent(name: str) -> Callable[..., Planner]:
    """A factory for a shipped semantic agent (imports torch only when called)."""

    def factory(**kwargs: Any) -> Planner:
        from hybridnav.agents.policy import SDRLPlanner

        return SDRLPlanner(agent=name, **kwargs)

    factory.__doc__ = f"The shipped agent {name!r} (hybridnav.agents.policy.SDRLPlanner)."
    return factory


_REGISTRY: dict[str, Callable[..., Planner]] = {
    "reference": ReferencePlanner,
    **{name: _shipped_agent(name) for name in ("sdrl-complete", "sdrl-safe", "sdrl-nosafe")},
}
_BUILTIN = frozenset(_REGISTRY)
ENTRY_POINT_GROUP = "hybridnav.planners"


def register_planner(name: str, factory: Callable[..., Planner], *, overwrite: bool = False) -> None:
    """Make ``make_planner(name, **kwargs)`` call ``factory(**kwargs)``."""
    if not overwrite and name in _REGISTRY:
        raise ValueError(f"planner {name!r} is already registered; pass overwrite=True to replace it")
    _REGISTRY[name] = factory


def registered_factories(name: str) -> dict[str, Callable[..., Planner]]:
    """The factories that :func:`register_planner` added and planner ``name`` is made from (``"a+b"``: of both).

    Built-in and entry-point planners are left out: a fresh process (a benchmark worker) knows those
    by itself; these it must be given (:func:`eval.runner.run_protocol` does).
    """
    if "+" in name and ":" not in name:
        outer, _, inner = name.partition("+")
        return registered_factories(outer + "+") | registered_factories(inner)
    own = name in _REGISTRY and name not in _BUILTIN and name not in _entry_points()
    return {name: _REGISTRY[name]} if own else {}


def _entry_points() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_planners() -> list[str]:
    """Names :func:`make_planner` knows (registered and entry points); ``"x+"`` names take ``"x+<local>"``."""
    return sorted(set(_REGISTRY) | set(_entry_points()))


def _factory(name: str) -> Callable[..., Planner]:
    if name in _REGISTRY:
        return _REGISTRY[name]
    eps = _entry_points()
    if name in eps:
        factory = eps[name].load()
        _REGISTRY[name] = factory
        return factory
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            found = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as err:
            hint = (
                "; the module must be importable: a file in the current folder (the hybridnav command looks "
                "there), next to your script, or in a folder on PYTHONPATH"
                if isinstance(err, ModuleNotFoundError)
                else ""
            )
            raise ValueError(f"planner {name!r}: cannot load {attr!r} from module {module!r}: {err}{hint}") from err
        # Checked before anything is called: a name must not run an arbitrary callable (os:abort, sys:exit).
        registered = found in _REGISTRY.values() or any(ep.value == name for ep in eps.values())
        is_class = isinstance(found, type) and all(callable(getattr(found, m, None)) for m in ("reset", "act"))
        if not (registered or is_class):
            what = "a class without reset and act methods" if isinstance(found, type) else f"a {type(found).__name__}"
            raise ValueError(
                f"planner {name!r} is {what}, not a planner; allowed: a class with reset(info) and act(obs) "
                f"methods, or a factory registered as a planner (register_planner, entry points)"
            )
        return found
    raise ValueError(f"planner {name!r} is unknown; allowed: {available_planners()} or 'package.module:ClassName'")


def make_planner(name: str, **kwargs: Any) -> Planner:
    """A planner by name (see the module docstring), constructed with ``kwargs``."""
    if "+" in name and ":" not in name:
        outer, _, inner = name.partition("+")
        return _factory(outer + "+")(local=make_planner(inner), **kwargs)
    planner = _factory(name)(**kwargs)
    if not isinstance(planner, Planner):
        raise ValueError(f"planner {name!r} does not have reset(info) and act(obs) methods")
    return planner
