"""The policy's action probabilities and its nearest human block over the last 25 steps before an episode's end
(validation episode k of the random condition):

    .venv/bin/python benchmarks/results/agents_v6/scripts/probe.py sdrl-complete 2
"""

import sys

import torch

from hybridnav import run_episode
from hybridnav.agents.observation import BLOCK_FIELDS, BLOCK_SIZE, SLICES
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET

torch.set_num_threads(1)
condition = {c.label: c for c in HELD_OUT}["random"]
planner = SDRLPlanner(sys.argv[1])
rows = []
encode = planner.encoder.encode


def recorded(obs):
    x = encode(obs)
    p = planner.policy
    with torch.no_grad():
        t = torch.as_tensor(x).unsqueeze(0)
        logits = p.action_net(p.mlp_extractor.forward_actor(p.extract_features(t, p.pi_features_extractor)))
    start = SLICES["human"].start
    values = [round(v, 2) for v in x[start : start + BLOCK_SIZE].tolist()]
    block = dict(zip((f.name for f in BLOCK_FIELDS), values, strict=True))
    near = {k: block[k] for k in ("rho", "px", "py", "vx", "vy")}
    rows.append((obs.step, [round(v, 2) for v in torch.softmax(logits, -1)[0].tolist()], near))
    return x


planner.encoder.encode = recorded
result = run_episode(condition.make(VALIDATION_SEED_OFFSET + 7 * int(sys.argv[2])), planner)
print(result.outcome, result.reason, "actions:", "forward stop left right strong_left strong_right")
for row in rows[-25:]:
    print(row)
