"""Quick trials' weights on the quick validation episodes, every episode's outcome kept, for paired comparisons.

    .venv/bin/python benchmarks/results/agents_v8/scripts/quick_paired.py runs/quick/Z-yield/final \
        [--crowd oblivious] [--alone] >> benchmarks/results/agents_v8/quick_paired.jsonl
    .venv/bin/python benchmarks/results/agents_v8/scripts/quick_paired.py --compare A B \
        < benchmarks/results/agents_v8/quick_paired.jsonl

The episodes of ``../agents_v7/scripts/quick_validate.py`` (the random and crowd navigation cells of
``HELD_OUT``, validation seeds from ``VALIDATION_SEED_OFFSET``, 240 episodes), ``--crowd`` the crowd preset
(default the aware crowd), the weights as ``SDRLPlanner`` with its default lookahead or, ``--alone``, without
(``lookahead=0``). One JSON line per weights: success overall and per cell, and each episode's outcome in order
(its first letter). ``--compare A B`` reads such lines and, for every crowd and check both were run with, prints
A's and B's successes, the discordant episodes and the exact McNemar p.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import torch

from eval.stats import mcnemar_exact
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, episode_outcomes

EPISODES = 240
CELLS = ("random", "crowd")


def run(weights: str, crowd: str | None, alone: bool) -> dict:
    conditions = tuple(c for c in HELD_OUT if c.label in CELLS)
    if crowd:
        conditions = tuple(dataclasses.replace(c, params={**c.params, "crowd_behaviour": crowd}) for c in conditions)
    planner = SDRLPlanner(weights, lookahead=0.0) if alone else SDRLPlanner(weights)
    outcomes = [o for _, o in episode_outcomes(planner, EPISODES, VALIDATION_SEED_OFFSET, conditions)]
    n = len(conditions)
    per = {f"success_{c.label}": outcomes[i::n].count("success") / (EPISODES // n) for i, c in enumerate(conditions)}
    return {
        "weights": weights,
        "crowd": crowd or "aware",
        "check": not alone,
        "success": sum(o == "success" for o in outcomes) / EPISODES,
        **per,
        "outcomes": "".join(o[0] for o in outcomes),
    }


def compare(a: str, b: str, lines: list[dict]) -> None:
    found = {(r["weights"], r["crowd"], r["check"]): r["outcomes"] for r in lines}
    for crowd, check in sorted({(c, k) for (w, c, k) in found if w == a and (b, c, k) in found}):
        oa, ob = found[(a, crowd, check)], found[(b, crowd, check)]
        only_a = sum(x == "s" != y for x, y in zip(oa, ob, strict=True))
        only_b = sum(y == "s" != x for x, y in zip(oa, ob, strict=True))
        p = mcnemar_exact(only_a, only_b)
        print(
            f"{crowd:9s} check={check!s:5s}  {a}: {oa.count('s')}/{len(oa)}  {b}: {ob.count('s')}/{len(ob)}  "
            f"only A {only_a}, only B {only_b}, McNemar p {p:.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", nargs="*", help="RUN/CANDIDATE (best or final)")
    parser.add_argument("--crowd", default=None, help="the crowd preset (default: the aware crowd)")
    parser.add_argument("--alone", action="store_true", help="the policy alone (lookahead=0)")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two weights' lines from stdin")
    args = parser.parse_args()
    if args.compare:
        compare(*args.compare, [json.loads(line) for line in sys.stdin if line.strip()])
        return
    torch.set_num_threads(1)
    for weights in args.weights:
        print(json.dumps(run(weights, args.crowd, args.alone)), flush=True)


if __name__ == "__main__":
    main()
