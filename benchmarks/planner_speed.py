"""Planner speed: per-step compute time of each planner in the random scenario, and the tracker's update time.

Usage::

    python benchmarks/planner_speed.py [--planners reference,mpc] [--episodes 3] [--max-steps 600]
                                       [--pedestrians 20] [--seed 0] [--tracker-frames 3000] [--tracker-walkers 20]
                                       [--world paper|real] [--clock cpu|wall] [--json out.json]

Each planner (made by name with :func:`hybridnav.planners.make_planner`,
once, then reset for every episode) drives ``--episodes`` episodes of the
``random`` scenario with ``--pedestrians`` pedestrians (seeds ``seed``,
``seed + 1``, ...), each until it ends or for ``--max-steps`` steps; with ``--world real``, episodes of the
real world's held-out conditions instead (episode ``e`` is condition ``e mod 6`` of
:func:`hybridnav.agents.train.held_out` with the validation seed ``1,100,000 + seed + e``, as
``benchmarks/hybrid_design.py`` runs them: the walking-pace robot among recorded and fitted people). Timed is
``planner.act(obs)`` alone, every step, including the first (a cold start);
building the planner is reported apart. Planners with a ``stats`` list (the
MPC) also report their own numbers: ipopt's solve time and iterations, the
tracker's share, and fallbacks.

The tracker is timed on its own: ``--tracker-walkers`` pedestrians (20) walking straight at 0.3 m/s
in random directions (bouncing off the walls of a 20 × 20 m room), detected
with 0.05 m noise, ``--tracker-frames`` frames of ``Tracker.update`` after
100 frames of warm-up; also ``Tracker.predict`` over the MPC's horizon, and, as the reference of the tracker's
chunked update, a second tracker fed the same detections that updates all its tracks in one block-diagonal call.

Times are per step in milliseconds (median, p90, p99, max) on the chosen
clock: ``cpu`` (default) is the process's CPU time, robust against other
load on the machine; ``wall`` is elapsed time. The JSON holds both.

To time another planner, add a row to :data:`PLANNERS` (name, keyword
arguments, targets) or pass any registered name with ``--planners``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

from hybridnav import scenarios
from hybridnav.agents.train import VALIDATION_SEED_OFFSET, held_out
from hybridnav.episode import Episode
from hybridnav.planners import Humans, make_planner
from hybridnav.tasks import TASKS

DT = 0.1  # [s] the world's control period


@dataclass(frozen=True)
class PlannerCase:
    """A planner to time: its registry name, constructor keywords, and targets per step [ms] (median, p99).

    ``label`` names the row (and the ``--planners`` choice) when one planner is timed with other keywords;
    ``perception_range`` [m] overrides the episode's (the lidar's 8 m): humans beyond it are not observed;
    ``baseline`` names the case whose times this one's are divided by, when both run.
    """

    name: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    targets_ms: tuple[float, float] | None = None
    note: str = ""
    label: str = ""
    perception_range: float | None = None
    baseline: str = ""  # key of the case this one is compared to (a ratio of their times in the same run)

    @property
    def key(self) -> str:
        return self.label or self.name


PLANNERS: dict[str, PlannerCase] = {
    case.key: case
    for case in (
        PlannerCase("reference", note="built-in turn-and-drive planner"),
        PlannerCase(
            "mpc",
            targets_ms=(2.0, 15.0),
            note="casadi MPC, 20 × 0.2 s horizon, Kalman tracker: one hpipm QP per step, ipopt where it is in doubt",
            baseline="mpc-ipopt",
        ),
        PlannerCase(
            "mpc",
            kwargs={"solver": "ipopt"},
            targets_ms=(10.0, 50.0),
            note="the same MPC, ipopt to convergence every step",
            label="mpc-ipopt",
        ),
        PlannerCase(
            "mpc",
            kwargs={"rescue": None},
            targets_ms=(1.5, 10.0),
            note="the same, the real-time iteration alone (no ipopt rescue)",
            label="mpc-rti",
            baseline="mpc-ipopt",
        ),
        PlannerCase(
            "sdrl+mpc",
            targets_ms=(3.0, 15.0),
            note="the hybrid: the shipped sdrl-complete's command as the MPC's reference, its MPC heading for the "
            "agent's waypoint, its turn reversals rescued",
            baseline="mpc",
        ),
        PlannerCase(
            "sdrl+mpc",
            kwargs={"local": {"rescue_reversal": math.inf}},
            targets_ms=(3.0, 15.0),
            note="the same without the reversal rescue",
            label="sdrl+mpc-norev",
            baseline="sdrl+mpc",
        ),
        PlannerCase(
            "sdrl+mpc",
            kwargs={"agent": "sdrl-complete@real"},
            targets_ms=(3.0, 15.0),
            note="the hybrid on the fourth generation's agent (``--world real``'s), its MPC heading for the agent's "
            "waypoint, its turn reversals rescued",
            label="hybrid@real",
            baseline="mpc",
        ),
        PlannerCase(
            "sdrl+mpc",
            kwargs={"agent": "sdrl-complete@real", "route": False},
            targets_ms=(3.0, 15.0),
            note="the same, its MPC aiming at the task's subgoal",
            label="hybrid-straight@real",
            baseline="hybrid@real",
        ),
        PlannerCase(
            "sdrl+mpc",
            kwargs={"agent": "sdrl-complete@real", "local": {"rescue_reversal": math.inf}},
            targets_ms=(3.0, 15.0),
            note="the same without the reversal rescue",
            label="hybrid-norev@real",
            baseline="hybrid@real",
        ),
        PlannerCase(
            "sdrl+mpc",
            kwargs={"agent": "sdrl-complete@real", "local": {"solver": "ipopt"}},
            targets_ms=(3.0, 15.0),
            note="the same on ipopt to convergence every step",
            label="hybrid-ipopt@real",
            baseline="hybrid@real",
        ),
        PlannerCase(
            "mpc",
            kwargs={"rescue_reversal": 0.01},
            targets_ms=(2.0, 15.0),
            note="the MPC, its turn reversals rescued by ipopt",
            label="mpc-rev",
            baseline="mpc",
        ),
        PlannerCase(
            "sdrl-complete@real",
            note="the fourth generation's agent with its check; the policy on one torch thread (its default)",
            baseline="sdrl-complete@real-threads",
        ),
        PlannerCase(
            "sdrl-complete@real",
            kwargs={"threads": None},
            note="the same on the caller's torch threads (torch's default: one per core)",
            label="sdrl-complete@real-threads",
        ),
        PlannerCase(
            "gate+mpc",
            targets_ms=(3.0, 15.0),
            note="the shipped gate: one decision at step 0, then its chosen part's step",
            baseline="mpc",
        ),
        PlannerCase(
            "mpc",
            kwargs={"tracker": {"detection_range": math.inf}},
            targets_ms=(10.0, 50.0),
            note="the same, every pedestrian observed and tracked (no 8 m range)",
            label="mpc-track-all",
            perception_range=math.inf,
        ),
        PlannerCase("ompl", targets_ms=(5.0, 50.0), note="OMPL RRTConnect path, replanned around pedestrians"),
        PlannerCase("ompl+reference", note="OMPL global path, its waypoints to the reference planner"),
    )
}
"""The planners timed by default, by name; any other registered name works with ``--planners`` too."""

TRACKER_TARGET_MS = 1.0  # [ms] per frame with 20 tracks


# ------------------------------------------------------------------ clocks
def percentiles(ms: np.ndarray) -> dict[str, float]:
    """Median, p90, p99, max and mean of times in milliseconds."""
    if len(ms) == 0:
        return {"n": 0}
    return {
        "n": len(ms),
        "median": float(np.median(ms)),
        "p90": float(np.percentile(ms, 90)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(np.max(ms)),
        "mean": float(np.mean(ms)),
    }


def timed(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """Call ``fn``; returns its result, wall and CPU milliseconds."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, (time.perf_counter() - w0) * 1e3, (time.process_time() - c0) * 1e3


