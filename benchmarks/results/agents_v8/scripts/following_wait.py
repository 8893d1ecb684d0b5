"""The following task with the VIP waiting only farther out (``TaskConfig.vip_wait_margin``), on validation seeds.

    python benchmarks/results/agents_v8/scripts/following_wait.py PLANNER [--margins 0,0.5] [--episodes 100]
        [--held-out] [--settings JSON]

Runs ``PLANNER`` (a ``make_planner`` name) on ``--episodes`` following episodes in the random scenario with 20
people (the agents benchmark's following cell), seeds from ``VALIDATION_SEED_OFFSET`` (disjoint from the
benchmark's) or, with ``--held-out``, the benchmark's own episodes (``eval/protocols/agents.toml``'s following
cell: its seeds and time limit), once per margin: the same episodes, paired. One JSON line per margin: the
outcomes, and each episode's success in order (``successes``, for a paired test). ``--settings``: the planner's
settings, a JSON object of ``make_planner`` keyword arguments (``'{"lookahead": 0}'``). § 9 of the README.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

from eval import protocol
from hybridnav import scenarios
from hybridnav.agents.train import VALIDATION_SEED_OFFSET
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner
from hybridnav.tasks import TaskConfig

HELD_OUT_CELL = "following-random"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("planner")
    parser.add_argument("--margins", default="0,0.5", help="TaskConfig.vip_wait_margin values [m]")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--held-out", action="store_true", help="agents.toml's following episodes")
    parser.add_argument("--settings", type=json.loads, default={}, help="make_planner keyword arguments (JSON)")
    args = parser.parse_args()
    planner = make_planner(args.planner, **args.settings)
    agents = protocol.load(protocol.builtin_path("agents"))
    cell = next(c for c in agents.cells if c.label == HELD_OUT_CELL)
    for margin in (float(m) for m in args.margins.split(",")):
        config = TaskConfig(vip_wait_margin=margin)
        outcomes, successes = Counter(), []
        for i in range(args.episodes):
            if args.held_out:
                seed = protocol.episode_seed(agents.base_seed, cell.label, i)
                sc = scenarios.make(cell.scenario, seed, task_config=config, **cell.scenario_kwargs())
            else:
                sc = scenarios.make(
                    "random", VALIDATION_SEED_OFFSET + i, task="following", n_pedestrians=20, task_config=config
                )
            result = run_episode(sc, planner, agents.timeout)  # the benchmark's time limit (the paper's 3 min)
            outcomes[result.outcome] += 1
            successes.append(result.outcome == "success")
        line = {
            "planner": args.planner,
            "settings": args.settings,
            "vip_wait_margin": margin,
            "episodes": args.episodes,
        }
        line |= {"seeds": "held-out" if args.held_out else "validation", **outcomes}
        line["success"] = sum(successes) / len(successes)
        line["successes"] = "".join("1" if s else "0" for s in successes)  # per episode, for pairing
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
