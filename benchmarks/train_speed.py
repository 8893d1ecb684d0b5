"""PPO training throughput: the batched CrowdVecEnv against its loop and SB3's SubprocVecEnv, and inference time.

Runs, in one process and one after the other, a short PPO training (the
shipped agents' settings and network) on

* ``CrowdVecEnv`` (all sub-environments in this process, stepped batched:
  one numba call per stage for all of them),
* ``CrowdVecEnv(batched=False)`` (the same, each sub-environment's ``step``
  called in a loop), and
* ``SubprocVecEnv`` of single ``CrowdEnv`` (one process per sub-environment),

and reports end-to-end environment steps per second (rollouts + updates) and
their ratios; then the time of one deterministic action for one observation
with :class:`~hybridnav.agents.policy.SDRLPlanner`'s path and with SB3's
``predict``.

``--bounds`` measures instead what limits the rate: where a PPO step's time goes on
``CrowdVecEnv`` (the sub-environments' steps, the updates, and the rest: the rollout's
forward passes and SB3's buffer), the policy's forward pass against its batch size, and
PPO over sub-environment counts and torch threads, the rollout held at the shipped
2,048 steps per update so that the updates cost the same per env step in every variant.

    python benchmarks/train_speed.py [--steps 16384] [--envs 16] [--json out.json]
    python benchmarks/train_speed.py --bounds [--steps 16384] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial

import numpy as np
import torch
from stable_baselines3.common.vec_env import SubprocVecEnv

from hybridnav import scenarios
from hybridnav.agents.env import CrowdEnv
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.agents.train import TrainConfig, make_model
from hybridnav.agents.vec_env import CrowdVecEnv
from hybridnav.episode import Episode
from hybridnav.tasks import TASKS

ENV_KWARGS = {"scenario": "random", "task": TASKS, "observation": "complete", "scenario_params": {"n_pedestrians": 20}}


def ppo_steps_per_second(env, steps: int, config: TrainConfig) -> float:
    return steps / ppo_phases(env, steps, config)["total"]


def ppo_phases(env, steps: int, config: TrainConfig) -> dict[str, float]:
    """Seconds of ``steps`` PPO env steps on ``env`` (after a rollout's warm-up: numba, torch): in all, in the
    sub-environments' steps, in the updates, and the rest of the rollouts (forward passes, SB3's buffer)."""
    model = make_model(config, env)
    model.learn(config.n_steps * env.num_envs)
    spent = {"env": 0.0, "updates": 0.0}

    def timed(part: str, fn):
        def call(*args, **kwargs):
            t = time.perf_counter()
            out = fn(*args, **kwargs)
            spent[part] += time.perf_counter() - t
            return out

        return call

    env.step_wait = timed("env", env.step_wait)
    model.train = timed("updates", model.train)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    total = time.perf_counter() - start
    env.close()
    return {"total": total, **spent, "rollout_rest": total - sum(spent.values())}


def inference_ms(planner: SDRLPlanner, repeats: int = 500) -> tuple[float, float]:
    """Median ms of one action: the planner's direct path, and SB3's ``predict`` on the same observation."""
    episode = Episode(scenarios.make("crowd", seed=0))
    planner.reset(episode.info)
    obs = episode.observe()
    x = planner.encoder.encode(obs)

    def median(fn) -> float:
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return 1e3 * float(np.median(times))

    return median(lambda: planner.act(obs)), median(lambda: planner.policy.predict(x, deterministic=True))


SWEEP = ((16, 1), (32, 1), (64, 1), (16, 2))  # (sub-environments, torch threads)
ROLLOUT = 2048  # env steps per PPO update: the shipped n_steps × n_envs (128 × 16)


def forward_ms(batches: tuple[int, ...] = (1, 16, 32, 64, 512), repeats: int = 100) -> dict[int, float]:
    """Median ms of one forward pass of the policy (as the rollouts call it) per batch size."""
    env = CrowdVecEnv(16, seed=0, **ENV_KWARGS)
    policy = make_model(TrainConfig(n_envs=16), env).policy
    obs = env.reset()
    out = {}
    with torch.no_grad():
        for b in batches:
            x = torch.as_tensor(np.repeat(obs[:1], b, axis=0))
            times = []
            for _ in range(repeats + 10):
                t = time.perf_counter()
                policy(x)
                times.append(time.perf_counter() - t)
            out[b] = 1e3 * float(np.median(times[10:]))
    env.close()
    return out


def bounds(steps: int) -> dict[str, object]:
    split = ppo_phases(CrowdVecEnv(16, seed=0, **ENV_KWARGS), steps, TrainConfig(n_envs=16))
    sweep = {}
    for envs, threads in SWEEP:
        torch.set_num_threads(threads)
        config = TrainConfig(n_envs=envs, n_steps=ROLLOUT // envs)
        sweep[f"{envs}x{threads}"] = ppo_steps_per_second(CrowdVecEnv(envs, seed=0, **ENV_KWARGS), steps, config)
    torch.set_num_threads(1)
    forward = forward_ms()
    print(f"| part of {steps:,} PPO env steps (16 sub-envs, 1 thread) | s | µs per env step |\n|---|---|---|")
    for part, seconds in split.items():
        print(f"| {part} | {seconds:.2f} | {1e6 * seconds / steps:.0f} |")
    print("\n| policy forward pass, batch | " + " | ".join(map(str, forward)) + " |")
    print("|---|" + "---|" * len(forward))
    print("| ms | " + " | ".join(f"{ms:.2f}" for ms in forward.values()) + " |")
    print(f"\n| sub-envs × torch threads (rollout {ROLLOUT}) | PPO env steps/s |\n|---|---|")
    for name, rate in sweep.items():
        print(f"| {name} | {rate:,.0f} |")
    return {"phases_s": split, "forward_ms": forward, "ppo_steps_per_s": sweep, "steps": steps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=16384, help="timed PPO steps per env kind")
    parser.add_argument("--envs", type=int, default=16, help="sub-environments")
    parser.add_argument("--json", default=None)
    parser.add_argument("--bounds", action="store_true", help="what limits the rate (see the module docstring)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.bounds:
        result = bounds(args.steps)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(result, f, indent=2)
        return
    config = TrainConfig(n_envs=args.envs)
    batched = ppo_steps_per_second(CrowdVecEnv(args.envs, seed=0, **ENV_KWARGS), args.steps, config)
    loop = ppo_steps_per_second(CrowdVecEnv(args.envs, seed=0, batched=False, **ENV_KWARGS), args.steps, config)
    subproc = ppo_steps_per_second(
        SubprocVecEnv([partial(CrowdEnv, **ENV_KWARGS) for _ in range(args.envs)]), args.steps, config
    )
    direct, sb3 = inference_ms(SDRLPlanner("sdrl-complete", lookahead=0.0))
    checked, _ = inference_ms(SDRLPlanner("sdrl-complete"))  # with the lookahead (its default horizon)
    result = {
        "envs": args.envs,
        "ppo_steps_per_s_crowdvecenv": round(batched),
        "ppo_steps_per_s_crowdvecenv_loop": round(loop),
        "ppo_steps_per_s_subprocvecenv": round(subproc),
        "ratio": round(batched / subproc, 2),
        "ratio_batched_loop": round(batched / loop, 2),
        "inference_ms_planner": round(direct, 3),
        "inference_ms_sb3_predict": round(sb3, 3),
        "inference_ms_planner_lookahead": round(checked, 3),
    }
    print(f"| env ({args.envs} sub-envs) | PPO env steps/s |\n|---|---|")
    print(f"| CrowdVecEnv | {batched:,.0f} |\n| CrowdVecEnv(batched=False) | {loop:,.0f} |")
    print(f"| SubprocVecEnv | {subproc:,.0f} |")
    print(f"ratio CrowdVecEnv / loop: {batched / loop:.2f}, / SubprocVecEnv: {batched / subproc:.2f}")
    print(f"one action, one observation: {direct:.3f} ms (SDRLPlanner), {sb3:.3f} ms (SB3 predict)")
    print(f"the same with the lookahead: {checked:.3f} ms")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
