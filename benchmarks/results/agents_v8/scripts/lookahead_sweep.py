"""The lookahead's horizon and hold, chosen on the quick trials' validation episodes (the random and crowd cells'
validation seeds, 240 episodes, ``../agents_v7/scripts/quick_validate.py``), aware and oblivious crowd, for the
shipped ``sdrl-complete``; one JSON line each:

    .venv/bin/python benchmarks/results/agents_v8/scripts/lookahead_sweep.py \
        > benchmarks/results/agents_v8/lookahead_sweep.jsonl
"""

import dataclasses
import json
import time

import torch

from hybridnav.agents.lookahead import Lookahead
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, evaluate

EPISODES = 240
SETTINGS = [(0.0, None), (2.0, 0.6), (4.0, 0.6), (6.0, 0.6), (8.0, 0.6), (6.0, 0.3), (6.0, 1.2)]  # (horizon, hold) [s]
torch.set_num_threads(1)
for crowd in ("aware", "oblivious"):
    conditions = tuple(
        dataclasses.replace(c, params={**c.params, "crowd_behaviour": crowd})
        for c in HELD_OUT
        if c.label in ("random", "crowd")
    )
    for horizon, hold in SETTINGS:
        planner = SDRLPlanner("sdrl-complete", lookahead=0.0)
        if horizon:
            planner._lookahead = Lookahead(horizon=horizon, hold=hold)
        t0 = time.time()
        scores = evaluate(planner, EPISODES, seed0=VALIDATION_SEED_OFFSET, conditions=conditions)
        record = {"horizon": horizon, "hold": hold, "crowd": crowd, "wall_s": round(time.time() - t0, 1), **scores}
        print(json.dumps(record), flush=True)
