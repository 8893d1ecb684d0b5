"""Training runs' weights on the validation episodes, judged with the agents' check (default) or alone.

    python benchmarks/results/agents_v8/scripts/validate_with_check.py RUN/CANDIDATE ... [--alone] [--out FILE]

Each ``RUN/CANDIDATE`` (``runs/v7/complete-seed1-open-w0.3/best``) is run on the :data:`VALIDATION_EPISODES`
validation episodes of ``hybridnav.agents.train`` (the held-out conditions, seeds from
``VALIDATION_SEED_OFFSET``) as ``SDRLPlanner`` with its default lookahead, or with ``--alone`` as the policy
alone (``lookahead=0``); one JSON line per candidate (``check``, ``weights``, the scores) goes to stdout and,
appended, to ``--out``. § 8 of the README compares runs trained with and without the check in the loop so.
"""

from __future__ import annotations

import argparse
import json

import torch

from hybridnav.agents.config import VALIDATION_EPISODES
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import VALIDATION_SEED_OFFSET, evaluate, held_out
from hybridnav.tasks import TASKS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", nargs="+", help="RUN/CANDIDATE (best or final)")
    parser.add_argument("--alone", action="store_true", help="the policy alone (lookahead=0)")
    parser.add_argument("--out", default=None, help="append the lines to this file")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for weights in args.weights:
        planner = SDRLPlanner(weights, lookahead=0.0) if args.alone else SDRLPlanner(weights)
        scores = evaluate(planner, VALIDATION_EPISODES, seed0=VALIDATION_SEED_OFFSET, conditions=held_out(TASKS))
        line = json.dumps({"weights": weights, "check": not args.alone, **scores})
        print(line, flush=True)
        if args.out:
            with open(args.out, "a") as f:
                f.write(line + "\n")


if __name__ == "__main__":
    main()
