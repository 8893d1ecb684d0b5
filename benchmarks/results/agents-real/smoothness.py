"""Smoothness and time of planners against one another on the episodes both finished, from a results store.

    python benchmarks/results/agents-real/smoothness.py runs/ablation-real --planner hybrid@real \
        --against mpc,sdrl-complete@real.seed1 [--episodes 200]

For each pair: the episodes (cell, index) both succeeded in, each one's mean time to goal and jerk_w (the
store's metrics) and the share of steps whose turn rate changes sign (eval.metrics.turn_flips, from the stored
trajectories); and each planner's turn flips over all its episodes.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from eval.metrics import turn_flips
from eval.store import Store


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--planner", required=True)
    parser.add_argument("--against", required=True)
    parser.add_argument("--episodes", type=int, default=None)
    args = parser.parse_args()
    planners = [args.planner, *args.against.split(",")]
    with Store.open(args.run) as store:
        rows = [r for r in store.rows() if r["planner"] in planners]
        if args.episodes is not None:
            rows = [r for r in rows if r["episode"] < args.episodes]
        by = {(r["planner"], r["cell"], r["episode"]): r for r in rows}
        flips = {key: turn_flips(store.trajectory(r["key"])) for key, r in by.items()}
    print("| planner | episodes | turn flips (mean share of steps) |\n|---|---|---|")
    for p in planners:
        values = [f for (q, *_), f in flips.items() if q == p and f == f]
        print(f"| {p} | {len(values)} | {100 * statistics.fmean(values):.2f} % |")
    print(
        f"\n| {args.planner} against | both finished | time to goal [s] | jerk_w | turn flips |\n|---|---|---|---|---|"
    )
    for other in planners[1:]:
        both = [
            k[1:]
            for k, r in by.items()
            if k[0] == args.planner and r["outcome"] == "success"
            and by.get((other, *k[1:]), {}).get("outcome") == "success"
        ]  # fmt: skip

        def mean(p: str, metric: str, keys=both) -> float:
            return statistics.fmean(by[(p, *k)][metric] for k in keys)

        print(
            f"| {other} | {len(both)} | {mean(args.planner, 'time_to_goal'):.2f} against {mean(other, 'time_to_goal'):.2f}"
            f" | {mean(args.planner, 'jerk_w') / mean(other, 'jerk_w'):.2f} ×"
            f" | {100 * statistics.fmean(flips[(args.planner, *k)] for k in both):.2f} % against"
            f" {100 * statistics.fmean(flips[(other, *k)] for k in both):.2f} % |"
        )


if __name__ == "__main__":
    main()
