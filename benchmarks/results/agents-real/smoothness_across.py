"""One-off (issue 31): smoothness of a planner in one store against planners of another, on shared episodes.

    python benchmarks/results/agents-real/smoothness_across.py runs/agents-real-hybrid-ipopt hybrid-ipopt@real \
        runs/ablation-real hybrid@real,mpc,sdrl-complete@real.seed1 --episodes 20

Each planner's turn flips (eval.metrics.turn_flips, mean share of steps) and successes over the first
``--episodes`` per cell that the first planner ran; then, on the episodes both finished, the first planner's
time to goal and jerk_w against each other's.
"""

import argparse
import statistics
from pathlib import Path

from eval.metrics import turn_flips
from eval.store import Store

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("planner")
parser.add_argument("other_run", type=Path)
parser.add_argument("against")
parser.add_argument("--episodes", type=int, required=True)
args = parser.parse_args()
by, flips = {}, {}
for path, planners in ((args.run, [args.planner]), (args.other_run, args.against.split(","))):
    with Store.open(path) as store:
        for r in store.rows():
            if r["planner"] in planners and r["episode"] < args.episodes:
                key = (r["planner"], r["cell"], r["episode"])
                by[key], flips[key] = r, turn_flips(store.trajectory(r["key"]))
names = [args.planner, *args.against.split(",")]
shared = {k[1:] for k in by if k[0] == args.planner}
for p in names:
    values = [flips[(p, *k)] for k in shared if (p, *k) in flips and flips[(p, *k)] == flips[(p, *k)]]
    wins = sum(by[(p, *k)]["outcome"] == "success" for k in shared if (p, *k) in by)
    print(f"{p}: {len(values)} episodes, turn flips {100 * statistics.fmean(values):.2f} %, {wins} successes")
for other in names[1:]:
    both = [
        k
        for k in shared
        if by[(args.planner, *k)]["outcome"] == "success" and by.get((other, *k), {}).get("outcome") == "success"
    ]

    def mean(p, metric, keys=both):
        return statistics.fmean(by[(p, *k)][metric] for k in keys)

    ttg = f"{mean(args.planner, 'time_to_goal'):.2f} against {mean(other, 'time_to_goal'):.2f} s"
    jerk = mean(args.planner, "jerk_w") / mean(other, "jerk_w")
    print(f"{args.planner} against {other}: {len(both)} both finished, time to goal {ttg}, jerk_w {jerk:.2f} ×")
