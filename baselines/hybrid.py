"""The hybrid: a learned policy proposes, the MPC disposes (``sdrl+<local>``, e.g. ``sdrl+mpc``).

Each step the agent (a shipped one by name, or an agent file) decides on a command, as it would drive alone,
and the local planner, an :class:`~baselines.mpc.MPCPlanner`, is handed that command as its
:class:`~baselines.mpc.Reference`: its first ``reference_steps`` commands are pulled towards the agent's
(``weight`` × each axis' squared error over the robot's limit on it) beside its own progress, heading and
smoothness terms, while its keep-out constraints on the tracked people, the walls and the pillars stay
as they are. Where the agent's command is safe, the MPC follows it; where it is not, the MPC's
constraints win, and the MPC's collision check and fallback guard every command as they guard its own.
The agent's own check (its lookahead) is off by default: the MPC is the safety layer.

``make_planner("sdrl+mpc", agent="sdrl-safe", weight=5.0, local={"solver": "rti"})``; behind OMPL's path:
``ompl+sdrl+mpc``; in a protocol: ``{ name = "sdrl+mpc", label = "hybrid-w5", weight = 5 }``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from baselines.mpc import MPCPlanner, Reference
from hybridnav.interface import Command, EpisodeInfo, Observation, Planner
from hybridnav.settings import instance, number, validate

__all__ = ["HybridPlanner"]


class HybridPlanner:
    """``sdrl+<local>``: the agent's command as the local MPC's reference (see the module docstring).

    Args:
        local: the MPC that disposes (``make_planner`` builds it from ``local = {...}``).
        agent: a shipped agent's name (``sdrl-complete``, ...) or the path of an agent's files.
        weight: how hard the agent's command pulls the MPC's first commands (0: the MPC alone).
        lookahead: the agent's own check, as :class:`~hybridnav.agents.policy.SDRLPlanner` takes it (0: off).
    """

    def __init__(
        self,
        local: Planner,
        agent: str | Path = "sdrl-complete",
        weight: float = 10.0,
        lookahead: float | dict[str, Any] = 0.0,
    ) -> None:
        from hybridnav.agents.policy import SDRLPlanner  # torch: only where a hybrid is made

        self.local = validate("HybridPlanner.local", local, instance(MPCPlanner))
        self.weight = float(validate("HybridPlanner.weight", weight, number(ge=0)))
        self.policy = SDRLPlanner(agent=agent, lookahead=lookahead)

    def reset(self, info: EpisodeInfo) -> None:
        self.policy.reset(info)
        self.local.reference = None
        self.local.reset(info)

    def act(self, obs: Observation) -> Command:
        self.local.reference = Reference(self.policy.act(obs), self.weight)
        return self.local.act(obs)
