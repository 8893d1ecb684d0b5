"""The quick trials' weights (and planners by name) on the quick trials' two held-out conditions, the random and
crowd navigation cells, on validation seeds (disjoint from the 60 evaluation episodes that picked ``best``), 240
episodes (120 per cell), one JSON line each:

    .venv/bin/python benchmarks/results/agents_v7/scripts/quick_validate.py reference runs/quick/S-bcref-rehearse1/final

``--crowd=oblivious`` (first) runs the same episodes with that crowd preset (nobody gives way).
"""

import dataclasses
import json
import sys
import time
from pathlib import Path

import torch

from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, evaluate
from hybridnav.planners import make_planner

EPISODES = 240
conditions = tuple(c for c in HELD_OUT if c.label in ("random", "crowd"))
names = sys.argv[1:]
crowd = names.pop(0).removeprefix("--crowd=") if names and names[0].startswith("--crowd=") else None
if crowd:
    conditions = tuple(dataclasses.replace(c, params={**c.params, "crowd_behaviour": crowd}) for c in conditions)
torch.set_num_threads(1)
for name in names:
    planner = SDRLPlanner(name) if Path(f"{name}.pt").exists() else make_planner(name)
    t0 = time.time()
    scores = evaluate(planner, EPISODES, seed0=VALIDATION_SEED_OFFSET, conditions=conditions)
    record = {"name": name, "crowd": crowd or "aware", "wall_s": round(time.time() - t0, 1), **scores}
    print(json.dumps(record), flush=True)
