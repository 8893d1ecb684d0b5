"""The semantic DRL agents: observation encoder, reward (here), gymnasium env, network and training (submodules).

>>> from hybridnav.agents import ObservationEncoder, Reward
>>> ObservationEncoder("complete").size
504

The names below are loaded on first use, so that ``python -m
hybridnav.agents.observation`` and the submodules that need gymnasium or
torch import only what they use.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["OBS_SIZE", "TERMS", "VARIANTS", "ObservationEncoder", "Reward", "RewardConfig", "index_table"]

_HOME = {
    "OBS_SIZE": "observation",
    "VARIANTS": "observation",
    "ObservationEncoder": "observation",
    "index_table": "observation",
    "TERMS": "reward",
    "Reward": "reward",
    "RewardConfig": "reward",
}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f"hybridnav.agents.{_HOME[name]}"), name)
    raise AttributeError(f"module 'hybridnav.agents' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
