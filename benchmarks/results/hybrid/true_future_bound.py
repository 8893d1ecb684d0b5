"""One-off (issue 31): the hybrid and its parts against the agents' check given people's true future.

    python benchmarks/results/hybrid/true_future_bound.py benchmarks/hybrid_design_bound_2026-12-25.jsonl

The bound is ``oracle_check.py oracle``'s record (agents_v8 § 13, in history at c77f68fbb46c): the shipped
``sdrl-complete`` whose check is fed the people's true paths, on the paper world's validation episodes (episode
``k``: condition ``k mod 6``, seed 1,100,000 + k), the same episodes ``benchmarks/hybrid_design.py`` runs. Per
condition: each planner's successes, the oracle's, and the share of the gap between the better part and the
oracle that the hybrid closes; the agent's outcomes are checked against the record's ``shipped`` mode.
"""

import json
import subprocess
import sys

from eval.stats import mcnemar_exact

record = subprocess.run(
    ["git", "show", "c77f68fbb46c:benchmarks/results/agents_v8/oracle_check.jsonl"],
    capture_output=True,
    text=True,
    check=True,
).stdout
oracle = {(r["mode"], r["episode"]): r["outcome"] == "success" for r in map(json.loads, record.splitlines())}
rows = [json.loads(line) for line in open(sys.argv[1])]
got = {(r["planner"], r["index"]): r["outcome"] == "success" for r in rows}
condition = {r["index"]: r["condition"] for r in rows}
parts, hybrid = ("mpc", "sdrl-complete"), "sdrl+mpc"
episodes = sorted({k for _, k in got if all((p, k) in got for p in (*parts, hybrid))})
same = sum(got["sdrl-complete", k] == oracle["shipped", k] for k in episodes)
print(f"{len(episodes)} episodes; sdrl-complete as the record's shipped mode in {same}")
print("| condition | episodes | MPC | sdrl-complete | sdrl+mpc | the true future | gap closed by sdrl+mpc |")
print("|---|---|---|---|---|---|---|")
for c in dict.fromkeys(condition[k] for k in episodes):
    ks = [k for k in episodes if condition[k] == c]
    n = {p: sum(got[p, k] for k in ks) for p in (*parts, hybrid)}
    bound, best = sum(oracle["oracle", k] for k in ks), max(n[p] for p in parts)
    closed = f"{(n[hybrid] - best) / (bound - best):+.2f}" if bound != best else "-"
    print(f"| {c} | {len(ks)} | {n['mpc']} | {n['sdrl-complete']} | {n[hybrid]} | {bound} | {closed} |")
b = sum(oracle["oracle", k] and not got[hybrid, k] for k in episodes)
c = sum(got[hybrid, k] and not oracle["oracle", k] for k in episodes)
print(f"the true future against sdrl+mpc: +{b} / -{c}, McNemar p = {mcnemar_exact(b, c):.2g}")
