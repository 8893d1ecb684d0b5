"""A teacher's demonstrations for the quick trials (200 navigation episodes, random scenario, open room, 20
people, 20 % executed noise); the teacher is the reference planner unless a second argument names another:

    .venv/bin/python benchmarks/results/agents_v6/scripts/demo_ref.py runs/quick/demonstrations-reference.npz
    .venv/bin/python benchmarks/results/agents_v6/scripts/demo_ref.py runs/quick/demonstrations-mpc.npz mpc
"""

import collections
import sys
import time

import numpy as np

from hybridnav.agents.imitation import demonstrate

t0 = time.time()
teacher = sys.argv[2] if len(sys.argv) > 2 else "reference"
d = demonstrate(200, scenario_names=("random",), map_names=("open",), tasks=("navigation",), teacher=teacher)
d.save(sys.argv[1])
print(len(d.actions), collections.Counter(d.outcomes), np.bincount(d.actions, minlength=6), round(time.time() - t0, 1))
