"""What a better prediction of people could give the lookahead: its check fed with their true future.

    .venv/bin/python benchmarks/results/agents_v8/scripts/oracle_check.py MODE [--episodes 360] \
        > runs/oracle/MODE.jsonl
    .venv/bin/python benchmarks/results/agents_v8/scripts/oracle_check.py --compare A B < runs/oracle/*.jsonl

Runs the shipped ``sdrl-complete`` on the validation episodes of ``lookahead_sweep.py --cells all`` (seeds from
``VALIDATION_SEED_OFFSET``, the ``HELD_OUT`` cells in turn) with the check's people predicted by ``MODE``:

* ``shipped``: the check as shipped (constant velocity, and the turned people);
* ``plain``: the check at constant velocity alone (``lookahead={"turn": 0}``), the rule the rollouts use;
* ``oracle``: the people's true paths — at each decision the episode is copied and rolled forward over the
  check's horizon with the robot standing (the world's own crowd: waypoints, new waypoints, awareness, the
  VIP's task), and the check asks which of its 36 command sequences meet those paths. Nothing a planner could
  know: an upper bound on what any prediction from the observation can give this check;
* ``intent``: the oracle without the future's chance: the copy's generators (the world's and the task's)
  reseeded, so that people walk to the waypoints they have now, but the new waypoints they draw on arriving,
  and the task's draws, are not the episode's — what knowing everyone's present intention would give;
* ``model``: the same rollout with what a planner could know put in place of people's intentions — every moving
  person's goal straight ahead along its present velocity, its desired speed its present speed — so that only
  the crowd model's interactions (people avoiding each other, the walls, the robot) are added to constant
  velocity;
* ``history``: the rollout of ``model`` with each moving person's desired velocity its mean velocity over the
  last ``HISTORY`` seconds instead (people return to their course after stepping round someone);
* ``relax``: no rollout: each person relaxes from its velocity now towards that mean velocity with the crowd
  model's relaxation time (``v(t) = v̄ + (v − v̄) e^(−t/τ)``), without interactions — a prediction a planner could
  compute from what it has seen. (The mean is over everyone's true velocities at every step, the steps out
  of the robot's view included: a little more than a planner sees.)

In every mode but ``shipped`` and ``plain`` the check's rule is the plain one (the policy's
action where a continuation stays clear of the predicted paths for the whole horizon, else the most likely such
action, else the latest contact); the turned people are not added. One JSON line per episode: mode, cell,
episode, outcome. ``--compare A B`` prints both modes' successes and outcomes per cell and the exact McNemar p
over the episodes both ran.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from collections import Counter, deque

import numpy as np
import torch

from eval.stats import mcnemar_exact
from hybridnav.agents.lookahead import Lookahead, first_contacts
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET
from hybridnav.episode import Episode, run_episode
from hybridnav.interface import Observation
from hybridnav.planners import make_planner

_RESEED_TAG = 0x1A7E  # the reseeded copies' generators: a stream of their own, by the episode's step

MODES = ("shipped", "plain", "oracle", "intent", "model", "history", "relax")
HISTORY = 2.0  # [s] the window of ``history`` and ``relax``'s desired velocity


def first_contacts_along(
    paths: np.ndarray, people: np.ndarray, radius: np.ndarray, points: np.ndarray, robot_radius: float, margin: float
) -> np.ndarray:
    """:func:`~hybridnav.agents.lookahead.first_contacts` against people's given paths ``(N, T, 2)`` [m]: the
    check's own contact test, asked step by step with the people standing where their paths put them."""
    n_paths, n_steps = paths.shape[0], paths.shape[1]
    out = np.full(n_paths, n_steps, dtype=np.int64)
    still = np.zeros((people.shape[0], 2))
    for t in range(n_steps):
        step = np.ascontiguousarray(paths[:, t : t + 1])
        hit = first_contacts(step, np.ascontiguousarray(people[:, t]), still, radius, points, robot_radius, margin, 1.0)
        out[(hit == 0) & (out == n_steps)] = t
    return out


