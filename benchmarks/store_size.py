"""Store size and speed: bytes per stored trajectory and encode/decode time, against the first format, in one run.

Usage::

    python benchmarks/store_size.py [--episodes 2] [--planner reference] [--cells random,crowd,...] [--json out.json]

Runs the first ``--episodes`` episodes of each ``paper.toml`` cell (default: every cell but the single fixed
ones) with ``--planner``, each for the protocol's 180 s at most, and encodes each trajectory (plus ``start``, as
the benchmark stores it) with :func:`eval.store.encode_trajectory` and with the first format
(``np.savez_compressed`` of the float64 arrays). Reports per cell the mean steps, the mean bytes per episode of
both and their ratio, the encode and decode times [ms, wall], and the largest read-back error of any float.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from eval import protocol as protocols
from eval.store import decode_trajectory, encode_trajectory
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner


def first_format(trajectory: dict[str, np.ndarray]) -> bytes:
    """The first store format: compressed ``.npz`` of the arrays as recorded (float64)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **trajectory)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--episodes", type=int, default=2, help="episodes per cell (default 2)")
    parser.add_argument("--planner", default="reference", help="planner that drives the episodes (default reference)")
    parser.add_argument("--cells", default="random,crowd,running,guiding,following,station,indoor")
    parser.add_argument("--json", type=Path, help="write the numbers to this file")
    args = parser.parse_args(argv)
    proto = protocols.load("paper")
    cells = [c for c in args.cells.split(",") if c]
    planner = make_planner(args.planner)
    per_cell: dict[str, dict[str, list[float]]] = {}
    for spec in protocols.select(proto, episodes=args.episodes, planners=[args.planner]):
        if spec.cell not in cells:
            continue
        scenario = spec.make_scenario()
        result = run_episode(scenario, planner, spec.timeout)
        traj = {**result.trajectory, "start": scenario.start}
        t0 = time.perf_counter()
        blob = encode_trajectory(traj)
        t1 = time.perf_counter()
        back = decode_trajectory(blob)
        t2 = time.perf_counter()
        err = max(float(np.abs(back[k] - v).max(initial=0.0)) for k, v in traj.items() if v.dtype.kind == "f")
        cell = per_cell.setdefault(spec.cell, {k: [] for k in ("steps", "new", "old", "enc", "dec", "err")})
        for k, v in zip(cell, (result.steps, len(blob), len(first_format(traj)), t1 - t0, t2 - t1, err), strict=True):
            cell[k].append(float(v))
        print(f"{spec.key}: {result.steps} steps, {len(blob)} bytes", file=sys.stderr)
    lines = [
        "| cell | episodes | steps | bytes (this format) | bytes (first format) | ratio | encode ms | decode ms "
        "| max error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    everything = {k: [x for c in per_cell.values() for x in c[k]] for k in ("steps", "new", "old", "enc", "dec", "err")}
    for name, c in [*per_cell.items(), ("all", everything)]:
        lines.append(
            f"| {name} | {len(c['new'])} | {np.mean(c['steps']):.0f} | {np.mean(c['new']):,.0f} | "
            f"{np.mean(c['old']):,.0f} | {np.mean(c['old']) / np.mean(c['new']):.1f}× | "
            f"{1e3 * np.mean(c['enc']):.0f} | {1e3 * np.mean(c['dec']):.1f} | {max(c['err']):.1e} |"
        )
    print("\n".join(lines))
    if args.json:
        args.json.write_text(json.dumps({"settings": vars(args) | {"json": str(args.json)}, "cells": per_cell}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
