"""The planner registry and the built-in reference planner.

Planners are made by name with :func:`make_planner`: the built-in
``"reference"``, planners registered with :func:`register_planner`, planners
that packages declare in the ``hybridnav.planners`` entry-point group (the
shipped agents from :mod:`hybridnav.agents.policy`, the ``baselines``, or a
user's own), or ``"package.module:ClassName"``. ``"<global>+<local>"`` names
a global planner that hands a local planner its subgoals (e.g.
``"ompl+mpc"``, ``"ompl+my_planners:MyPlanner"``): the global part, a name before the first ``+``, is looked
up as ``"<global>+"`` and called with the local planner, which is any planner name this function takes
(a registered name, a composition, a ``"package.module:ClassName"``); ``local={...}`` gives the local
planner its settings (``make_planner("ompl+mpc", local={"solver": "rti"}, waypoint_distance=2.0)``: the MPC's
solver, how far along the global planner's path its waypoint lies). The registry imports nothing above the planner
interface: every shipped planner comes in through its entry point.

A ``"package.module:Name"`` must be a class with ``reset`` and ``act``
methods, or a factory registered as a planner; anything else (``os:abort``,
``sys:exit``) is refused before it is called. Importing the module runs its
code: a planner name, like a protocol file that lists it, is trusted code.

The interface itself lives in :mod:`hybridnav.interface`; its names are
re-exported here because the README's "Writing a planner" imports them from
this module next to :func:`make_planner`.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any

import numpy as np

from hybridnav.interface import Command, EpisodeInfo, Humans, Observation, Planner
from hybridnav.settings import Rule, SettingError, checked_init, number, setting
from hybridnav.sim.robot import RobotConfig, wrap_angle

__all__ = [
    "Command",
    "EpisodeInfo",
    "Humans",
    "Observation",
    "Planner",
    "ReferencePlanner",
    "available_planners",
    "composition",
    "make_planner",
    "register_planner",
    "registered_factories",
]


@checked_init(rules=[Rule("slow_distance", "> stop_distance", lambda p: p.slow_distance > p.stop_distance)])
@dataclass
class ReferencePlanner:
    """A simple built-in planner: turn towards the subgoal and drive; slow down and turn away near obstacles.

    Not a baseline of the paper: it exists so that everything runs before
    any learned or classical planner is installed. It drives at the robot's
    ``v_max`` and turns on the spot at half its ``w_max`` (``EpisodeInfo.robot``);
    where the robot brakes at a finite ``a_max``, the slow-down zone reaches
    at least ``v_max² / a_max`` beyond ``stop_distance``, so that slowing down
    as it demands is a deceleration the robot has.
    """

    turn_gain: float = setting(1.5, unit="1/s", check=number(gt=0), doc="w = gain × heading error")
    slow_distance: float = setting(1.0, unit="m", check=number(gt=0), doc="front clearance below which it slows down")
    stop_distance: float = setting(
        0.5, unit="m", check=number(ge=0), doc="front clearance below which it turns on the spot"
    )
    front_deg: float = setting(35.0, unit="deg", check=number(gt=0, le=180), doc='half-width of the "front" sector')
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
        # Following the linear slow-down from v_max takes v_max² / (its length) of deceleration.
        slow = max(self.slow_distance, self.stop_distance + self._limits.v_max**2 / self._limits.a_max)
        if clearance < slow:
            v *= (clearance - self.stop_distance) / (slow - self.stop_distance)
        return Command(v, w)


_REGISTRY: dict[str, Callable[..., Planner]] = {"reference": ReferencePlanner}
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
    outer, inner = composition(name)
    if inner:  # "a+b" (but not the global planner "a+" itself)
        return registered_factories(outer + "+") | registered_factories(inner)
    own = name in _REGISTRY and name not in _BUILTIN and name not in _entry_points()
    return {name: _REGISTRY[name]} if own else {}


def composition(name: str) -> tuple[str, str]:
    """``(global, local)`` of a composition ``"<global>+<local>"``, else ``(name, "")``.

    The global part is a name (no ``:``) before the first ``+``; the local part is any planner name, a
    ``"package.module:ClassName"`` too (a module path has no ``+``, so the first one separates them).
    """
    outer, plus, inner = name.partition("+")
    return (outer, inner) if plus and inner and ":" not in outer else (name, "")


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
    """A planner by name (see the module docstring), constructed with ``kwargs``.

    For ``"<global>+<local>"``, ``kwargs`` go to the global planner but ``local``, a mapping of the local
    planner's settings, over the defaults the global planner's factory sets for a local planner of that name (its
    ``LOCAL_DEFAULTS``, a mapping of local names to settings, where it has one).
    """
    outer, inner = composition(name)
    if inner:
        local = kwargs.pop("local", {})
        if not isinstance(local, Mapping):
            raise SettingError(
                f"planner {name!r}: setting 'local' = {local!r} is invalid; allowed: a table of settings of the "
                f'local planner {inner!r} (e.g. local = {{ solver = "ipopt" }})'
            )
        factory = _factory(outer + "+")
        # A global planner may set defaults of the local planners it names (HybridPlanner.LOCAL_DEFAULTS); local
        # overrides them.
        defaults = getattr(factory, "LOCAL_DEFAULTS", {}).get(inner, {})
        return factory(local=make_planner(inner, **({**defaults, **local})), **kwargs)
    planner = _factory(name)(**kwargs)
    if not isinstance(planner, Planner):
        raise ValueError(f"planner {name!r} does not have reset(info) and act(obs) methods")
    return planner