class RolledOut:
    """A stand-in for the planner's :class:`Lookahead`: the check against the perceived people's rolled-out paths."""

    def __init__(self, look: Lookahead, mode: str):
        self.look, self.mode = look, mode
        self.episode: Episode | None = None  # the running episode, set after each of its steps
        self.velocities: deque[np.ndarray] = deque()  # everyone's velocity at the episode's last steps

    def seen(self, episode: Episode) -> None:
        """After each step of ``episode``: keep it and the last :data:`HISTORY` seconds of velocities."""
        w = episode.world
        if w.steps == 0:
            self.velocities = deque(maxlen=max(1, round(HISTORY / w.config.dt)))
        self.episode = episode
        self.velocities.append(w.peds.vel.copy())

    def mean_velocity(self) -> np.ndarray:
        """Everyone's mean velocity ``(N, 2)`` over the kept steps."""
        return np.mean(self.velocities, axis=0)

    def people_paths(self, ids: np.ndarray) -> np.ndarray:
        """``(N, T, 2)``: the people ``ids`` at each of the horizon's steps: the episode's copy rolled forward (the
        mode's intentions put in), or, ``relax``, the relaxation computed from their velocities."""
        n_steps, dt = self.look._n_steps, self.episode.world.config.dt
        if self.mode == "relax":
            p = self.episode.world.peds
            v, mean = p.vel[ids], self.mean_velocity()[ids]
            tau = self.episode.world.config.social_force.tau
            t = dt * np.arange(1, n_steps + 1)[None, :, None]
            return p.pos[ids][:, None] + mean[:, None] * t + (v - mean)[:, None] * tau * (1 - np.exp(-t / tau))
        ep = copy.deepcopy(self.episode)
        w, p = ep.world, ep.world.peds
        if self.mode == "intent":
            w.rng = ep.task.rng = np.random.default_rng([w.steps, _RESEED_TAG])
        if self.mode in ("model", "history"):
            heading = p.vel if self.mode == "model" else self.mean_velocity()
            speed = np.hypot(heading[:, 0], heading[:, 1])
            moving = speed > 0.05
            p.goal[moving] = p.pos[moving] + heading[moving] / speed[moving, None] * 50.0
            p.speed[moving] = speed[moving]
        out = np.empty((len(ids), n_steps, 2))
        for t in range(out.shape[1]):  # the world's steps without the episode's end: a contact does not stop it
            w.begin_step(0.0, 0.0, ep.task.update(w))
            w.end_step(w.step_crowd())
            out[:, t] = p.pos[ids]
        return out

    def choose(self, logits: np.ndarray, obs: Observation, actions: np.ndarray) -> int:
        look = self.look
        scene = look._scene(obs, actions)  # the check's own pose, people's radii and static points in reach
        paths = look.paths(scene.pose, actions)
        n, n_next, n_steps, _ = paths.shape
        people = self.people_paths(np.asarray(obs.humans.id))
        steps = first_contacts_along(
            paths.reshape(n * n_next, n_steps, 2), people, scene.radius, scene.points, scene.robot_radius, look.margin
        )
        ttc = steps.reshape(n, n_next).max(axis=1)
        preferred = int(np.argmax(logits))
        level = ttc >= ttc.max()  # all that stay clear, if any do, else those with the latest contact
        return preferred if level[preferred] else int(np.argmax(np.where(level, logits, -np.inf)))


def run(mode: str, episodes: int) -> None:
    torch.set_num_threads(1)
    planner = make_planner("sdrl-complete", **({"lookahead": {"turn": 0.0}} if mode == "plain" else {}))
    check = RolledOut(planner._lookahead, mode) if mode not in ("shipped", "plain") else None
    if check is not None:
        planner._lookahead = check

    def on_step(episode: Episode) -> None:
        if check is not None:
            check.seen(episode)

    for k in range(episodes):
        condition = HELD_OUT[k % len(HELD_OUT)]
        result = run_episode(condition.make(VALIDATION_SEED_OFFSET + k), planner, on_step=on_step)
        print(json.dumps({"mode": mode, "cell": condition.label, "episode": k, "outcome": result.outcome}), flush=True)


def compare(a: str, b: str, lines: list[dict]) -> None:
    runs = {m: {line["episode"]: line for line in lines if line["mode"] == m} for m in (a, b)}
    both = sorted(set(runs[a]) & set(runs[b]))
    for cell in dict.fromkeys(runs[a][k]["cell"] for k in both):
        ks = [k for k in both if runs[a][k]["cell"] == cell]
        counts = [Counter(runs[m][k]["outcome"] for k in ks) for m in (a, b)]
        print(f"{cell:18s} {a} {dict(counts[0])}  {b} {dict(counts[1])}")
    ok = {m: {k for k in both if runs[m][k]["outcome"] == "success"} for m in (a, b)}
    only_a, only_b = len(ok[a] - ok[b]), len(ok[b] - ok[a])
    print(
        f"all {len(both)}: {a} {len(ok[a])}, {b} {len(ok[b])}; only {a} {only_a}, only {b} {only_b}, "
        f"exact McNemar p {mcnemar_exact(only_a, only_b):.2g}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", choices=MODES)
    parser.add_argument("--episodes", type=int, default=360, help="episodes, the cells in turn")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), choices=MODES, help="compare two modes from stdin")
    args = parser.parse_args()
    if args.compare:
        compare(*args.compare, [json.loads(line) for line in sys.stdin if line.strip()])
    elif args.mode:
        run(args.mode, args.episodes)
    else:
        parser.error("give a MODE or --compare A B")


if __name__ == "__main__":
    main()
