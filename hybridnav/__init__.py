"""hybridnav: crowd navigation for mobile service robots.

>>> from hybridnav import scenarios, run_episode
>>> from hybridnav.planners import make_planner
>>> res = run_episode(scenarios.make("random", seed=3), make_planner("reference"))

The names below are loaded on first use, so that importing a low module
(``import hybridnav.sim.geometry``) imports nothing above it. The agents'
gymnasium environment ``hybridnav/Crowd-v0`` is registered by
:mod:`hybridnav.agents.env`, and by ``import hybridnav`` where gymnasium is
already imported (``import gymnasium, hybridnav``): this package never
imports gymnasium itself.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

__all__ = ["EpisodeResult", "register_env", "run_episode", "scenarios"]
__version__ = "0.1.0"

_HOME = {"scenarios": "hybridnav.scenarios", "EpisodeResult": "hybridnav.episode", "run_episode": "hybridnav.episode"}
ENV_ID = "hybridnav/Crowd-v0"


def __getattr__(name: str) -> Any:
    if name in _HOME:
        module = importlib.import_module(_HOME[name])
        return module if module.__name__.endswith("." + name) else getattr(module, name)
    raise AttributeError(f"module 'hybridnav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def register_env() -> None:
    """Register the agents' environment with gymnasium as :data:`ENV_ID` (once; gymnasium must be importable)."""
    gymnasium = importlib.import_module("gymnasium")
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="hybridnav.agents.env:CrowdEnv",
            # The env's own time limit: MAX_TIME = 180 s at dt = 0.1 s (Episode ends with "timeout" at the same step).
            max_episode_steps=1800,
        )


if sys.modules.get("gymnasium") is not None:
    register_env()
