"""The annealing trial's checkpoints on 600 validation episodes each, as a compact outcomes CSV (a one-off).

    out=benchmarks/results/gen4-anneal/outcomes.csv.gz
    python runs/anneal_outcomes.py runs/gen4-anneal safe__seed1 nosafe__seed1 --out $out
    python runs/anneal_outcomes.py runs/gen4-anneal complete__seed2 raw__seed2 --out $out

Each run named (in ``runs/gen4-anneal``, trained with ``--lr-anneal 0.2``) has a ``-const`` copy (continued from
the 1.6 M checkpoint at the constant rate). Each one's final checkpoint and the best are played on the validation
conditions of the run's config from VALIDATION_SEED_OFFSET (the first 180 are those of ``hybridnav ship``), two
at a time, as rows ``<agent>-s<seed>-{anneal-final,constant-final,best}`` (and ``-constant-best`` where the copy's
best differs); rows of other runs already in ``--out`` are kept. Compare them with benchmarks/held_out_pairs.py.
"""

import argparse
import importlib.util
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch

from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import (
    VALIDATION_SEED_OFFSET,
    checked,
    episode_outcomes,
    read_run_json,
    validation_conditions,
)

EPISODES = 600


def play(run: Path, candidate: str, name: str) -> list[dict]:
    torch.set_num_threads(1)
    config = read_run_json(run / "final.json").get("config", {})
    planner = SDRLPlanner(run / candidate, lookahead=checked(config.get("lookahead", False)))
    rows, count = [], {}
    for label, outcome in episode_outcomes(planner, EPISODES, VALIDATION_SEED_OFFSET, validation_conditions(config)):
        rows.append({"cell": label, "episode": count.get(label, 0), "planner": name, "outcome": outcome})
        count[label] = count.get(label, 0) + 1
    print(name, sum(r["outcome"] == "success" for r in rows), "of", len(rows), flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("names", nargs="+", help="annealed runs, e.g. safe__seed1")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    spec = importlib.util.spec_from_file_location("held_out_pairs", Path("benchmarks/held_out_pairs.py"))
    pairs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pairs)
    jobs = []
    for name in args.names:
        run = args.runs / name
        agent, seed = name.split("__seed")
        copy = run.with_name(name + "-const")
        jobs += [
            (run, "final", f"{agent}-s{seed}-anneal-final"),
            (copy, "final", f"{agent}-s{seed}-constant-final"),
            (run, "best", f"{agent}-s{seed}-best"),
        ]
        if read_run_json(copy / "best.json")["steps"] != read_run_json(run / "best.json")["steps"]:
            jobs.append((copy, "best", f"{agent}-s{seed}-constant-best"))  # the copy found a better one after 1.6 M
    with ProcessPoolExecutor(2) as pool:
        rows = [r for part in pool.map(play, *zip(*jobs, strict=True)) for r in part]
    labels = {r["planner"] for r in rows}
    kept = [r for r in pairs.read(args.out) if r["planner"] not in labels] if args.out.exists() else []
    pairs.export(kept + rows, args.out)


if __name__ == "__main__":
    sys.exit(main())