# ------------------------------------------------------------------ planners
def scenario(world: str, e: int, n_peds: int, seed: int) -> scenarios.Scenario:
    """Episode ``e``'s scenario: the random one (``"paper"``), or a real-world held-out condition (``"real"``)."""
    if world == "paper":
        return scenarios.make("random", seed=seed + e, n_pedestrians=n_peds)
    conditions = held_out(TASKS, "real")
    return conditions[e % len(conditions)].make(VALIDATION_SEED_OFFSET + seed + e)


def bench_planner(
    case: PlannerCase, episodes: int, max_steps: int, n_peds: int, seed: int, world: str = "paper"
) -> dict[str, Any]:
    """Per-step ``act`` times of one planner over ``episodes`` episodes of ``world`` (:func:`scenario`)."""
    planner, build_wall, _ = timed(lambda: make_planner(case.name, **case.kwargs))
    wall, cpu, outcomes = [], [], []
    stats: list[dict[str, Any]] = []
    for e in range(episodes):
        ep = Episode(scenario(world, e, n_peds, seed), perception_range=case.perception_range)
        planner.reset(ep.info)
        while not ep.done and ep.world.steps < max_steps:
            obs = ep.observe()
            cmd, w_ms, c_ms = timed(lambda obs=obs: planner.act(obs))
            wall.append(w_ms)
            cpu.append(c_ms)
            ep.step(float(cmd.v), float(cmd.w))
        outcomes.append(ep.outcome or "running")
        own = getattr(getattr(planner, "local", planner), "stats", [])  # a composition's: its local planner's
        stats.extend(own if isinstance(own, list) else [])  # the OMPL planners' stats are a dict of counts
    result: dict[str, Any] = {
        "planner": case.key,
        "kwargs": case.kwargs,
        "note": case.note,
        "build_ms": build_wall,
        "steps": len(wall),
        "outcomes": outcomes,
        "act_ms": {"wall": percentiles(np.array(wall)), "cpu": percentiles(np.array(cpu))},
        "targets_ms": case.targets_ms,
    }
    if stats:
        result["own_stats"] = {
            "solve_ms": percentiles(1e3 * np.array([s["solve_time"] for s in stats])),
            "solve_cpu_ms": percentiles(1e3 * np.array([s.get("solve_cpu_time", np.nan) for s in stats])),
            "restarts": int(sum(bool(s.get("restarted", False)) for s in stats)),
            "rescues": int(sum(bool(s.get("rescued", False)) for s in stats)),
            "tracker_ms": percentiles(1e3 * np.array([s.get("tracker_time", 0.0) for s in stats])),
            "iterations": percentiles(np.array([s["iterations"] for s in stats], dtype=float)),
            "fallbacks": int(sum(bool(s["fallback"]) for s in stats)),
            "fallback_reasons": sorted({s["reason"] for s in stats if s["fallback"]}),
            "tracks": percentiles(np.array([s.get("n_tracks", 0) for s in stats], dtype=float)),
        }
        config = getattr(planner, "config", None)
        if config is not None and hasattr(config, "horizon"):
            result["horizon_s"] = config.horizon * (config.dt if config.dt is not None else DT)
    return result


