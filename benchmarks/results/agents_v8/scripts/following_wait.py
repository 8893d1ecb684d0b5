"""The following task with the VIP waiting only farther out (``TaskConfig.vip_wait_margin``), on validation seeds.

    python benchmarks/results/agents_v8/scripts/following_wait.py PLANNER [--margins 0,0.5] [--episodes 100]

Runs ``PLANNER`` (a ``make_planner`` name) on ``--episodes`` following episodes in the random scenario with 20
people (the agents benchmark's following cell), seeds from ``VALIDATION_SEED_OFFSET`` (disjoint from the
benchmark's), once per margin: the same episodes, paired. One JSON line per margin: the outcomes, and each
episode's success in order (``successes``, for a paired test). § 9 of the README.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

from hybridnav import scenarios
from hybridnav.agents.train import VALIDATION_SEED_OFFSET
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner
from hybridnav.tasks import TaskConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("planner")
    parser.add_argument("--margins", default="0,0.5", help="TaskConfig.vip_wait_margin values [m]")
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    planner = make_planner(args.planner)
    for margin in (float(m) for m in args.margins.split(",")):
        config = TaskConfig(vip_wait_margin=margin)
        outcomes, successes = Counter(), []
        for i in range(args.episodes):
            seed = VALIDATION_SEED_OFFSET + i
            sc = scenarios.make("random", seed, task="following", n_pedestrians=20, task_config=config)
            result = run_episode(sc, planner)
            outcomes[result.outcome] += 1
            successes.append(result.outcome == "success")
        line = {"planner": args.planner, "vip_wait_margin": margin, "episodes": args.episodes, **outcomes}
        line["success"] = sum(successes) / len(successes)
        line["successes"] = "".join("1" if s else "0" for s in successes)  # per episode, for pairing
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
