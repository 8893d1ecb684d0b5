"""How often each discrete action is applied, deterministic, over six held-out episodes (one per condition):

.venv/bin/python benchmarks/results/agents_v6/scripts/hist.py sdrl-complete runs/v6/<run>/best
"""

import collections
import sys

import numpy as np
import torch

from hybridnav import run_episode
from hybridnav.agents.env import ACTION_NAMES, DISCRETE_ACTIONS
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET

torch.set_num_threads(1)
for name in sys.argv[1:]:
    planner = SDRLPlanner(name)
    count = collections.Counter()
    for k, condition in enumerate(HELD_OUT):
        result = run_episode(condition.make(VALIDATION_SEED_OFFSET + 13 * k), planner)
        for command in result.trajectory["command"][1:]:
            match = np.flatnonzero((np.abs(DISCRETE_ACTIONS - command) < 1e-9).all(1))
            count[ACTION_NAMES[match[0]] if len(match) else "clipped"] += 1
    total = sum(count.values())
    print(name, {action: round(n / total, 3) for action, n in count.most_common()})
