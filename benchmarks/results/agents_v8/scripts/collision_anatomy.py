"""What the lookahead saw before each collision of the shipped ``sdrl-complete`` (validation episodes, seeds from
``VALIDATION_SEED_OFFSET``, disjoint from the benchmark's): one JSON line per episode that ends in a collision.

    .venv/bin/python benchmarks/results/agents_v8/scripts/collision_anatomy.py [--cells all] [--episodes 360] \
        > benchmarks/results/agents_v8/collision_anatomy.jsonl

Every decision (each third step) records the policy's preferred action, the action taken, and each action's
predicted time to contact. Per collision the line says, over the last ``--window`` seconds before it: how many
decisions the policy's choice stayed clear on the predictions (the check let it through), how many the check
replaced it by another clear action, and how many had no clear action at all (the check fell back to the
latest contact); how long before it the last decision with a clear action was (``no_clear_for``, s), and
whether, at the decision after it (the first with none clear), that decision's plan (its action for the rest of
its hold, then its clearest continuation) would still have stayed clear on the new predictions
(``plan_still_clear``: true means the check lost a clear plan by choosing anew, false that the predictions
changed); the predicted time to contact of the action taken at the last decision; and the robot's and
the pedestrian's speeds at the contact. A collision whose last decisions all had a clear action is one the
prediction (people moving on at constant velocity) did not foresee; one after "no clear action" decisions is
one the six actions could not escape on the predictions either.
"""

import argparse
import dataclasses
import json

import numpy as np
import torch

from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.episode import run_episode


class Recording:
    """A :class:`Lookahead` that records each decision: ``(time, preferred, taken, ttc, previous plan clear)``.

    The last entry: whether the previous decision's plan (its action held for the rest of its hold, then the
    continuation that stayed clear longest) still stays clear on this decision's predictions (``None`` at the
    first decision of an episode)."""

    def __init__(self, look, period: float):
        self.look, self.horizon, self.decisions = look, look.horizon, []
        self.rest = dataclasses.replace(look, hold=look.hold - period)  # what is left of a plan one decision on
        self.plan = None

    def choose(self, logits, obs, actions):
        taken = self.look.choose(logits, obs, actions)
        steps = self.look.contact_steps(obs, actions)
        full = round(self.horizon / self.look.dt)
        kept = None if self.plan is None else bool(self.rest.contact_steps(obs, actions)[self.plan] >= full)
        self.decisions.append((obs.time, int(np.argmax(logits)), taken, steps.max(axis=1) * self.look.dt, kept))
        self.plan = (taken, int(np.argmax(steps[taken])))
        return taken


parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--cells", default="all", help="HELD_OUT labels, comma-separated, or 'all'")
parser.add_argument("--episodes", type=int, default=360, help="episodes, the cells in turn")
parser.add_argument("--window", type=float, default=3.0, help="[s] before the collision")
args = parser.parse_args()
cells = [c for c in HELD_OUT if args.cells == "all" or c.label in args.cells.split(",")]
torch.set_num_threads(1)
planner = SDRLPlanner("sdrl-complete")
record = planner._lookahead = Recording(planner._lookahead, planner.action_repeat * 0.1)
horizon = record.horizon
for k in range(args.episodes):
    condition = cells[k % len(cells)]
    record.decisions, record.plan = [], None
    result = run_episode(condition.make(VALIDATION_SEED_OFFSET + k), planner)
    if result.outcome != "collision":
        continue
    end = result.steps * 0.1
    last = [d for d in record.decisions if d[0] >= end - args.window]
    clear = [bool(ttc.max() >= horizon - 1e-9) for _, _, _, ttc, _ in last]
    kept = sum(c and p == t for (_, p, t, _, _), c in zip(last, clear, strict=True))
    robot = result.trajectory["robot"]
    cleared = [i for i, (_, _, _, ttc, _) in enumerate(record.decisions) if ttc.max() >= horizon - 1e-9]
    after = record.decisions[cleared[-1] + 1] if cleared and cleared[-1] + 1 < len(record.decisions) else None
    print(
        json.dumps(
            {
                "cell": condition.label,
                "episode": k,
                "reason": result.reason,
                "decisions": len(last),
                "kept_clear": kept,
                "replaced_clear": sum(clear) - kept,
                "no_clear": len(clear) - sum(clear),
                "last_ttc_taken": float(last[-1][3][last[-1][2]]) if last else None,
                "last_ttc_best": float(last[-1][3].max()) if last else None,
                "no_clear_for": round(end - record.decisions[cleared[-1]][0], 2) if cleared else None,
                "plan_still_clear": None if after is None else after[4],
                "robot_speed_end": float(np.hypot(*np.diff(robot[-2:, :2], axis=0)[0]) / 0.1),
            }
        ),
        flush=True,
    )
