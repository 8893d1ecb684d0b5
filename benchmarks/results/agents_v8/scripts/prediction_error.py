"""How far people are from where simple motion models put them 1-3 s ahead, by social state.

    .venv/bin/python benchmarks/results/agents_v8/scripts/prediction_error.py [--episodes 120] \
        > benchmarks/results/agents_v8/prediction_error.jsonl

Runs the shipped ``sdrl-complete`` (its lookahead on) on validation episodes (seeds from
``VALIDATION_SEED_OFFSET``, the ``HELD_OUT`` cells in turn, as ``lookahead_sweep.py``) and records every
person's true position and velocity each step. At every third step, for each person within ``NEAR`` of the
robot's centre, it predicts the position ``h`` seconds ahead from what the check could know then (position and
velocity now, velocity ``lag`` steps before) with:

* ``cv``: constant velocity, the lookahead's model;
* ``ca{lag}``: constant acceleration, the velocity's change over the last ``lag`` steps;
* ``ctr{lag}``: constant speed and turn rate (the heading's change over the last ``lag`` steps, capped at
  ``TURN_CAP``), the curving path of a person turning as it turned just before.

One JSON line per social state (and ``all``) and model: the number of predictions and the mean and 90 %
quantile of the error [m] at each horizon.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np
import torch

from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner
from hybridnav.sim.pedestrians import SocialState

NEAR = 3.0  # [m] people this close to the robot's centre are predicted
HORIZONS = (1.0, 2.0, 3.0)  # [s]
LAGS = (3, 5)  # [steps] over which acceleration and turn rate are estimated
TURN_CAP = 0.5  # [rad/s]


def predictions(pos: np.ndarray, vel: np.ndarray, before: dict[int, np.ndarray], h: float, dt: float) -> dict:
    """Each model's predicted positions ``(N, 2)`` ``h`` [s] ahead (``before[lag]``: the velocities ``lag`` steps
    before)."""
    out = {"cv": pos + vel * h}
    speed, heading = np.hypot(vel[:, 0], vel[:, 1]), np.arctan2(vel[:, 1], vel[:, 0])
    for lag, v0 in before.items():
        out[f"ca{lag}"] = pos + vel * h + 0.5 * (vel - v0) / (lag * dt) * h * h
        turned = np.angle(np.exp(1j * (heading - np.arctan2(v0[:, 1], v0[:, 0]))))
        rate = np.clip(turned / (lag * dt), -TURN_CAP, TURN_CAP)
        t = np.linspace(0.0, h, 21)[1:]  # the arc integrated in 20 sub-steps (right Riemann sum)
        angle = heading[:, None] + rate[:, None] * t[None]
        out[f"ctr{lag}"] = pos + (h / len(t)) * speed[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1).sum(1)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=120, help="episodes, the cells in turn")
    args = parser.parse_args()
    torch.set_num_threads(1)
    planner = make_planner("sdrl-complete")
    errors: defaultdict[tuple[str, str, float], list[float]] = defaultdict(list)
    for k in range(args.episodes):
        scenario = HELD_OUT[k % len(HELD_OUT)].make(VALIDATION_SEED_OFFSET + k)
        dt = scenario.params.world.dt
        frames: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

        def on_step(episode, frames=frames):
            w = episode.world
            frames.append((w.peds.pos.copy(), w.peds.vel.copy(), w.peds.state.copy(), np.array(w.robot.position)))

        run_episode(scenario, planner, on_step=on_step)
        pos, vel, state, robot = (np.array(f) for f in zip(*frames, strict=True))
        for t in range(max(LAGS), len(pos), 3):
            near = np.hypot(*(pos[t] - robot[t]).T) < NEAR
            names = ["all", *(SocialState(s).name.lower() for s in state[t][near])]
            for h in HORIZONS:
                later = t + round(h / dt)
                if later >= len(pos):
                    continue
                before = {lag: vel[t - lag][near] for lag in LAGS}
                for model, guess in predictions(pos[t][near], vel[t][near], before, h, dt).items():
                    err = np.hypot(*(guess - pos[later][near]).T)
                    errors[("all", model, h)].extend(err)
                    for name, e in zip(names[1:], err, strict=True):
                        errors[(name, model, h)].append(e)
    for name, model in sorted({(s, m) for s, m, _ in errors}):
        line = {"state": name, "model": model, "n": len(errors[(name, model, HORIZONS[0])])}
        for h in HORIZONS:
            e = np.array(errors[(name, model, h)])
            if len(e):
                line[f"mean_{h:g}s"] = round(float(e.mean()), 3)
                line[f"p90_{h:g}s"] = round(float(np.quantile(e, 0.9)), 3)
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