# ------------------------------------------------------------------ tracker
def bench_tracker(
    frames: int, n: int = 20, seed: int = 0, horizon: int = 20, horizon_dt: float = 0.2
) -> dict[str, Any]:
    """Per-frame ``Tracker.update`` times with ``n`` straight walkers, and ``Tracker.predict`` times; the same
    detections also update a second tracker in one block-diagonal call over all its tracks (the reference of
    :data:`~baselines.tracking.UPDATE_CHUNK`'s chunks, in the same process)."""
    from unittest import mock

    from baselines import tracking
    from baselines.tracking import Tracker, TrackerConfig

    rng = np.random.default_rng(seed)
    side, speed = 20.0, 0.3
    pos = rng.uniform(1.0, side - 1.0, size=(n, 2))
    angle = rng.uniform(-np.pi, np.pi, size=n)
    vel = speed * np.column_stack([np.cos(angle), np.sin(angle)])
    config = TrackerConfig(position_noise=0.05, detection_range=np.inf)
    tracker = Tracker(config, DT, np.random.default_rng(seed + 1))
    one_block = Tracker(config, DT)
    robot = np.array([side / 2, side / 2, 0.0])
    warmup = 100
    wall, cpu, pred_wall, pred_cpu, tracks, block_wall, block_cpu = [], [], [], [], [], [], []
    for k in range(warmup + frames):
        pos += vel * DT
        bounce = (pos < 0.5) | (pos > side - 0.5)
        vel[bounce] *= -1.0
        humans = Humans(
            pos=pos.copy(),
            vel=vel.copy(),
            radius=np.full(n, 0.32),
            kind=np.zeros(n, dtype=np.int64),
            state=np.zeros(n, dtype=np.int64),
            safety_distance=np.full(n, 1.1),
            id=np.arange(n),
        )
        det = tracker.detect(humans, robot)
        _, w_ms, c_ms = timed(lambda det=det: tracker.update(det))
        _, pw, pc = timed(lambda: tracker.predict(horizon, horizon_dt))
        with mock.patch.object(tracking, "UPDATE_CHUNK", n + 1):
            _, bw, bc = timed(lambda det=det: one_block.update(det))
        if k >= warmup:
            wall.append(w_ms)
            cpu.append(c_ms)
            block_wall.append(bw)
            block_cpu.append(bc)
            pred_wall.append(pw)
            pred_cpu.append(pc)
            tracks.append(len(tracker.estimates()))
    return {
        "pedestrians": n,
        "frames": frames,
        "tracks": percentiles(np.array(tracks, dtype=float)),
        "update_ms": {"wall": percentiles(np.array(wall)), "cpu": percentiles(np.array(cpu))},
        "predict_ms": {"wall": percentiles(np.array(pred_wall)), "cpu": percentiles(np.array(pred_cpu))},
        "one_block_update_ms": {"wall": percentiles(np.array(block_wall)), "cpu": percentiles(np.array(block_cpu))},
        "chunk": tracking.UPDATE_CHUNK,
        "predict_horizon": horizon,
        "target_ms": TRACKER_TARGET_MS,
        "implementation": "filterpy predict (stacked) and update (block-diagonal state of each chunk of the "
        "associated tracks); scipy linear_sum_assignment",
    }


