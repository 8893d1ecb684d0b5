"""Training checkpoints on 600 validation episodes each, as rows of a compact outcomes CSV (a one-off).

    python runs/checkpoint_outcomes.py --out benchmarks/results/gen4-anneal/outcomes.csv.gz \
        complete-s2-follow-final=runs/gen5/complete__seed2/final complete-s2-follow-best=runs/gen5/complete__seed2/best

Each ``LABEL=CHECKPOINT`` is played (with the config of its run's final.json, the policy alone as validation
judges it; with --check, with the agents' check as they ship) on the run's validation conditions from
VALIDATION_SEED_OFFSET (the first 180 are those of ``hybridnav ship``), --workers at a time; rows of other
labels already in ``--out`` are kept. Compare them with benchmarks/held_out_pairs.py.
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


def play(checkpoint: Path, name: str, check: bool = False) -> list[dict]:
    torch.set_num_threads(1)
    config = read_run_json(checkpoint.parent / "final.json").get("config", {})
    planner = SDRLPlanner(checkpoint, lookahead=checked(check or config.get("lookahead", False)))
    rows, count = [], {}
    for label, outcome in episode_outcomes(planner, EPISODES, VALIDATION_SEED_OFFSET, validation_conditions(config)):
        rows.append({"cell": label, "episode": count.get(label, 0), "planner": name, "outcome": outcome})
        count[label] = count.get(label, 0) + 1
    print(name, sum(r["outcome"] == "success" for r in rows), "of", len(rows), flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "checkpoints", nargs="+", help="LABEL=CHECKPOINT, e.g. complete-s2-follow-final=runs/gen5/complete__seed2/final"
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--check", action="store_true", help="play with the agents' check (as they ship)")
    args = parser.parse_args()
    spec = importlib.util.spec_from_file_location("held_out_pairs", Path("benchmarks/held_out_pairs.py"))
    pairs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pairs)
    jobs = [(Path(path), label) for label, _, path in (c.partition("=") for c in args.checkpoints)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = [r for part in pool.map(play, *zip(*jobs, strict=True), [args.check] * len(jobs)) for r in part]
    labels = {r["planner"] for r in rows}
    kept = [r for r in pairs.read(args.out) if r["planner"] not in labels] if args.out.exists() else []
    pairs.export(kept + rows, args.out)


if __name__ == "__main__":
    sys.exit(main())
