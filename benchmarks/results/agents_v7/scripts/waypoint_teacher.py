"""The reference planner heading for the waypoint the agents see (``hybridnav.sim.routing.Waypoints``, the farthest
route corner in clear view) instead of the OMPL path's point 1.75 m ahead (``ompl+reference``), on the indoor
cell's first 30 validation episodes; outcomes counted:

    .venv/bin/python benchmarks/results/agents_v7/scripts/waypoint_teacher.py
"""

import collections
import dataclasses

import torch

from hybridnav import run_episode
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.planners import ReferencePlanner, make_planner
from hybridnav.sim.routing import Waypoints


class WaypointReference(ReferencePlanner):
    """The reference planner driving to the agents' waypoint."""

    def reset(self, info):
        super().reset(info)
        self.waypoints = Waypoints(info.map, info.robot.radius)

    def act(self, obs):
        return super().act(dataclasses.replace(obs, subgoal=self.waypoints(obs.robot_pose[:2], obs.subgoal)))


torch.set_num_threads(1)
indoor = next(c for c in HELD_OUT if c.label == "indoor")
for name, planner in (("reference on the agents' waypoints", WaypointReference()), ("ompl+reference", None)):
    planner = planner or make_planner(name)
    outcomes = collections.Counter(
        run_episode(indoor.make(VALIDATION_SEED_OFFSET + k), planner).outcome for k in range(30)
    )
    print(name, dict(outcomes), flush=True)
