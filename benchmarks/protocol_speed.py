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

``--whole paper --episodes N --out DIR`` measures instead the whole protocol in one run, as
``hybridnav benchmark`` runs it: every cell, at most ``N`` episodes each, with the last of
``--workers`` (default 2), into the store in ``DIR`` (a rerun resumes it and reports the run as
resumed). ``--mpc-solver ipopt`` runs the MPC, also inside ``ompl+mpc``, with that solver
(labels ``mpc-ipopt``, ``ompl+mpc-ipopt``; the default MPC is ``rti`` with its rescue). It reports
the run's wall time, the workers' speed-up,
the store's bytes per episode, and the full protocol's projection: each (cell, planner)'s
measured mean episode time × the cell's full episode count (a cell that ran whole is its own
sum), divided by the run's speed-up; the same for the stored trajectories' bytes, plus the
store's measured overhead per episode.

    python benchmarks/protocol_speed.py --whole paper --episodes 100 --mpc-solver ipopt --out runs/paper_ipopt_100
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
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


def project(
    paper: protocols.Protocol, values: dict[str, dict[str, float]], where: dict[str, tuple[str, str, str]]
) -> dict[str, float]:
    """The paper protocol's sum of a per-episode quantity (1-worker time [s], stored bytes), per measured planner.

    ``values[planner][key]``: the quantity of each measured episode; ``where[key]``: its ``(cell, task, map)``.
    Every paper episode of a planner counts the mean of its measured episodes of the same cell, else of its cells
    with the same task and map, else of all of them.
    """
    totals: dict[str, float] = defaultdict(float)
    for planner, measured in values.items():
        by_cell, by_kind, everything = defaultdict(list), defaultdict(list), []
        for key, value in measured.items():
            cell, task, the_map = where[key]
            by_cell[cell].append(value)
            by_kind[(task, the_map)].append(value)
            everything.append(value)
        for cell in paper.cells:
            if planner not in paper.cell_planners(cell):
                continue
            found = by_cell.get(cell.label) or by_kind.get((cell.task, cell.map)) or everything
            totals[planner] += cell.episodes * statistics.fmean(found)
    return dict(totals)


