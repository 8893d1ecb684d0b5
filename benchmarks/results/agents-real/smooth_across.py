"""One-off (issue 31): turn flips of planners from several stores on the episodes they share, and the first
planner's time to goal and jerk_w against each other's on the episodes both finished.

    python benchmarks/results/agents-real/smooth_across.py runs/agents-real-hybrid-rev:hybrid-rev@real \
        runs/agents-real-mpc50:mpc,mpc-rev --episodes 50
"""

import argparse
import statistics
from pathlib import Path

from eval.metrics import turn_flips
from eval.store import Store

parser = argparse.ArgumentParser()
parser.add_argument("specs", nargs="+", help="STORE:planner[,planner...]")
parser.add_argument("--episodes", type=int, default=10**9, help="the first N episodes per cell")
args = parser.parse_args()
by, flips, names = {}, {}, []
for spec in args.specs:
    path, planners = spec.split(":")
    names += planners.split(",")
    with Store.open(Path(path)) as store:
        for r in store.rows():
            if r["planner"] in planners.split(",") and r["episode"] < args.episodes:
                key = (r["planner"], r["cell"], r["episode"])
                by[key], flips[key] = r, turn_flips(store.trajectory(r["key"]))
shared = set.intersection(*({k[1:] for k in by if k[0] == p} for p in names))
print(len(shared), "shared episodes")
for p in names:
    values = [flips[(p, *k)] for k in shared if flips[(p, *k)] == flips[(p, *k)]]
    wins = sum(by[(p, *k)]["outcome"] == "success" for k in shared)
    print(f"{p}: turn flips {100 * statistics.fmean(values):.2f} % ({len(values)} episodes), {wins} successes")
first = names[0]
for other in names[1:]:
    both = [k for k in shared if by[(first, *k)]["outcome"] == by[(other, *k)]["outcome"] == "success"]

    def mean(p, metric, keys=both):
        return statistics.fmean(by[(p, *k)][metric] for k in keys)

    ttg = f"{mean(first, 'time_to_goal'):.2f} against {mean(other, 'time_to_goal'):.2f} s"
    jerk = mean(first, "jerk_w") / mean(other, "jerk_w")
    print(f"{first} against {other}: {len(both)} both finished, time to goal {ttg}, jerk_w {jerk:.2f} ×")
