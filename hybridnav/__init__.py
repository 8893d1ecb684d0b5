"""hybridnav: crowd navigation for mobile service robots.

>>> from hybridnav import scenarios, run_episode
>>> from hybridnav.planners import make_planner
>>> res = run_episode(scenarios.make("random", seed=3), make_planner("reference"))

The names below are loaded on first use, so that importing a low module
(``import hybridnav.sim.geometry``) imports nothing above it: not gymnasium,
whose environment ``hybridnav/Crowd-v0`` is registered by importing
:mod:`hybridnav.agents.env`.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["EpisodeResult", "run_episode", "scenarios"]
__version__ = "0.1.0"

_HOME = {"scenarios": "hybridnav.scenarios", "EpisodeResult": "hybridnav.episode", "run_episode": "hybridnav.episode"}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        module = importlib.import_module(_HOME[name])
        return module if module.__name__.endswith("." + name) else getattr(module, name)
    raise AttributeError(f"module 'hybridnav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
