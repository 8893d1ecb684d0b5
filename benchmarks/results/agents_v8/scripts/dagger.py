"""DAgger probe (Ross et al. 2011): can the agents' policy copy the MPC when it is taught on its own states?

The MPC is the better planner (validation 0.83 in the random and crowd cells against the reference planner's
0.69), but its offline clone succeeded in only 0.53 (``../agents_v7``, trial U): a clone drifts into states its
teacher never visited. DAgger lets the learner drive and the teacher label what the learner sees:

* iteration 0: clone a fresh ``complete`` policy (SARL network, ``TrainConfig``'s defaults) on the quick
  trials' MPC demonstrations (``runs/quick/demonstrations-mpc.npz``: 200 episodes of the random scenario,
  open room, 20 people, the MPC's actions snapped to the six discrete ones, 20 % executed noise);
* iteration i: ``--episodes`` new episodes (seeds of their own) driven by the last policy, the teacher's
  action executed instead on a share ``beta**i`` of the steps, every step labelled by the MPC; the labels
  are added to the set and a fresh policy is cloned on all of it.

Each iteration's policy is validated on the first 120 of the quick trials' validation episodes (random and
crowd, 60 each, ``quick_validate.py``'s seeds) and written to ``OUT/iter<i>.pt/.json``; one JSON line per
iteration goes to ``OUT/dagger.jsonl`` (rerun to continue after the last finished iteration):

    .venv/bin/python benchmarks/results/agents_v8/scripts/dagger.py runs/dagger --iterations 3 --workers 2
    .venv/bin/python benchmarks/results/agents_v8/scripts/dagger.py runs/dagger --compare mpc,reference
"""

import argparse
import json
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch

from hybridnav import scenarios
from hybridnav.agents.config import TrainConfig
from hybridnav.agents.env import DISCRETE_ACTIONS
from hybridnav.agents.imitation import DEMONSTRATION_SEED_OFFSET, Demonstrations, clone, nearest_action
from hybridnav.agents.observation import ObservationEncoder
from hybridnav.agents.policy import SDRLPlanner, save_policy
from hybridnav.agents.train import HELD_OUT, VALIDATION_SEED_OFFSET, Stage, make_env, make_model
from hybridnav.episode import run_episode
from hybridnav.interface import Command
from hybridnav.planners import make_planner

VALIDATION = tuple(c for c in HELD_OUT if c.label in ("random", "crowd"))
STAGE = Stage(("random",), 20, smooth=False)  # the quick trials' stage (the demonstrations' conditions)
SEED0 = DEMONSTRATION_SEED_OFFSET + 50_000  # the DAgger episodes' seeds: after the demonstrations' 200


class Labeller:
    """Drives with ``driver`` (or the teacher's snapped action on a share ``beta`` of the steps) and records
    the ``complete`` observation and the teacher's snapped action at every step."""

    def __init__(self, driver, teacher, beta: float, rng: np.random.Generator) -> None:
        self.driver, self.teacher, self.beta, self.rng = driver, teacher, beta, rng
        self.encoder = ObservationEncoder("complete", waypoints=True)
        self.x: list[np.ndarray] = []
        self.y: list[int] = []

    def reset(self, info) -> None:
        for part in (self.driver, self.teacher, self.encoder):
            part.reset(info)

    def act(self, obs) -> Command:
        self.x.append(self.encoder.encode(obs).astype(np.float32))
        command = self.teacher.act(obs)
        label = nearest_action(float(command.v), float(command.w))
        self.y.append(label)
        own = self.driver.act(obs)  # every step, so that its held action and history stay its own
        if self.rng.random() < self.beta:
            v, w = DISCRETE_ACTIONS[label]
            return Command(float(v), float(w))
        return own


def _labelled(scenario, driver: str, teacher: str, beta: float):
    torch.set_num_threads(1)
    labeller = Labeller(SDRLPlanner(driver), make_planner(teacher), beta, np.random.default_rng(scenario.seed))
    outcome = run_episode(scenario, labeller).outcome
    x = np.array(labeller.x, dtype=np.float32).reshape(-1, ObservationEncoder("complete").size)
    return x, np.array(labeller.y, dtype=np.int64), outcome


