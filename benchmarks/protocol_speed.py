"""Benchmark protocol speed: episodes per minute per planner with 1 and 2 workers, and the paper protocol's wall time.

Usage::

    python benchmarks/protocol_speed.py [--planners reference,mpc] [--cells random,running,guiding,station]
                                        [--episodes 2] [--workers 1,2] [--json out.json]

For each planner (default: every planner of ``quick.toml`` that can be made
here) it runs a slice of ``quick.toml`` — the ``--cells`` that list the
planner, at most ``--episodes`` episodes each — once per worker count, with
:func:`eval.runner.run_protocol` (local backend) into a temporary folder, and
reports:

* episodes per minute: episodes / wall-clock time of the whole run (worker
  start-up included, as a user sees it);
* the mean episode time [s]: the workers' own ``wall_s`` per episode (the 1-worker run);
* the speed-up of each worker count over the sum of the 1-worker episode times.

The projection of ``paper.toml``: every paper episode of a measured planner
costs the mean 1-worker episode time of its (planner, cell), or of the
planner's measured cells with the same task and map, or of all its measured
cells; the sum, divided by the measured speed-up, is the wall time with that
many workers. Planners that cannot be made here (missing weights or
dependencies) are listed and left out of the projection. Episode times vary a
lot (a timeout runs 1800 steps, a success a few hundred), so with a few
episodes per cell the projection is a rough guide; other load on the machine
(training runs) slows everything down and is reported (load average).

Markdown goes to stdout, progress to stderr; ``--json FILE`` writes every number.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from eval import protocol as protocols
from eval.runner import run_protocol, usable_planners
from eval.store import Store

DEFAULT_CELLS = ("random", "running", "guiding", "following", "station")


def measure(
    proto: protocols.Protocol, planner: str, workers: int, episodes: int, folder: Path
) -> dict[str, Any] | None:
    """Run ``planner`` on ``proto``'s cells with ``workers`` workers; its rates and per-episode times."""
    cells = tuple(c for c in proto.cells if planner in proto.cell_planners(c))
    if not cells:
        return None
    sub = dataclasses.replace(proto, cells=cells)
    out = folder / f"{planner.replace(':', '_')}__w{workers}"
    summary = run_protocol(sub, out, workers=workers, episodes=episodes, planners=[planner], progress=False)
    with Store.open(out) as store:
        rows = store.rows()
    return {
        "planner": planner,
        "workers": workers,
        "episodes": len(rows),
        "wall_s": summary.wall_s,
        "episodes_per_min": 60.0 * len(rows) / summary.wall_s,
        "episode_wall_s": {r["key"]: r["wall_s"] for r in rows},
        "cells": {r["key"]: (r["cell"], r["task"], r["map"]) for r in rows},
        "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in sorted({r["outcome"] for r in rows})},
        "errors": summary.errors,
    }