# ------------------------------------------------------------------ report
def fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def table(planners: list[dict[str, Any]], tracker: dict[str, Any] | None, clock: str) -> str:
    head = f"| what | steps | median | p90 | p99 | max [ms, {clock}] | notes |"
    lines = [head, "|---|---|---|---|---|---|---|"]
    for r in planners:
        t = r["act_ms"][clock]
        notes = [f"build {r['build_ms']:.0f} ms", "outcomes " + ",".join(r["outcomes"])]
        if "own_stats" in r:
            s = r["own_stats"]
            notes.append(
                f"solver median {fmt(s['solve_ms'].get('median'))} ms (wall), tracker median "
                f"{fmt(s['tracker_ms'].get('median'))} ms (wall), iterations median "
                f"{fmt(s['iterations'].get('median'), 0)} max {fmt(s['iterations'].get('max'), 0)}, "
                f"cold restarts {s['restarts']}, ipopt rescues {s['rescues']}, fallbacks {s['fallbacks']}, "
                f"tracks median {fmt(s['tracks'].get('median'), 0)} max {fmt(s['tracks'].get('max'), 0)}"
            )
        if "horizon_s" in r:
            notes.append(f"horizon {r['horizon_s']:g} s")
        lines.append(
            f"| {r['planner']} act | {r['steps']} | {fmt(t.get('median'))} | {fmt(t.get('p90'))} | "
            f"{fmt(t.get('p99'))} | {fmt(t.get('max'))} | {'; '.join(notes)} |"
        )
    if tracker is not None:
        for what in ("update", "one_block_update", "predict"):
            t = tracker[f"{what}_ms"][clock]
            note = f"{tracker['pedestrians']} walkers, tracks median {fmt(tracker['tracks'].get('median'), 0)}"
            if what == "predict":
                note += f", horizon {tracker['predict_horizon']}"
            if what == "update":
                note += f", chunks of {tracker['chunk']}"
            lines.append(
                f"| tracker {what.replace('_', ' ')} | {tracker['frames']} | {fmt(t.get('median'))} | "
                f"{fmt(t.get('p90'))} | {fmt(t.get('p99'))} | {fmt(t.get('max'))} | {note} |"
            )
    return "\n".join(lines)


