"""Environment speed: CrowdEnv steps per second, alone and batched, against SB3's vectorised envs.

Usage::

    python benchmarks/env_speed.py [--seconds S] [--sizes 8,16,32] [--json out.json] [--profile]
                                   [--skip-sb3] [--skip-workers] [--task navigation|guiding|following|all]

Every run uses the complete observation in the ``random`` scenario with 20
pedestrians (task navigation unless ``--task``, 180 s time limit) and uniformly random
discrete actions drawn beforehand from a fixed seed; episodes that end are
reset (random actions collide often, so resets are part of the cost, as in
training). Measured, each for ``S`` seconds after a warm-up (numba JIT):

* ``CrowdEnv``: one environment, ``env.step`` (+ ``env.reset`` on an end);
* ``CrowdVecEnv(n)``: the batched env in this process (``workers=1``; the
  world, lidar, observation and reward of all n envs one numba call each),
  the same with ``batched=False`` (each env's ``step`` in a loop: the
  reference of the "× loop" column), and with ``workers=2`` (two
  processes, each stepping n/2 envs, shared-memory observations);
* SB3's ``DummyVecEnv`` of ``n`` CrowdEnv and ``SubprocVecEnv`` of 2 CrowdEnv
  (one process each) and of ``n`` CrowdEnv (``n`` processes).

Rates are environment steps per wall-clock second (a batched step of n envs
counts n), the median of five slices, the configurations measured in turn
(interleaved), so that a drifting load hits all alike; on a loaded machine
they are lower bounds. "Steps per CPU s" counts the CPU time of the process
and of its env's workers (``/proc``), which other load does not dilute.
``--profile`` adds a breakdown of a single env's step (direct timings of
its parts, and cProfile's top functions). Results are reported, not asserted.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import sys
import time
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

from hybridnav.agents.env import CrowdEnv
from hybridnav.agents.vec_env import CrowdVecEnv
from hybridnav.tasks import TASKS

ENV_KWARGS: dict[str, Any] = {
    "scenario": "random",
    "task": "navigation",
    "observation": "complete",
    "scenario_params": {"n_pedestrians": 20},
}
SEED = 2026
ROUNDS = 5  # interleaved slices per configuration
WARMUP_STEPS = 50
N_ACTIONS = 6
TARGET_SINGLE = 5_000.0  # [steps/s] one env on one core
TARGET_BATCH = 30_000.0  # [steps/s] batched env, aggregate on the machine (issue 10: 32 envs; aim 50,000)


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time [s] of the processes ``pids`` (Linux ``/proc``; this process only elsewhere)."""
    if not os.path.exists("/proc/self/stat"):
        return time.process_time()
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    return total