def with_solver(proto: protocols.Protocol, solver: str) -> protocols.Protocol:
    """``proto`` with ``mpc`` and ``ompl+mpc`` run by the MPC with ``solver`` (labels ``mpc-<solver>``, ...)."""
    tables = {
        "mpc": {"name": "mpc", "label": f"mpc-{solver}", "solver": solver},
        "ompl+mpc": {"name": "ompl+mpc", "label": f"ompl+mpc-{solver}", "local": {"solver": solver}},
    }
    proto, _ = protocols.add_planners(proto, list(tables.values()))

    def swap(labels: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(tables[p]["label"] if p in tables else p for p in labels)

    cells = tuple(c if c.planners is None else dataclasses.replace(c, planners=swap(c.planners)) for c in proto.cells)
    return dataclasses.replace(proto, planners=swap(proto.planners), cells=cells)


def whole(proto: protocols.Protocol, out: Path, workers: int, episodes: int | None) -> dict[str, Any]:
    """Run ``proto`` (at most ``episodes`` per cell) into ``out``; its wall time, store size and full projection."""
    summary = run_protocol(
        proto, out, workers=workers, episodes=episodes, log=lambda text: print(text, file=sys.stderr)
    )
    result = summarise(proto, out, summary.wall_s, summary.ran)
    return {"episodes_per_cell": episodes, "workers": workers} | result


def summarise(proto: protocols.Protocol, out: Path, wall_s: float, ran: int) -> dict[str, Any]:
    """The numbers of a whole run of ``proto`` in ``out`` that took ``wall_s`` to run ``ran`` of its episodes."""
    with Store.open(out) as store:
        rows, size, sizes = store.rows(), store.size(), store.trajectory_sizes()
    times: dict[str, dict[str, float]] = defaultdict(dict)
    stored: dict[str, dict[str, float]] = defaultdict(dict)
    for r in rows:
        times[r["planner"]][r["key"]] = r["wall_s"]
        stored[r["planner"]][r["key"]] = sizes.get(r["key"], 0)
    where = {r["key"]: (r["cell"], r["task"], r["map"]) for r in rows}

    def full(per: dict[str, dict[str, float]]) -> float:
        """The full protocol's sum of a per-episode quantity (:func:`project`, over every planner)."""
        return sum(project(proto, per, where).values())

    full_s, full_episodes = full(times), len(protocols.select(proto))
    overhead = (size["file_bytes"] - size["trajectory_bytes"]) / max(len(rows), 1)  # rows, index, free pages
    ran_s = sum(r["wall_s"] for r in rows)
    speedup = ran_s / wall_s if ran == len(rows) else math.nan  # a resumed run has no speed-up
    return {
        "protocol": proto.name,
        "episodes": len(rows),
        "ran_now": ran,
        "errors": sum(r["outcome"] == "error" for r in rows),
        "wall_s": wall_s,
        "episode_s": ran_s,
        "speedup": speedup,
        "store_file_bytes": size["file_bytes"],
        "store_kb_per_episode": size["file_bytes"] / max(len(rows), 1) / 1e3,
        "trajectory_kb_per_episode": size["trajectory_bytes"] / max(size["trajectories"], 1) / 1e3,
        "full_episodes": full_episodes,
        "full_episode_s": full_s,
        "full_projected_kb_per_episode": (full(stored) / full_episodes + overhead) / 1e3,
        "full_projected_wall_s": full_s / speedup,  # NaN after a resumed run
        "planners": {p: {"episodes": len(w), "mean_episode_s": statistics.fmean(w.values())} for p, w in times.items()},
        "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in sorted({r["outcome"] for r in rows})},
    }


def print_whole(result: dict[str, Any]) -> None:
    print(f"# {result['protocol']}: the whole protocol, at most {result['episodes_per_cell']} episodes per cell\n")
    print(f"Machine: {platform.node()} ({os.cpu_count()} CPUs, load average {os.getloadavg()})\n")
    print("| planner | episodes | mean episode [s] |\n|---|---|---|")
    for planner, p in result["planners"].items():
        print(f"| {planner} | {p['episodes']} | {p['mean_episode_s']:.2f} |")
    print(
        f"\n- {result['episodes']} episodes ({result['ran_now']} run now, {result['errors']} errors) in "
        f"{result['wall_s'] / 60:.1f} min wall on {result['workers']} workers; episode time "
        f"{result['episode_s'] / 60:.1f} min, speed-up {result['speedup']:.2f}"
    )
    print(
        f"- store: {result['store_file_bytes'] / 1e6:.1f} MB, {result['store_kb_per_episode']:.1f} KB per episode "
        f"(trajectories {result['trajectory_kb_per_episode']:.1f} KB)"
    )
    print(
        f"- the full protocol ({result['full_episodes']} episodes): {result['full_episode_s'] / 3600:.2f} h of "
        f"episode time, {result['full_projected_wall_s'] / 3600:.2f} h wall at this speed-up; store "
        f"{result['full_projected_kb_per_episode']:.1f} KB per episode"
    )
    print(f"- outcomes: {result['outcomes']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--planners", default=None, help="comma-separated (default: quick.toml's usable planners)")
    parser.add_argument("--cells", default=",".join(DEFAULT_CELLS), help="quick.toml cells to run (labels)")
    parser.add_argument(
        "--episodes", type=int, default=None, help="at most this many episodes per cell (default: 2; --whole: all)"
    )
    parser.add_argument(
        "--workers", default=None, help="worker counts; the first is the baseline (default: 1,2; --whole: one count, 2)"
    )
    parser.add_argument("--json", type=Path, default=None, help="write every number to this file")
    parser.add_argument("--whole", default=None, help="run this protocol whole instead (see the module docstring)")
    parser.add_argument("--mpc-solver", default=None, help="with --whole: the MPC's solver (MPCConfig.solver)")
    parser.add_argument("--out", type=Path, default=None, help="with --whole: the run folder (required)")
    args = parser.parse_args(argv)
    if args.whole is not None:
        if args.out is None:
            parser.error("argument --out: required with --whole")
        proto = protocols.load(args.whole)
        if args.mpc_solver is not None:
            proto = with_solver(proto, args.mpc_solver)
        result = whole(proto, args.out, int((args.workers or "2").split(",")[-1]), args.episodes)
        print_whole(result)
        if args.json:
            args.json.write_text(json.dumps(result, indent=2))
        return 0

    quick, paper = protocols.load("quick"), protocols.load("paper")
    labels = [c.strip() for c in args.cells.split(",") if c.strip()]
    unknown = sorted(set(labels) - {c.label for c in quick.cells})
    if unknown:
        parser.error(f"argument --cells: {unknown} not in quick.toml; allowed: {[c.label for c in quick.cells]}")
    sliced = dataclasses.replace(quick, cells=tuple(c for c in quick.cells if c.label in labels))
    worker_counts = [int(w) for w in (args.workers or "1,2").split(",")]
    episodes = args.episodes or 2
    requested = [p.strip() for p in args.planners.split(",")] if args.planners else None
    planners, skipped = usable_planners(quick, requested)
    runs: dict[int, dict[str, dict[str, Any]]] = {w: {} for w in worker_counts}
    with tempfile.TemporaryDirectory(prefix="protocol_speed_") as tmp:
        for planner in planners:
            for w in worker_counts:
                t0 = time.perf_counter()
                print(f"{planner}: {w} worker(s) ...", file=sys.stderr, flush=True)
                result = measure(sliced, planner, w, episodes, Path(tmp))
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
    totals = project(
        paper,
        {p: r["episode_wall_s"] for p, r in serial.items()},
        {key: where for r in serial.values() for key, where in r["cells"].items()},
    )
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
    print(f"Slice of quick.toml: cells {labels}, at most {episodes} episodes per cell.\n")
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
                    "slice": {"cells": labels, "episodes": episodes},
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
