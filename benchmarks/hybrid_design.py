"""The hybrid's design on validation episodes: planners side by side on the agents' held-out conditions.

Usage::

    python benchmarks/hybrid_design.py --planners 'mpc,sdrl-complete,{ name = "sdrl+mpc", label = "w3", weight = 3 }'
        [--world paper|real] [--episodes 60] [--conditions crowd,running] [--timeout 180]
        [--out runs/hybrid_design.jsonl] [--summary]

Each planner (a name or a protocol table with settings, as ``--planners`` takes them) drives the same
episodes: episode ``k`` is condition ``k mod 6`` of the world's held-out conditions
(:func:`hybridnav.agents.train.held_out`) with seed ``1,100,000 + k``, the seeds the agents' validation
uses (:data:`~hybridnav.agents.train.VALIDATION_SEED_OFFSET`): neither training's nor the benchmark's, so
a design chosen on them is tested afresh by ``eval/protocols/hybrid.toml``. ``--conditions`` runs only the
episodes of the conditions named (the others keep their indices and seeds); ``--timeout`` is an
episode's time limit (simulated; ``agents-real.toml`` gives 30 s, its recorded windows' length). One JSON
line per episode is appended to ``--out`` (a rerun skips those there: resumable); ``--summary`` prints
successes per condition and planner, each planner's paired exact McNemar p against the first, and its
smoothness (turn-rate sign flips, jerk_w) and time to goal.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from collections import defaultdict
from pathlib import Path

from eval import protocol as protocols
from eval.metrics import jerk, time_to_goal, turn_flips
from eval.stats import mcnemar_exact
from hybridnav.agents.train import VALIDATION_SEED_OFFSET, held_out
from hybridnav.episode import MAX_TIME, run_episode
from hybridnav.tasks import TASKS


def read(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def run(args: argparse.Namespace) -> None:
    conditions = held_out(TASKS, args.world)
    done = {(r["planner"], r["index"]) for r in read(args.out)}
    made = {planner.label: planner.make() for planner in args.planners}  # a planner resets for every episode
    for k in range(args.episodes):
        condition = conditions[k % len(conditions)]
        if args.conditions and condition.label not in args.conditions:
            continue
        for planner in args.planners:
            if (planner.label, k) in done:
                continue
            scenario = condition.make(VALIDATION_SEED_OFFSET + k)
            t0 = time.perf_counter()
            result = run_episode(scenario, made[planner.label], max_time=args.timeout)
            wall = time.perf_counter() - t0
            success = result.outcome == "success"
            row = {
                "planner": planner.label,
                "index": k,
                "condition": condition.label,
                "outcome": result.outcome,
                "time_to_goal": time_to_goal(result.trajectory, success),
                "jerk_w": jerk(result.trajectory, scenario.params.world.dt)["jerk_w"],
                "turn_flips": turn_flips(result.trajectory),
                "steps": result.steps,
                "wall_s": wall,
            }
            with args.out.open("a") as f:
                f.write(json.dumps(row) + "\n")


def summary(path: Path) -> None:
    rows = read(path)
    labels = list(dict.fromkeys(r["planner"] for r in rows))
    wins: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    outcome = {(r["planner"], r["index"]): r["outcome"] == "success" for r in rows}
    for r in rows:
        wins[r["planner"], r["condition"]][0] += r["outcome"] == "success"
        wins[r["planner"], r["condition"]][1] += 1
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    print("planner".ljust(24) + "".join(c[:14].rjust(15) for c in conditions) + "all".rjust(10) + "  McNemar p")
    first = labels[0]
    for label in labels:
        cells = [wins[label, c] for c in conditions]
        total = [sum(s for s, _ in cells), sum(n for _, n in cells)]
        shared = [k for (p, k) in outcome if p == label and (first, k) in outcome]
        b = sum(outcome[label, k] and not outcome[first, k] for k in shared)
        c = sum(outcome[first, k] and not outcome[label, k] for k in shared)
        p = f"{mcnemar_exact(b, c):.3g} (+{b}/-{c})" if label != first else ""
        print(label.ljust(24) + "".join(f"{s}/{n}".rjust(15) for s, n in cells) + f"{total[0]}/{total[1]}".rjust(10), p)
    # Smoothness over the episodes that every planner of the last episode has it for (a planner dropped from the
    # design leaves the comparison); time to goal where every one of them succeeded.
    metric = {(r["planner"], r["index"]): r for r in rows if "turn_flips" in r}
    last = max(r["index"] for r in rows)
    current = [p for p in labels if (p, last) in outcome]
    both = [k for k in {k for _, k in metric} if all((p, k) in metric for p in current)]
    won = [k for k in both if all(outcome[p, k] for p in current)]
    print(f"\nover {len(both)} episodes (time to goal: the {len(won)} that every planner succeeded in):")
    print("planner".ljust(24) + "turn flips".rjust(12) + "jerk_w".rjust(10) + "time to goal [s]".rjust(18))
    for label in current:
        flips = statistics.fmean(metric[label, k]["turn_flips"] for k in both) if both else math.nan
        jerk_w = statistics.fmean(metric[label, k]["jerk_w"] for k in both) if both else math.nan
        ttg = statistics.median(metric[label, k]["time_to_goal"] for k in won) if won else math.nan
        print(label.ljust(24) + f"{flips:12.3f}{jerk_w:10.2f}{ttg:18.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planners", default="mpc,sdrl-complete,sdrl+mpc", help="as hybridnav benchmark takes them")
    parser.add_argument("--world", choices=("paper", "real"), default="paper")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--conditions", default="", help="comma-separated condition labels to run (default: all)")
    parser.add_argument("--timeout", type=float, default=MAX_TIME, help="an episode's time limit [s] (simulated)")
    parser.add_argument("--out", type=Path, default=Path("runs/hybrid_design.jsonl"))
    parser.add_argument("--summary", action="store_true", help="only print the summary of --out")
    args = parser.parse_args()
    if not args.summary:
        labels_known = [c.label for c in held_out(TASKS, args.world)]
        args.conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
        unknown = [c for c in args.conditions if c not in labels_known]
        if unknown:
            parser.error(
                f"--conditions {','.join(unknown)} is unknown in the {args.world} world; allowed: {labels_known}"
            )
        known: dict[str, protocols.PlannerDef] = {}  # the tables' definitions, by label
        labels = protocols.planner_defs(protocols.parse_planners_text(args.planners), "planners", known, "--planners")
        args.planners = [known.get(label, protocols.PlannerDef(label, label)) for label in labels]
        args.out.parent.mkdir(parents=True, exist_ok=True)
        run(args)
    summary(args.out)


if __name__ == "__main__":
    main()
