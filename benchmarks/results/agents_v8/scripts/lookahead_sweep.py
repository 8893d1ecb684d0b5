"""The lookahead's horizon and hold on validation episodes (seeds from ``VALIDATION_SEED_OFFSET``, disjoint from
the benchmark's) for the shipped ``sdrl-complete``; one JSON line per crowd and setting. The defaults are the
first sweep, the quick trials' 240 episodes of the random and crowd cells (``../agents_v7/scripts/quick_validate.py``):

    .venv/bin/python benchmarks/results/agents_v8/scripts/lookahead_sweep.py \
        > benchmarks/results/agents_v8/lookahead_sweep.jsonl

``--cells all --settings 6/0.6,6/1.2,3/0.6 --crowds aware --episodes 360``: the second, every ``HELD_OUT`` cell.
A setting is ``horizon/hold`` [s] or ``horizon/hold/margin`` [s, s, m]; ``0`` is the policy alone.
"""

import argparse
import dataclasses
import json
import time

import torch

from hybridnav.agents.lookahead import Lookahead
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, evaluate

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--cells", default="random,crowd", help="HELD_OUT labels, comma-separated, or 'all'")
parser.add_argument("--settings", default="0,2/0.6,4/0.6,6/0.6,8/0.6,6/0.3,6/1.2", help="horizon/hold [s], ...")
parser.add_argument("--crowds", default="aware,oblivious", help="crowd_behaviour presets, comma-separated")
parser.add_argument("--episodes", type=int, default=240, help="episodes per crowd and setting, cells in turn")
args = parser.parse_args()
cells = [c for c in HELD_OUT if args.cells == "all" or c.label in args.cells.split(",")]
torch.set_num_threads(1)
for crowd in args.crowds.split(","):
    conditions = tuple(dataclasses.replace(c, params={**c.params, "crowd_behaviour": crowd}) for c in cells)
    for setting in args.settings.split(","):
        horizon, hold, margin = [*setting.split("/"), "", ""][:3]
        planner = SDRLPlanner("sdrl-complete", lookahead=0.0)
        if float(horizon):
            look = Lookahead(horizon=float(horizon), hold=float(hold))
            planner._lookahead = dataclasses.replace(look, margin=float(margin)) if margin else look
        t0 = time.time()
        scores = evaluate(planner, args.episodes, seed0=VALIDATION_SEED_OFFSET, conditions=conditions)
        record = {
            "horizon": float(horizon),
            "hold": float(hold) if hold else None,
            "margin": planner._lookahead.margin if planner._lookahead else None,
            "crowd": crowd,
            "wall_s": round(time.time() - t0, 1),
            **scores,
        }
        print(json.dumps(record), flush=True)
