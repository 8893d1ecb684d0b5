"""The hybrid: a learned policy proposes, the MPC disposes (``sdrl+<local>``, e.g. ``sdrl+mpc``).

Each step the agent (a shipped one by name, or an agent file) decides on a command, as it would drive alone,
and the local planner, an :class:`~baselines.mpc.MPCPlanner`, is handed that command as its
:class:`~baselines.mpc.Reference`: its first ``reference_steps`` commands are pulled towards the agent's
(``weight`` × each axis' squared error over the robot's limit on it) beside its own progress, heading and
smoothness terms, while its keep-out constraints on the tracked people, the walls and the pillars stay
as they are. Where the agent's command is safe, the MPC follows it; where it is not, the MPC's
constraints win, and the MPC's collision check and fallback guard every command as they guard its own.
The agent's own check (its lookahead) is off by default: the MPC is the safety layer.

With ``patience`` > 0 the MPC leads and the agent pulls only where the MPC stalls: once the robot has
moved less than a quarter of what its top speed would cover in ``patience`` seconds (and is not within
1 m of the task's subgoal, where it waits or arrives), the agent's command is the reference for the next
``patience`` seconds. The MPC alone is stuck at walls it cannot see round, where the agent
follows its route's corners; elsewhere the MPC keeps its own plan.

With ``route`` (the default), the MPC heads where the agent heads: an agent that sees the next waypoint of a
route on the map in place of a subgoal that walls hide (``waypoints`` in its metadata, as every shipped agent
does; :class:`~hybridnav.sim.routing.Waypoints`) hands that waypoint to the MPC as its subgoal. The MPC alone
aims straight at the subgoal and stalls behind the walls in between, where the agent turns at the route's
corners; an agent without waypoints leaves the subgoal as it is.

Made by name, the hybrid's MPC rescues its real-time iterates that reverse the turn
(:attr:`HybridPlanner.LOCAL_DEFAULTS`: ``rescue_reversal`` 0.01 rad/s, where the MPC alone has none): the
real-time iteration can swing the turn rate left and right around the converged plan, which ipopt's solve at
those steps gives; ``local = { rescue_reversal = ... }`` overrides it (``inf``: off, as the MPC alone).
What it changes is measured in docs/results.md, "The hybrid".

``make_planner("sdrl+mpc", agent="sdrl-safe", weight=5.0, local={"solver": "rti"})``; behind OMPL's path:
``ompl+sdrl+mpc``; in a protocol: ``{ name = "sdrl+mpc", label = "hybrid-w5", weight = 5 }``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

from baselines.mpc import MPCPlanner, Reference
from hybridnav.interface import Command, EpisodeInfo, Observation, Planner
from hybridnav.settings import boolean, instance, number, validate

__all__ = ["HybridPlanner"]


class HybridPlanner:
    """``sdrl+<local>``: the agent's command as the local MPC's reference (see the module docstring).

    Args:
        local: the MPC that disposes (``make_planner`` builds it from ``local = {...}``).
        agent: a shipped agent's name (``sdrl-complete``, ...) or the path of an agent's files.
        weight: how hard the agent's command pulls the MPC's first commands (0: the MPC alone).
        lookahead: the agent's own check, as :class:`~hybridnav.agents.policy.SDRLPlanner` takes it (0: off).
        patience: [s] how long the MPC may stall before the agent pulls, and for how long it then pulls
            (0: the agent pulls at every step).
        route: the MPC's subgoal is the agent's waypoint, where the agent has one (``False``: the task's subgoal).
    """

    LOCAL_DEFAULTS: ClassVar[Mapping[str, Mapping[str, Any]]] = {"mpc": {"rescue_reversal": 0.01}}
    """Settings :func:`~hybridnav.planners.make_planner` gives the local planner of that name (``local`` overrides)."""
    STALL_PROGRESS = 0.25  # of the distance the top speed covers in ``patience``: moving less is a stall
    STALL_NEAR = 1.0  # [m] within this of the subgoal the robot waits or arrives: no stall

    def __init__(
        self,
        local: Planner,
        agent: str | Path = "sdrl-complete",
        weight: float = 3.0,
        lookahead: float | dict[str, Any] = 0.0,
        patience: float = 0.0,
        route: bool = True,
    ) -> None:
        from hybridnav.agents.policy import SDRLPlanner  # torch: only where a hybrid is made

        self.local = validate("HybridPlanner.local", local, instance(MPCPlanner))
        self.weight = float(validate("HybridPlanner.weight", weight, number(ge=0)))
        self.patience = float(validate("HybridPlanner.patience", patience, number(ge=0)))
        self.route = validate("HybridPlanner.route", route, boolean())
        self.policy = SDRLPlanner(agent=agent, lookahead=lookahead)
        self._poses: deque[tuple[float, float, float]] = deque()  # (time, x, y) over the last patience s
        self._pull_until = -math.inf
        self._v_max = 0.0

    def reset(self, info: EpisodeInfo) -> None:
        self.policy.reset(info)
        self.local.reference = None
        self.local.reset(info)
        self._poses.clear()
        self._pull_until = -math.inf
        self._v_max = info.robot.v_max

    def act(self, obs: Observation) -> Command:
        command = self.policy.act(obs)  # every step, so that the agent's held action and history stay its own
        self.local.reference = Reference(command, self.weight) if self._pulls(obs) else None
        if self.route and self.policy.waypoints:  # the waypoint the agent heads for (the subgoal in clear view)
            obs = dataclasses.replace(obs, subgoal=self.policy.encoder.subgoal)
        return self.local.act(obs)

    def _pulls(self, obs: Observation) -> bool:
        """Whether the agent's command is the MPC's reference at this step (always, without ``patience``)."""
        if self.patience == 0:
            return True
        x, y = float(obs.robot_pose[0]), float(obs.robot_pose[1])
        self._poses.append((obs.time, x, y))
        while len(self._poses) > 1 and obs.time - self._poses[1][0] >= self.patience:
            self._poses.popleft()  # keep the newest sample at least patience old
        then, x0, y0 = self._poses[0]
        stalled = (
            obs.time - then >= self.patience
            and math.dist(obs.subgoal, (x, y)) > self.STALL_NEAR
            and math.hypot(x - x0, y - y0) < self.STALL_PROGRESS * self._v_max * self.patience
        )
        if stalled:
            self._pull_until = obs.time + self.patience
        return obs.time < self._pull_until
