"""A trial run of the full curriculum: today's defaults with overrides of TrainConfig and its reward (the reward
has no command-line option):

    .venv/bin/python benchmarks/results/agents_v6/scripts/train_trial.py complete \
        runs/v6/complete-seed0-repeat3-still0 '{"action_repeat": 3, "reward": {"progress_still": 0.0}}'
"""

import json
import sys

from hybridnav.agents.config import TrainConfig
from hybridnav.agents.train import train

agent, out, overrides = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
reward = {**TrainConfig().reward, **overrides.pop("reward", {})}
train(TrainConfig(agent=agent, seed=0, reward=reward, **overrides), out, progress=False)
