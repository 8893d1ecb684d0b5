"""Who walks into the robot: the person each collision of an agent is with, against who comes near it at all.

    .venv/bin/python benchmarks/results/agents_v8/scripts/collision_partners.py [--planner sdrl-complete] \
        [--episodes 360] > benchmarks/results/agents_v8/collision_partners.jsonl

Runs ``--planner`` (a ``make_planner`` name; the agents with their lookahead) on validation episodes (seeds from
``VALIDATION_SEED_OFFSET``, disjoint from the benchmark's), the ``HELD_OUT`` cells in turn — the episodes of
``lookahead_sweep.py``'s lines. One JSON line per collision with a person: the cell, the episode, that person's
social state and type when it hit, whether it had noticed the robot then (``AwarenessState.memory`` > 0) or at
any step of the last ``--window`` seconds, whether its waypoint changed in that window, and the robot's speed.
The last line, ``"exposure"``: per social state, the person-steps within ``NEAR`` of the robot (body gap) over
all episodes, what the collisions' states are to be compared with. The committed lines were run before
``TaskConfig.vip_wait_margin`` became 0.2 m (2026-12-20): their 60 following episodes had the VIP wait at 4 m.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter

import numpy as np
import torch

from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner
from hybridnav.sim.pedestrians import PedType, SocialState

NEAR = 1.0  # [m] body gap within which a person counts as near the robot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planner", default="sdrl-complete")
    parser.add_argument("--episodes", type=int, default=360, help="episodes, the cells in turn")
    parser.add_argument("--window", type=float, default=3.0, help="[s] before the collision")
    args = parser.parse_args()
    torch.set_num_threads(1)
    planner = make_planner(args.planner)
    exposure: Counter[str] = Counter()
    for k in range(args.episodes):
        condition = HELD_OUT[k % len(HELD_OUT)]
        scenario = condition.make(VALIDATION_SEED_OFFSET + k)
        reach = scenario.params.world.robot.radius + scenario.pedestrians.radius + NEAR
        frames = []

        def on_step(episode, frames=frames, reach=reach):
            w = episode.world
            gap = np.linalg.norm(w.peds.pos - w.robot.position, axis=1) - reach
            noticed = w.awareness.memory > 0 if w.awareness is not None else np.zeros(len(gap), bool)
            frames.append((w.peds.state.copy(), w.peds.goal.copy(), noticed, gap, float(w.robot.v)))
            exposure.update(SocialState(s).name.lower() for s in w.peds.state[gap < 0])

        result = run_episode(scenario, planner, on_step=on_step)
        hit = re.search(r"pedestrian (\d+)", result.reason) if result.outcome == "collision" else None
        if hit is None:  # no collision, or one with a wall or obstacle
            continue
        j = int(hit.group(1))
        state, goal, noticed, _, robot_v = frames[-1]
        window = frames[-1 - round(args.window / scenario.params.world.dt) :]
        line = {
            "cell": condition.label,
            "episode": k,
            "state": SocialState(state[j]).name.lower(),
            "kind": PedType(scenario.pedestrians.kind[j]).name.lower(),
            "vip": j == scenario.vip,
            "noticed": bool(noticed[j]),
            "noticed_in_window": any(bool(f[2][j]) for f in window),
            "waypoint_changed": any(bool(np.any(f[1][j] != goal[j])) for f in window),
            "robot_speed": robot_v,
        }
        print(json.dumps(line), flush=True)
    print(json.dumps({"exposure": dict(exposure.most_common()), "near": NEAR, "episodes": args.episodes}), flush=True)


if __name__ == "__main__":
    main()
