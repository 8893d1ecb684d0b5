"""SDRL_raw: the paper's DRL baseline without semantic inputs.

The same network, budget, seeds and curriculum as the semantic agents
(``hybridnav train --agent raw``), seeing only time, task flag, lidar and
the goal: the human and robot-obstacle blocks and the VIP block are masked
(:mod:`hybridnav.agents.observation`, variant ``raw``).
"""

from __future__ import annotations

from hybridnav.agents.policy import shipped_agent

__all__ = ["RawDRLPlanner", "RawDRLRealPlanner"]

RawDRLPlanner = shipped_agent("sdrl-raw")
"""The shipped ``sdrl-raw`` agent as a planner (``make_planner("sdrl-raw")``)."""
RawDRLRealPlanner = shipped_agent("sdrl-raw@real")
"""The fourth generation's ``sdrl-raw@real``, trained among people as they really move
(``make_planner("sdrl-raw@real")``)."""
