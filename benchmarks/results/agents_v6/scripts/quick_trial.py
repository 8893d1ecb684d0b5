"""Quick mechanism trials: one curriculum stage (open room, random scenario, 20 people, no smoothness terms),
navigation only, 1 M actions held 0.3 s each (action_repeat 3), seed 0; the held-out evaluations on the random
and crowd conditions only (the aware crowd). Overrides of TrainConfig and its reward as JSON; ``"crowd"``: the
training crowd's behaviour preset (``"critic_warmup"`` is TrainConfig's; trials J-M ran an equivalent patch
of this script before the field existed, which thawed the policy one rollout earlier). Trials A-R ran an
earlier form of this script that set the module's ``STAGES``, which the curriculum callback did not see: they
started on this stage and then moved through the default curriculum's stages 1-4 (indoor floors, running
crowds, smoothness terms) by their rolling success; from trial A2 on the stage is passed to ``train``:

    .venv/bin/python benchmarks/results/agents_v6/scripts/quick_trial.py complete runs/quick/C-oblivious \
        '{"crowd": "oblivious"}'
"""

import json
import sys

import hybridnav.agents.train as training
from hybridnav.agents.config import TrainConfig

STAGES = (training.Stage(("random",), 20, smooth=False),)
training.HELD_OUT = tuple(c for c in training.HELD_OUT if c.label in ("random", "crowd"))
agent, out, overrides = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
crowd = overrides.pop("crowd", None)
if crowd:
    make_env = training.make_env

    def crowd_env(config, stage):
        env = make_env(config, stage)
        env.set_attr("scenario_params", {"n_pedestrians": stage.n_pedestrians, "crowd_behaviour": crowd})
        return env

    training.make_env = crowd_env
reward = {**TrainConfig().reward, **overrides.pop("reward", {})}
config = TrainConfig(
    agent=agent, seed=0, tasks=("navigation",), steps=1_000_000, action_repeat=3, reward=reward, **overrides
)
training.train(config, out, progress=False, stages=STAGES)
