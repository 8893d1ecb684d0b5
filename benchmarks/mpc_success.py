"""MPC solvers on the same episodes: success and collisions of ipopt vs RTI, with Fisher tests. Resumable.

Usage::

    python benchmarks/mpc_success.py [--episodes 200] [--first 300] [--cells random,crowd,running]
                                     [--solvers ipopt,rti] [--planner mpc] [--out mpc_success.jsonl] [--summary]

Every solver (``MPCPlanner(solver=...)``, built once; ``rti@slacks=each`` adds settings; with
``--planner ompl+mpc``, OMPL's global path feeding that MPC:
``make_planner("ompl+mpc", local={"solver": ...})``) drives the same
episodes of the ``paper.toml`` cells named by ``--cells``: episode indices
``first .. first + episodes - 1`` of each cell, the protocol's own seeds
(:func:`eval.protocol.episode_seed`, defined for any index: also beyond a cell's
episode count) and its 180 s timeout. The default
``--first 300`` leaves out the first episodes (those of ``quick.toml`` and
of the development runs): held-out episodes. Order: episode index first,
then cell, then solver, so that a run stopped at any time has about as
many episodes of each.

One JSON line per finished episode is appended to ``--out`` (flushed
at once); a rerun skips the episodes already there, so a killed run resumes.
``--summary`` (also printed at the end) reads the file: per cell and
solver (a cell driven by ``ompl+mpc`` is listed as ``indoor (ompl+mpc)``), episodes,
successes, collisions, per-step solve time median and
p99 [ms, wall], and per cell the two-sided Fisher test of success and of
collision of each solver against the first (ipopt), Holm-adjusted over the
cells.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from baselines.mpc_config import SOLVERS
from eval import protocol as protocols
from eval.stats import fisher_success, holm, mcnemar_exact
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner


def run(args: argparse.Namespace) -> None:
    """Run the missing episodes, appending one line each to ``args.out``."""
    proto = protocols.load("paper")
    last = args.first + args.episodes
    proto = dataclasses.replace(proto, cells=tuple(dataclasses.replace(c, episodes=last) for c in proto.cells))
    selected = protocols.select(proto, planners=["mpc"])  # every paper cell lists the MPC: its seeds and timeout
    specs = {(s.cell, s.episode): s for s in selected if s.cell in args.cells and s.episode >= args.first}
    done = {(r["solver"], r["planner"], r["cell"], r["index"]) for r in read(args.out)}
    composed = "+" in args.planner  # ompl+mpc: the solver's settings go to the local MPC
    planners = {}
    for s in args.solvers:
        settings = solver_settings(s)
        planners[s] = make_planner(args.planner, local=settings) if composed else make_planner("mpc", **settings)
    with args.out.open("a") as out:
        for index in range(args.first, args.first + args.episodes):
            for label in args.cells:
                spec = specs[(label, index)]
                for solver, planner in planners.items():
                    if (solver, args.planner, label, index) in done:
                        continue
                    scenario = spec.make_scenario()
                    t0 = time.perf_counter()
                    result = run_episode(scenario, planner, spec.timeout)
                    mpc = planner.local if composed else planner
                    solve = 1e3 * np.array([s["solve_time"] for s in mpc.stats])
                    row = {
                        "solver": solver,
                        "planner": args.planner,
                        "cell": label,
                        "index": index,
                        "seed": spec.seed,
                        "outcome": result.outcome,
                        "steps": result.steps,
                        "wall_s": time.perf_counter() - t0,
                        "solve_ms_median": float(np.median(solve)) if len(solve) else None,
                        "solve_ms_p99": float(np.percentile(solve, 99)) if len(solve) else None,
                        "fallbacks": mpc.fallback_count,
                        "rescues": sum(s["rescued"] for s in mpc.stats),
                    }
                    out.write(json.dumps(row) + "\n")
                    out.flush()
                    print(f"{solver} {label} {index}: {result.outcome} ({row['wall_s']:.1f} s)", file=sys.stderr)


def solver_settings(solver: str) -> dict[str, Any]:
    """``MPCConfig`` settings of a ``--solvers`` entry: ``"rti"``, or with more settings ``"rti@slacks=each"``.

    ``"rti"`` is the real-time iteration alone (``rescue=None``), as in the stored lines; the default MPC is
    ``"rti@rescue=0.01"``.
    """
    name, *pairs = solver.split("@")
    settings: dict[str, Any] = {"solver": name} | ({"rescue": None} if name == "rti" else {})
    for pair in pairs:
        key, _, value = pair.partition("=")
        settings[key] = json.loads(value) if value[:1].isdigit() or value in ("true", "false") else value
    return settings


def read(path: Path) -> list[dict[str, Any]]:
    """The finished episodes in ``path`` (none when it does not exist); lines without a planner are the MPC's."""
    if not path.exists():
        return []
    return [{"planner": "mpc"} | json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def summary(rows: list[dict[str, Any]], solvers: list[str]) -> str:
    """A Markdown table of the episodes in ``rows`` per cell and solver, with Fisher tests against ``solvers[0]``.

    Only episodes that every solver finished are counted, so that the solvers are compared on the same ones.
    """
    by_episode: dict[tuple[str, int], dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        cell = r["cell"] if r["planner"] == "mpc" else f"{r['cell']} ({r['planner']})"
        by_episode[(cell, r["index"])][r["solver"]] = r
    paired = {k: v for k, v in by_episode.items() if all(s in v for s in solvers)}
    lines = [
        "| cell | solver | episodes | success | collision | solve ms median (of episode medians) | "
        "p99 (of episode p99s) | p success vs first (Holm) | p collision vs first (Holm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    cells = sorted({c for c, _ in paired})
    tests: list[tuple[str, str, float, float]] = []
    counts: dict[tuple[str, str], tuple[int, int, int, list[float], list[float]]] = {}
    for cell in cells:
        for s in solvers:
            eps = [v[s] for (c, _), v in paired.items() if c == cell]
            ok = sum(e["outcome"] == "success" for e in eps)
            hit = sum(e["outcome"] == "collision" for e in eps)
            med = [e["solve_ms_median"] for e in eps if e["solve_ms_median"] is not None]
            p99 = [e["solve_ms_p99"] for e in eps if e["solve_ms_p99"] is not None]
            counts[(cell, s)] = (len(eps), ok, hit, med, p99)
        n0, ok0, hit0 = counts[(cell, solvers[0])][:3]
        for s in solvers[1:]:
            n, ok, hit = counts[(cell, s)][:3]
            tests.append((cell, s, fisher_success(ok, n, ok0, n0)[1], fisher_success(hit, n, hit0, n0)[1]))
    p_ok = dict(zip([(c, s) for c, s, _, _ in tests], holm([t[2] for t in tests]), strict=True))
    p_hit = dict(zip([(c, s) for c, s, _, _ in tests], holm([t[3] for t in tests]), strict=True))
    for cell in cells:
        for s in solvers:
            n, ok, hit, med, p99 = counts[(cell, s)]
            raw = {(c, x): (a, b) for c, x, a, b in tests}
            test = (
                f"{raw[(cell, s)][0]:.3f} ({p_ok[(cell, s)]:.3f}) | {raw[(cell, s)][1]:.3f} ({p_hit[(cell, s)]:.3f})"
                if (cell, s) in raw
                else "– | –"
            )
            lines.append(
                f"| {cell} | {s} | {n} | {ok} ({ok / n:.0%}) | {hit} ({hit / n:.0%}) | "
                f"{np.median(med):.2f} | {np.median(p99):.2f} | {test} |"
            )
    # Paired: the episodes one solver succeeded in and the first did not (+), and the reverse (-), exact McNemar.
    lines += ["", "| cell | solver | success vs first, paired (+ / −) | McNemar p |", "|---|---|---|---|"]
    for s in solvers[1:]:
        won = {key: (v[s]["outcome"] == "success", v[solvers[0]]["outcome"] == "success") for key, v in paired.items()}
        for cell in [*cells, "all"]:
            pairs = [both for (where, _), both in won.items() if cell in (where, "all")]
            b, c = sum(x and not y for x, y in pairs), sum(y and not x for x, y in pairs)
            ok, ok0 = sum(x for x, _ in pairs), sum(y for _, y in pairs)
            lines.append(f"| {cell} | {s} | {ok} vs {ok0} (+{b} / −{c}) | {mcnemar_exact(b, c):.3g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes per cell (default 200)")
    parser.add_argument("--first", type=int, default=300, help="index of the first episode (default 300)")
    parser.add_argument("--cells", default="random,crowd,running", help="paper.toml cells (default the three)")
    parser.add_argument("--solvers", default=",".join(SOLVERS), help=f"MPC solvers, the first the reference "
                        f"(default {','.join(SOLVERS)}); 'rti@slacks=each' adds MPCConfig settings")  # fmt: skip
    parser.add_argument("--planner", default="mpc", choices=("mpc", "ompl+mpc"), help="the MPC alone (default) "
                        "or under OMPL's global path")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("mpc_success.jsonl"), help="the resumable results file")
    parser.add_argument("--summary", action="store_true", help="only print the summary of --out")
    args = parser.parse_args(argv)
    args.cells = [c for c in args.cells.split(",") if c]
    args.solvers = [s for s in args.solvers.split(",") if s]
    if not args.summary:
        run(args)
    print(summary(read(args.out), args.solvers))
    return 0


if __name__ == "__main__":
    sys.exit(main())