class Runner:
    """One measured configuration: ``step()`` advances ``steps_per_call`` env steps."""

    def __init__(self, name: str, n_envs: int, env: Any) -> None:
        self.name, self.n_envs, self.env = name, n_envs, env
        self.actions = np.random.default_rng(SEED).integers(N_ACTIONS, size=(10_000, n_envs))
        self.k = 0
        self.episodes = 0
        self.wall_rates: list[float] = []
        self.cpu_rates: list[float] = []
        if isinstance(env, CrowdEnv):
            env.reset(seed=SEED)
        else:
            env.seed(SEED)
            env.reset()
        for _ in range(max(WARMUP_STEPS // n_envs, 3)):  # numba: load the compiled kernels
            self.step()

    def step(self) -> None:
        a = self.actions[self.k % len(self.actions)]
        self.k += 1
        if isinstance(self.env, CrowdEnv):
            _, _, terminated, truncated, _ = self.env.step(a[0])
            if terminated or truncated:
                self.env.reset()
                self.episodes += 1
        else:
            self.episodes += int(self.env.step(a)[2].sum())

    def pids(self) -> list[int]:
        """This process and the env's worker processes (their CPU time counts too)."""
        procs = getattr(self.env, "_procs", None) or getattr(self.env, "processes", None) or []
        return [os.getpid(), *(p.pid for p in procs)]

    def slice(self, seconds: float) -> None:
        """Step for ``seconds``; record env steps per wall second and per CPU second of all its processes."""
        n = 0
        pids = self.pids()
        wall0, cpu0 = time.perf_counter(), cpu_seconds(pids)
        while True:
            self.step()
            n += 1
            wall = time.perf_counter() - wall0
            if wall >= seconds:
                break
        cpu = cpu_seconds(pids) - cpu0
        self.wall_rates.append(n * self.n_envs / wall)
        self.cpu_rates.append(n * self.n_envs / cpu if cpu > 0 else float("inf"))

    def result(self) -> dict[str, Any]:
        return {
            "env": self.name,
            "n_envs": self.n_envs,
            "steps_per_s": float(np.median(self.wall_rates)),
            "steps_per_cpu_s": float(np.median(self.cpu_rates)),  # CPU of this process and its env workers
            "slice_rates": self.wall_rates,
            "mean_episode_steps": self.k * self.n_envs / max(self.episodes, 1),
        }

    def close(self) -> None:
        self.env.close()


def make_env() -> CrowdEnv:
    return CrowdEnv(**ENV_KWARGS)


def timed_parts(steps: int, block: int = 500) -> dict[str, float]:
    """µs per step of each part of a single env's step, timed directly (no profiler), and the whole step.

    Blocks of ``block`` steps alternate between timing the parts and timing
    whole ``env.step`` calls, so that both see the same load.
    """
    env = make_env()
    actions = np.random.default_rng(SEED).integers(N_ACTIONS, size=2 * steps)
    env.reset(seed=SEED)
    for k in range(WARMUP_STEPS):
        env.step(actions[k])
        if env.episode.done:
            env.reset()
    env.reset(seed=SEED)
    names = (
        "Episode.step (task + world)",
        "World.scan (lidar)",
        "Episode.observe (rest)",
        "encoder.encode",
        "reward",
        "CrowdEnv.reset (on episode end)",
    )
    acc = dict.fromkeys(names, 0.0)
    whole = 0.0
    clock = time.perf_counter
    for k in range(2 * steps):
        if (k // block) % 2:  # whole steps
            t0 = clock()
            _, _, terminated, truncated, _ = env.step(actions[k])
            if terminated or truncated:
                env.reset()
            whole += clock() - t0
            continue
        t0 = clock()
        env.episode.step(*env.command(actions[k]))
        t1 = clock()
        env.episode.world.scan()
        t2 = clock()
        obs = env.episode.observe()
        t3 = clock()
        env.encoder.encode(obs)
        t4 = clock()
        env.reward_function(env.episode)
        t5 = clock()
        if env.episode.done:
            env.reset()
        t6 = clock()
        for name, dt in zip(names, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5), strict=True):
            acc[name] += dt
    out = {name: 1e6 * t / steps for name, t in acc.items()}
    out["CrowdEnv.step + reset, whole"] = 1e6 * whole / steps
    out["env wrapper (whole - parts)"] = out["CrowdEnv.step + reset, whole"] - 1e6 * sum(acc.values()) / steps
    return out


def profile_single(steps: int) -> dict[str, Any]:
    """Where a single env's step spends its time: direct timings of its parts, and cProfile's top own times."""
    parts = timed_parts(steps)
    env = make_env()
    actions = np.random.default_rng(SEED).integers(N_ACTIONS, size=steps)
    env.reset(seed=SEED)

    def run() -> None:
        for k in range(steps):
            _, _, terminated, truncated, _ = env.step(actions[k])
            if terminated or truncated:
                env.reset()

    profiler = cProfile.Profile()
    profiler.runcall(run)
    stats = pstats.Stats(profiler).stats  # {(file, line, name): (cc, nc, own, cumulative, callers)}
    total = sum(v[2] for v in stats.values())
    top = sorted(stats.items(), key=lambda kv: kv[1][2], reverse=True)[:20]
    return {
        "steps": steps,
        "parts_us_per_step": parts,
        "profiled_us_per_step": 1e6 * total / steps,
        "top_own_time": [
            {
                "function": f"{Path(k[0]).parent.name}/{Path(k[0]).name}:{k[1]}({k[2]})",
                "us_per_step": 1e6 * v[2] / steps,
                "cumulative_us_per_step": 1e6 * v[3] / steps,
            }
            for k, v in top
        ],
    }


def make_runners(sizes: list[int], sb3: bool, workers: bool) -> list[Runner]:
    runners = [Runner("CrowdEnv", 1, make_env())]
    if sb3:
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        runners.append(Runner("SubprocVecEnv", 2, SubprocVecEnv([make_env] * 2)))
    for n in sizes:
        runners.append(Runner("CrowdVecEnv(workers=1)", n, CrowdVecEnv(n, **ENV_KWARGS)))
        runners.append(Runner("CrowdVecEnv(batched=False)", n, CrowdVecEnv(n, batched=False, **ENV_KWARGS)))
        if workers:
            runners.append(Runner("CrowdVecEnv(workers=2)", n, CrowdVecEnv(n, workers=2, **ENV_KWARGS)))
        if sb3:
            runners.append(Runner("DummyVecEnv", n, DummyVecEnv([make_env] * n)))
            if n == min(sizes):
                runners.append(Runner("SubprocVecEnv", n, SubprocVecEnv([make_env] * n)))
    return runners


def run_all(seconds: float, sizes: list[int], sb3: bool, workers: bool) -> list[dict[str, Any]]:
    """Measure every configuration in :data:`ROUNDS` interleaved slices (drifting load hits all alike)."""
    runners = make_runners(sizes, sb3, workers)
    try:
        for r in range(ROUNDS):
            print(f"round {r + 1}/{ROUNDS}", file=sys.stderr, flush=True)
            for runner in runners:
                runner.slice(seconds / ROUNDS)
    finally:
        for runner in runners:
            runner.close()
    return [runner.result() for runner in runners]


def table(rows: list[dict[str, Any]]) -> str:
    single = next(r["steps_per_s"] for r in rows if r["env"] == "CrowdEnv")
    by = {(r["env"], r["n_envs"]): r["steps_per_s"] for r in rows}
    out = [
        "| env | sub-envs | steps/s (wall) | steps per CPU s | × one CrowdEnv | × loop (same n) "
        "| × DummyVecEnv (same n) |",
        "|---|---|---|---|---|---|---|",
    ]

    def ratio(r: dict[str, Any], env: str) -> str:
        other = by.get((env, r["n_envs"]))
        return f"{r['steps_per_s'] / other:.2f}" if other else "—"

    for r in rows:
        loop, dummy = ratio(r, "CrowdVecEnv(batched=False)"), ratio(r, "DummyVecEnv")
        out.append(
            f"| {r['env']} | {r['n_envs']} | {r['steps_per_s']:,.0f} | {r['steps_per_cpu_s']:,.0f} "
            f"| {r['steps_per_s'] / single:.2f} | {loop} | {dummy} |"
        )
    return "\n".join(out)


def profile_table(p: dict[str, Any]) -> str:
    parts = p["parts_us_per_step"]
    whole = parts["CrowdEnv.step + reset, whole"]
    out = [f"Single CrowdEnv step, timed parts ({p['steps']} steps, random actions, resets included):", ""]
    out += ["| part | µs/step | share |", "|---|---|---|"]
    out += [f"| {name} | {us:.1f} | {us / whole:.0%} |" for name, us in parts.items()]
    out += ["", f"cProfile top own time ({p['profiled_us_per_step']:.0f} µs/step under the profiler):", ""]
    out += ["| function | own µs/step | cumulative µs/step |", "|---|---|---|"]
    out += [
        f"| {t['function']} | {t['us_per_step']:.1f} | {t['cumulative_us_per_step']:.1f} |" for t in p["top_own_time"]
    ]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="time per measurement [s] (default 5)")
    parser.add_argument("--sizes", default="8,16,32", help="batched sub-env counts (default 8,16,32)")
    parser.add_argument("--json", type=Path, help="write the numbers to this file")
    parser.add_argument("--profile", action="store_true", help="add a cProfile breakdown of a single env step")
    parser.add_argument("--profile-steps", type=int, default=20_000, help="steps profiled (default 20000)")
    parser.add_argument("--skip-sb3", action="store_true", help="no DummyVecEnv / SubprocVecEnv comparison")
    parser.add_argument("--skip-workers", action="store_true", help="no CrowdVecEnv(workers=2)")
    parser.add_argument(
        "--task", choices=(*TASKS, "all"), default="navigation", help="the envs' task (all: drawn per episode)"
    )
    args = parser.parse_args(argv)
    ENV_KWARGS["task"] = TASKS if args.task == "all" else args.task
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    if not sizes or min(sizes) < 2 or not args.seconds > 0:
        parser.error("--sizes must be integers >= 2 and --seconds > 0")

    rows = run_all(args.seconds, sizes, sb3=not args.skip_sb3, workers=not args.skip_workers)
    print(table(rows))
    single = rows[0]["steps_per_s"]
    best = max(r["steps_per_s"] for r in rows if r["env"] == "CrowdVecEnv(workers=1)")
    print()
    for label, got, target in (("one env", single, TARGET_SINGLE), ("batched", best, TARGET_BATCH)):
        print(f"target {label} >= {target:,.0f} steps/s: {got:,.0f} -> {'met' if got >= target else 'NOT met'}")
    profile = None
    if args.profile:
        profile = profile_single(args.profile_steps)
        print()
        print(profile_table(profile))
    if args.json:
        load = os.getloadavg() if hasattr(os, "getloadavg") else None
        args.json.write_text(
            json.dumps(
                {
                    "benchmark": "env_speed",
                    "date": date.today().isoformat(),
                    "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg": load},
                    "python": platform.python_version(),
                    "env_kwargs": ENV_KWARGS,
                    "seconds": args.seconds,
                    "rows": rows,
                    "profile": profile,
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
