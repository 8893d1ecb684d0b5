"""Validation on the held-out conditions (hybridnav.agents.train.HELD_OUT, 180 episodes, validation seeds) of
planners by name and of run folders (best and final), one JSON line each on stdout:

    .venv/bin/python benchmarks/results/agents_v6/scripts/validate_all.py reference,mpc RUN [RUN ...]
"""

import json
import sys
import time
from pathlib import Path

import torch

from hybridnav.agents.config import VALIDATION_EPISODES
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, evaluate, validate
from hybridnav.planners import make_planner

torch.set_num_threads(1)
for name in sys.argv[1].split(","):
    t0 = time.time()
    scores = evaluate(make_planner(name), VALIDATION_EPISODES, seed0=VALIDATION_SEED_OFFSET, conditions=HELD_OUT)
    print(json.dumps({"name": name, "wall_s": round(time.time() - t0, 1), **scores}), flush=True)
for run in sys.argv[2:]:
    t0 = time.time()
    for candidate, scores in validate(run).items():
        print(json.dumps({"name": f"{Path(run).name}/{candidate}", "wall_s": round(time.time() - t0, 1), **scores}))
