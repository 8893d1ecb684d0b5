"""The lookahead's horizon and hold on validation episodes (seeds from ``VALIDATION_SEED_OFFSET``, disjoint from
the benchmark's) for the shipped ``sdrl-complete``; one JSON line per crowd and setting. The defaults are the
first sweep, the quick trials' 240 episodes of the random and crowd cells (``../agents_v7/scripts/quick_validate.py``):

    .venv/bin/python benchmarks/results/agents_v8/scripts/lookahead_sweep.py \
        > benchmarks/results/agents_v8/lookahead_sweep.jsonl

``--cells all --settings 6/0.6,6/1.2,3/0.6 --crowds aware --episodes 360``: the second, every ``HELD_OUT`` cell.
A setting is ``horizon/hold`` [s] or ``horizon/hold/margin`` [s, s, m]; ``0`` is the policy alone.
``--turn 45/2``: every setting with the turned people (``Lookahead.turn`` [deg] / ``turn_horizon`` [s]).
``--every-step``: the held action is checked on the steps between decisions too, and replaced (from the
decision's logits) when it no longer stays clear. ``--policy reference``: the lookahead over the reference
planner instead of a trained policy (its command snapped to the nearest of the six actions, the others
preferred by their distance to it, decided every 0.3 s as the agents do): what the lookahead does without
anything learned.
"""

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

from hybridnav.agents.env import DISCRETE_ACTIONS
from hybridnav.agents.lookahead import Lookahead
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, evaluate
from hybridnav.interface import Command
from hybridnav.planners import ReferencePlanner


class EveryStep(SDRLPlanner):
    """The lookahead on every step: between decisions, a held action that no longer stays clear is replaced."""

    def act(self, obs):
        if self._lookahead is None or obs.step % self.action_repeat == 0:
            command = super().act(obs)
            p = self.policy  # the decision's logits, for the steps it holds (history 1: encoding twice is harmless)
            x = torch.as_tensor(self.encoder.encode(obs)).unsqueeze(0)
            with torch.inference_mode():
                latent = p.mlp_extractor.forward_actor(p.extract_features(x, p.pi_features_extractor))
                self._logits = p.action_net(latent)[0].numpy()
            return command
        self.encoder.encode(obs)
        held = int(np.flatnonzero((DISCRETE_ACTIONS == (self._held.v, self._held.w)).all(axis=1))[0])
        ttc = self._lookahead.contact_times(obs, DISCRETE_ACTIONS)
        if ttc[held] >= ttc.max() - 1e-9:
            return self._held
        v, w = DISCRETE_ACTIONS[self._lookahead.choose(self._logits, obs, DISCRETE_ACTIONS)]
        self._held = Command(float(v), float(w))
        return self._held


class CheckedReference:
    """The reference planner's command, snapped to the six actions, through a :class:`Lookahead`."""

    action_repeat = 3  # as the shipped agents (0.3 s)

    def __init__(self, lookahead: Lookahead | None):
        self._lookahead, self.reference, self._held = lookahead, ReferencePlanner(), Command(0.0, 0.0)

    def reset(self, info):
        self.reference.reset(info)
        self.scale = np.array([info.robot.v_max, info.robot.w_max])

    def act(self, obs):
        if obs.step % self.action_repeat:
            return self._held
        command = self.reference.act(obs)
        logits = -np.linalg.norm((DISCRETE_ACTIONS - (command.v, command.w)) / self.scale, axis=1)
        choice = (
            int(np.argmax(logits)) if self._lookahead is None else self._lookahead.choose(logits, obs, DISCRETE_ACTIONS)
        )
        v, w = DISCRETE_ACTIONS[choice]
        self._held = Command(float(v), float(w))
        return self._held


parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--cells", default="random,crowd", help="HELD_OUT labels, comma-separated, or 'all'")
parser.add_argument("--settings", default="0,2/0.6,4/0.6,6/0.6,8/0.6,6/0.3,6/1.2", help="horizon/hold [s], ...")
parser.add_argument("--crowds", default="aware,oblivious", help="crowd_behaviour presets, comma-separated")
parser.add_argument("--episodes", type=int, default=240, help="episodes per crowd and setting, cells in turn")
parser.add_argument("--every-step", action="store_true", help="check the held action between decisions too")
parser.add_argument("--policy", default="sdrl-complete", choices=["sdrl-complete", "reference"], help="what proposes")
parser.add_argument("--turn", default="0/2", help="Lookahead.turn [deg] / turn_horizon [s]; 0: off")
args = parser.parse_args()
cells = [c for c in HELD_OUT if args.cells == "all" or c.label in args.cells.split(",")]
torch.set_num_threads(1)
for crowd in args.crowds.split(","):
    conditions = tuple(dataclasses.replace(c, params={**c.params, "crowd_behaviour": crowd}) for c in cells)
    for setting in args.settings.split(","):
        horizon, hold, margin = [*setting.split("/"), "", ""][:3]
        look = None
        if float(horizon):
            look = Lookahead(horizon=float(horizon), hold=float(hold))
            look = dataclasses.replace(look, margin=float(margin)) if margin else look
            turn, turn_horizon = map(float, args.turn.split("/"))
            look = dataclasses.replace(look, turn=turn, turn_horizon=turn_horizon)
        if args.policy == "reference":
            planner = CheckedReference(look)
        else:
            planner = (EveryStep if args.every_step else SDRLPlanner)("sdrl-complete", lookahead=0.0)
            planner._lookahead = look
        t0 = time.time()
        scores = evaluate(planner, args.episodes, seed0=VALIDATION_SEED_OFFSET, conditions=conditions)
        record = {
            "policy": args.policy,
            "horizon": float(horizon),
            "hold": float(hold) if hold else None,
            "margin": planner._lookahead.margin if planner._lookahead else None,
            "every_step": args.every_step,
            **({"turn": args.turn} if look is not None and look.turn else {}),
            "crowd": crowd,
            "wall_s": round(time.time() - t0, 1),
            **scores,
        }
        print(json.dumps(record), flush=True)