def project(paper: protocols.Protocol, serial: dict[str, dict[str, Any]]) -> dict[str, float]:
    """Sum of the estimated 1-worker episode times [s] of the paper protocol, per measured planner."""
    totals: dict[str, float] = defaultdict(float)
    for planner, run in serial.items():
        by_cell, by_kind, everything = defaultdict(list), defaultdict(list), []
        for key, wall in run["episode_wall_s"].items():
            cell, task, the_map = run["cells"][key]
            by_cell[cell].append(wall)
            by_kind[(task, the_map)].append(wall)
            everything.append(wall)
        for cell in paper.cells:
            if planner not in paper.cell_planners(cell):
                continue
            times = by_cell.get(cell.label) or by_kind.get((cell.task, cell.map)) or everything
            totals[planner] += cell.episodes * statistics.fmean(times)
    return dict(totals)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--planners", default=None, help="comma-separated (default: quick.toml's usable planners)")
    parser.add_argument("--cells", default=",".join(DEFAULT_CELLS), help="quick.toml cells to run (labels)")
    parser.add_argument("--episodes", type=int, default=2, help="at most this many episodes per cell (default: 2)")
    parser.add_argument("--workers", default="1,2", help="worker counts; the first is the baseline (default: 1,2)")
    parser.add_argument("--json", type=Path, default=None, help="write every number to this file")
    args = parser.parse_args(argv)

    quick, paper = protocols.load("quick"), protocols.load("paper")
    labels = [c.strip() for c in args.cells.split(",") if c.strip()]
    unknown = sorted(set(labels) - {c.label for c in quick.cells})
    if unknown:
        parser.error(f"argument --cells: {unknown} not in quick.toml; allowed: {[c.label for c in quick.cells]}")
    sliced = dataclasses.replace(quick, cells=tuple(c for c in quick.cells if c.label in labels))
    worker_counts = [int(w) for w in args.workers.split(",")]
    requested = [p.strip() for p in args.planners.split(",")] if args.planners else None
    planners, skipped = usable_planners(quick, requested)
    runs: dict[int, dict[str, dict[str, Any]]] = {w: {} for w in worker_counts}
    with tempfile.TemporaryDirectory(prefix="protocol_speed_") as tmp:
        for planner in planners:
            for w in worker_counts:
                t0 = time.perf_counter()
                print(f"{planner}: {w} worker(s) ...", file=sys.stderr, flush=True)
                result = measure(sliced, planner, w, args.episodes, Path(tmp))
                if result is not None:
                    runs[w][planner] = result
                    print(f"  {result['episodes']} episodes in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    base = worker_counts[0]
    serial = runs[base]
    table = []
    for planner, r in serial.items():
        serial_sum = sum(r["episode_wall_s"].values())
        line: dict[str, Any] = {
            "planner": planner,
            "episodes": r["episodes"],
            "mean_episode_s": serial_sum / r["episodes"],
            "outcomes": r["outcomes"],
        }
        for w in worker_counts:
            if planner in runs[w]:
                line[f"episodes_per_min_w{w}"] = runs[w][planner]["episodes_per_min"]
                line[f"speedup_w{w}"] = serial_sum / runs[w][planner]["wall_s"]
        table.append(line)
    totals = project(paper, serial)
    speedups = {
        w: sum(sum(serial[p]["episode_wall_s"].values()) for p in runs[w]) / sum(runs[w][p]["wall_s"] for p in runs[w])
        for w in worker_counts
        if runs[w]
    }
    paper_serial_s = sum(totals.values())
    projection = {f"w{w}": paper_serial_s / s for w, s in speedups.items()}
    paper_total = len(protocols.expand(paper))
    paper_measured = sum(1 for s in protocols.expand(paper) if s.planner in totals)

    print(f"# Protocol speed on {platform.node()} ({os.cpu_count()} CPUs, load average {os.getloadavg()})\n")
    print(f"Slice of quick.toml: cells {labels}, at most {args.episodes} episodes per cell.\n")
    head = ["planner", "episodes", "mean episode [s]"]
    head += [f"ep/min, {w} worker(s)" for w in worker_counts] + [f"speed-up {w}" for w in worker_counts[1:]]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for line in table:
        cells = [line["planner"], str(line["episodes"]), f"{line['mean_episode_s']:.2f}"]
        cells += [f"{line.get(f'episodes_per_min_w{w}', float('nan')):.1f}" for w in worker_counts]
        cells += [f"{line.get(f'speedup_w{w}', float('nan')):.2f}" for w in worker_counts[1:]]
        print("| " + " | ".join(cells) + " |")
    if skipped:
        print("\nNot measured (cannot be made here):\n")
        for name, why in skipped.items():
            print(f"- {name}: {why}")
    print(
        f"\n## Projected wall time of paper.toml ({paper_measured} of its {paper_total} episodes: measured planners)\n"
    )
    for planner, seconds in totals.items():
        print(f"- {planner}: {seconds / 3600:.2f} h of episode time (1 worker)")
    for w, seconds in projection.items():
        print(f"- total with {w[1:]} worker(s): {seconds / 3600:.2f} h (speed-up {speedups[int(w[1:])]:.2f})")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "machine": {"host": platform.node(), "cpus": os.cpu_count(), "loadavg": os.getloadavg()},
                    "slice": {"cells": labels, "episodes": args.episodes},
                    "table": table,
                    "runs": {str(w): runs[w] for w in worker_counts},
                    "skipped": skipped,
                    "paper": {
                        "episodes": paper_total,
                        "measured_episodes": paper_measured,
                        "serial_episode_s": totals,
                        "speedup": {str(w): s for w, s in speedups.items()},
                        "projected_wall_s": projection,
                    },
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
