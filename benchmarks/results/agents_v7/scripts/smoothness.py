"""How often the turn rate changes sides (left to right or back, between consecutive nonzero commands), per planner
or weights, over the random and indoor cells' first 10 validation episodes each:

    .venv/bin/python benchmarks/results/agents_v7/scripts/smoothness.py reference \
        benchmarks/results/agents_v7/complete-seed0-open-w0.3/best
"""

import sys
from pathlib import Path

import numpy as np
import torch

from hybridnav import run_episode
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.planners import make_planner

torch.set_num_threads(1)
cells = [c for c in HELD_OUT if c.label in ("random", "indoor")]
for name in sys.argv[1:]:
    planner = SDRLPlanner(name) if Path(f"{name}.pt").exists() else make_planner(name)
    flips = steps = 0
    for cell in cells:
        for k in range(10):
            w = run_episode(cell.make(VALIDATION_SEED_OFFSET + k), planner).trajectory["command"][1:, 1]
            s = np.sign(w[w != 0])
            flips, steps = flips + int((s[1:] != s[:-1]).sum()), steps + len(w)
    print(f"{name}: w changes sides on {flips / steps:.1%} of {steps} steps", flush=True)