def targets(planners: list[dict[str, Any]], tracker: dict[str, Any] | None, clock: str) -> list[str]:
    out = []
    for r in planners:
        if r["targets_ms"] is None:
            continue
        med, p99 = r["targets_ms"]
        t = r["act_ms"][clock]
        ok = t["median"] <= med and t["p99"] <= p99
        out.append(
            f"{'MET' if ok else 'MISSED'}: {r['planner']} median {t['median']:.2f} ms (target <= {med:g}), "
            f"p99 {t['p99']:.2f} ms (target <= {p99:g}) [{clock}]"
        )
    keyed = {r["planner"]: r for r in planners}
    for r in planners:
        base = keyed.get(PLANNERS[r["planner"]].baseline if r["planner"] in PLANNERS else "")
        if base is not None:
            t, b = r["act_ms"][clock], base["act_ms"][clock]
            out.append(
                f"RATIO: {r['planner']} / {base['planner']}: median {t['median'] / b['median']:.2f}, "
                f"p99 {t['p99'] / b['p99']:.2f}, build {r['build_ms'] / base['build_ms']:.2f} [{clock}, same run]"
            )
    if tracker is not None:
        t = tracker["update_ms"][clock]
        ok = t["median"] <= tracker["target_ms"]
        out.append(
            f"{'MET' if ok else 'MISSED'}: tracker update median {t['median']:.3f} ms for "
            f"{tracker['pedestrians']} tracks (target <= {tracker['target_ms']:g}) [{clock}]"
        )
        b = tracker["one_block_update_ms"][clock]
        out.append(
            f"RATIO: tracker update in chunks / in one block: median {t['median'] / b['median']:.2f} "
            f"[{clock}, same run]"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument(
        "--planners", default=",".join(PLANNERS), help=f"comma-separated (default {','.join(PLANNERS)})"
    )
    parser.add_argument("--episodes", type=int, default=3, help="episodes per planner (default 3)")
    parser.add_argument("--max-steps", type=int, default=600, help="steps per episode at most (default 600 = 60 s)")
    parser.add_argument("--pedestrians", type=int, default=20, help="crowd size (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    parser.add_argument(
        "--tracker-frames", type=int, default=3000, help="tracker frames to time; 0: skip (default 3000)"
    )
    parser.add_argument(
        "--tracker-walkers", type=int, default=20, help="pedestrians of the tracker's timing (default 20)"
    )
    parser.add_argument(
        "--world",
        choices=("paper", "real"),
        default="paper",
        help="paper: the random scenario (default); real: the real world's held-out conditions",
    )
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu", help="clock of the table (default cpu)")
    parser.add_argument("--json", type=Path, help="write the numbers to this file")
    args = parser.parse_args(argv)
    names = [s.strip() for s in args.planners.split(",") if s.strip()]
    if args.episodes < 1 or args.max_steps < 1 or args.pedestrians < 0 or args.tracker_frames < 0:
        parser.error("--episodes and --max-steps must be >= 1, --pedestrians and --tracker-frames >= 0")
    if args.tracker_walkers < 1:
        parser.error(f"--tracker-walkers={args.tracker_walkers} is invalid; allowed: >= 1")

    results = []
    for name in names:
        case = PLANNERS.get(name, PlannerCase(name))
        print(f"{name}: {args.episodes} episodes ...", file=sys.stderr, flush=True)
        results.append(bench_planner(case, args.episodes, args.max_steps, args.pedestrians, args.seed, args.world))
    tracker = None
    if args.tracker_frames:
        print(f"tracker: {args.tracker_frames} frames ...", file=sys.stderr, flush=True)
        tracker = bench_tracker(args.tracker_frames, args.tracker_walkers)

    print(table(results, tracker, args.clock))
    where = (
        f"random scenario, {args.pedestrians} pedestrians"
        if args.world == "paper"
        else "the real world's held-out conditions (validation seeds)"
    )
    first = args.seed + (VALIDATION_SEED_OFFSET if args.world == "real" else 0)
    print(
        f"\n{where}, {args.episodes} episodes (seeds {first}..{first + args.episodes - 1}), at most "
        f"{args.max_steps} steps each; per step act() time, first (cold) step included."
    )
    for line in targets(results, tracker, args.clock):
        print(line)
    if args.json:
        import casadi
        import filterpy
        import scipy

        report = {
            "date": date.today().isoformat(),
            "machine": {
                "platform": platform.platform(),
                "processor": platform.processor(),
                "cpus": os.cpu_count(),
                "load_average": os.getloadavg(),
                "python": platform.python_version(),
                "numpy": np.__version__,
                "casadi": casadi.__version__,
                "filterpy": filterpy.__version__,
                "scipy": scipy.__version__,
            },
            "settings": vars(args) | {"json": str(args.json)},
            "planners": results,
            "tracker": tracker,
            "clock": args.clock,
            "targets": targets(results, tracker, args.clock),
        }
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
