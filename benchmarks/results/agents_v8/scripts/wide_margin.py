"""A trial: the lookahead preferring actions that pass inattentive people (or everyone) by a wider margin.

    .venv/bin/python benchmarks/results/agents_v8/scripts/wide_margin.py [--wide 0.5] [--states STATES] [--off] \
        [--episodes 360] >> benchmarks/results/agents_v8/wide_margin.jsonl

The shipped ``sdrl-complete`` with its lookahead on validation episodes (seeds from ``VALIDATION_SEED_OFFSET``,
the ``HELD_OUT`` cells in turn: ``lookahead_sweep.py``'s episodes). Above the check's own choice comes one more
level: the actions that, besides being clear as the check defines it, have a continuation that keeps ``--wide``
[m] of body gap, over the check's horizon at constant velocity, from every perceived person in one of
``--states`` (social-state names, comma-separated, or ``all``; default: the states that yield least to the robot,
``running``, ``telling_story`` and ``talking_and_walking``); the policy's action where it is one of them, else its
most likely one. Where no action is, the check decides as usual. ``--off``: the check alone (the reference line).
One JSON line: success overall and per cell, the outcomes, and each episode's outcome in order (its first letter).
The committed lines were run before ``TaskConfig.vip_wait_margin`` became 0.2 m (2026-12-20): their following
episodes had the VIP wait at 4 m, so those 60 of the 360 come out differently now (the first 30 episodes: one).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import Counter

import numpy as np
import torch

from hybridnav.agents.lookahead import Lookahead, _Scene
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.episode import run_episode
from hybridnav.sim.pedestrians import SocialState

INATTENTIVE = "running,telling_story,talking_and_walking"


class WideFirst:
    """``look``'s choice, with the actions clear of the selected people by ``wide`` [m] preferred above it."""

    def __init__(self, look: Lookahead, wide: float, states: np.ndarray | None):
        self.look, self.states = look, states
        self.wide = dataclasses.replace(look, margin=wide, turn=0.0)

    def choose(self, logits: np.ndarray, obs, actions: np.ndarray) -> int:
        scene = self.look._scene(obs, actions)
        keep = np.ones(len(scene.pos), bool)
        if self.states is not None and len(scene.pos):
            keep = np.isin(np.asarray(obs.humans.state), self.states)
        if keep.any():
            people = _Scene(
                scene.pose, scene.robot_radius, scene.pos[keep], scene.vel[keep], scene.radius[keep], np.zeros((0, 2))
            )
            level = self.wide._clear(people, actions, None) & self.look._clear(scene, actions, None)
            if level.any():
                preferred = int(np.argmax(logits))
                return preferred if level[preferred] else int(np.argmax(np.where(level, logits, -np.inf)))
        return self.look.choose(logits, obs, actions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wide", type=float, default=0.5, help="[m] the wider body gap")
    parser.add_argument("--states", default=INATTENTIVE, help="social-state names, comma-separated, or 'all'")
    parser.add_argument("--off", action="store_true", help="the check alone")
    parser.add_argument("--episodes", type=int, default=360, help="episodes, the cells in turn")
    args = parser.parse_args()
    torch.set_num_threads(1)
    planner = SDRLPlanner("sdrl-complete")
    states = None if args.states == "all" else np.array([SocialState[s.upper()] for s in args.states.split(",")])
    if not args.off:
        planner._lookahead = WideFirst(planner._lookahead, args.wide, states)
    outcomes = []
    for k in range(args.episodes):
        condition = HELD_OUT[k % len(HELD_OUT)]
        outcomes.append((condition.label, run_episode(condition.make(VALIDATION_SEED_OFFSET + k), planner).outcome))
    line = {"wide": None if args.off else args.wide, "states": None if args.off else args.states}
    line["episodes"] = args.episodes
    line["success"] = float(np.mean([o == "success" for _, o in outcomes]))
    for c in HELD_OUT:
        line[f"success_{c.label}"] = float(np.mean([o == "success" for label, o in outcomes if label == c.label]))
    line["outcomes"] = dict(Counter(o for _, o in outcomes))
    line["per_episode"] = "".join(o[0] for _, o in outcomes)
    print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