def _outcome(k: int, name: str) -> bool:
    torch.set_num_threads(1)
    planner = SDRLPlanner(name) if Path(f"{name}.pt").exists() else make_planner(name)
    condition = VALIDATION[k % len(VALIDATION)]
    return run_episode(condition.make(VALIDATION_SEED_OFFSET + k), planner).outcome == "success"


def validate(name: str, episodes: int, pool) -> dict[str, float]:
    """Success of the agent file or planner ``name`` on the first ``episodes`` quick validation episodes."""
    ok = list(pool.map(partial(_outcome, name=name), range(episodes)))
    per = {c.label: float(np.mean(ok[i :: len(VALIDATION)])) for i, c in enumerate(VALIDATION)}
    return {"success": float(np.mean(ok)), **{f"success_{k}": v for k, v in per.items()}}


def joined(*parts: Demonstrations) -> Demonstrations:
    """The steps and outcomes of ``parts``, in order."""
    return Demonstrations(
        np.concatenate([p.observations_complete for p in parts]),
        np.concatenate([p.actions for p in parts]),
        tuple(o for p in parts for o in p.outcomes),
    )


def fit(data: Demonstrations, out: Path, seed: int, action_repeat: int) -> dict:
    """A fresh policy cloned on ``data``, written to ``out``; the clone's record."""
    config = TrainConfig(agent="complete", seed=seed, action_repeat=action_repeat)
    env = make_env(config, STAGE)
    model = make_model(config, env)
    env.close()
    started = time.time()
    losses = clone(model.policy, data, "complete", epochs=config.imitation_epochs, seed=seed)
    meta = {
        "variant": "complete",
        "history": config.history,
        "waypoints": config.waypoints,
        "action_repeat": action_repeat,
        "network": config.network,
        "dagger": {"steps": len(data.actions), "losses": losses},
    }
    save_policy(model.policy, out, meta)
    return {"clone_s": round(time.time() - started, 1), "loss": round(losses[-1], 4), "steps": len(data.actions)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--demonstrations", default="runs/quick/demonstrations-mpc.npz")
    parser.add_argument("--teacher", default="mpc")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=100, help="new labelled episodes per iteration")
    parser.add_argument("--beta", type=float, default=0.5, help="the teacher drives a share beta**i of the steps")
    parser.add_argument("--validation", type=int, default=120)
    parser.add_argument("--action-repeat", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--compare", default="", help="validate these planners or agent files instead (a,b,...)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "dagger.jsonl"
    torch.set_num_threads(1)
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        if args.compare:
            for name in args.compare.split(","):
                t0 = time.time()
                scores = validate(name, args.validation, pool)
                print(json.dumps({"name": name, "wall_s": round(time.time() - t0, 1), **scores}), flush=True)
            return
        done = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
        data = Demonstrations.load(args.demonstrations)
        for i in range(1, len(done)):  # the labels of the iterations already run
            data = joined(data, Demonstrations.load(args.out / f"labels{i}.npz"))
        for i in range(len(done), args.iterations + 1):
            t0 = time.time()
            record: dict = {"iteration": i}
            if i:
                beta = args.beta**i
                runs = list(scenarios.rotation(args.episodes, SEED0 + 1000 * i, STAGE.scenarios, ("navigation",)))
                work = partial(_labelled, driver=str(args.out / f"iter{i - 1}"), teacher=args.teacher, beta=beta)
                parts = [Demonstrations(x, y, (o,)) for x, y, o in pool.map(work, runs)]
                part = joined(*parts)
                part.save(args.out / f"labels{i}.npz")
                data = joined(data, part)
                record |= {"beta": beta, "driven_outcomes": dict(Counter(part.outcomes)), "label_s": time.time() - t0}
            record |= fit(data, args.out / f"iter{i}", seed=i, action_repeat=args.action_repeat)
            record |= validate(str(args.out / f"iter{i}"), args.validation, pool)
            record["wall_s"] = round(time.time() - t0, 1)
            print(json.dumps(record), flush=True)
            with log.open("a") as f:
                f.write(json.dumps(record) + "\n")


if __name__ == "__main__":
    main()
