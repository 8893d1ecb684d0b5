"""Crowd calibration: how the reference planner, the MPC and OMPL fare under each crowd preset.

For every crowd behaviour preset (``aware``, ``attentive``, ``oblivious``)
and cell (the paper's ``random`` / ``crowd`` / ``running`` navigation cells,
20 pedestrians in the open room, and an ``indoor`` cell: 15 pedestrians in
groups on a generated floor; and the ``station`` map with 20), each planner runs the same held-out episodes
(seeds 10,000 + k, disjoint from the protocols' seeds). Rows are appended to
a JSON-lines file as they finish (a rerun resumes); the summary prints
success with Wilson 95 % intervals, the share of collisions in which the
robot drove into the other (``collision_by_robot``), Holm-adjusted Fisher
tests of every planner pair per cell, and writes a figure.

    .venv/bin/python benchmarks/crowd_calibration.py --episodes 200 --out runs/calibration

The shipped agents (trained on the attentive crowd of the open room) run as
they are. The MPC runs with true pedestrian states (``perception="truth"``); the
cells with walls run the MPC and the reference planner behind OMPL's
global path (``ompl+mpc``, ``ompl+reference``) besides ``ompl`` itself.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing as mp
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

from tqdm import tqdm

from eval.metrics import collision_attribution
from eval.stats import fisher_success, holm, wilson
from hybridnav import scenarios
from hybridnav.episode import run_episode
from hybridnav.planners import make_planner
from hybridnav.sim.awareness import CROWD_BEHAVIOURS

CELLS = {
    "random": ("random", {"n_pedestrians": 20, "speed": 0.3}),
    "crowd": ("crowd", {"n_pedestrians": 20, "speed": 0.3}),
    "running": ("running", {"n_pedestrians": 20, "speed": 1.0}),
    "indoor": ("crowd", {"n_pedestrians": 15, "speed": 0.3, "map": "indoor"}),
    "station": ("crowd", {"n_pedestrians": 20, "speed": 0.3, "map": "station"}),
}
AGENTS = {name: {} for name in ("sdrl-complete", "sdrl-safe", "sdrl-nosafe", "sdrl-raw")}
OPEN_PLANNERS = {"reference": {}, "mpc": {"perception": "truth"}, "ompl": {}, **AGENTS}
WALLED_PLANNERS = {
    "reference": {},
    "ompl+reference": {},
    "ompl+mpc": {"perception": "truth"},
    "ompl": {},
    "sdrl-complete": {},
    "ompl+sdrl-complete": {},
}
SEED0 = 10_000


def _planners(cell: str) -> dict[str, dict]:
    return WALLED_PLANNERS if cell in ("indoor", "station") else OPEN_PLANNERS


def _run(job: tuple[str, str, str, int]) -> dict:
    behaviour, cell, planner, k = job
    name, params = CELLS[cell]
    sc = scenarios.make(name, seed=SEED0 + k, crowd_behaviour=behaviour, **params)
    kwargs = _planners(cell)[planner]
    res = run_episode(sc, make_planner(planner, **kwargs) if "+" not in planner else _hybrid(planner, kwargs))
    world = sc.params.world
    blame = collision_attribution(res.trajectory, world.robot.radius, world.dt, res.outcome)["collision_by_robot"]
    return {
        "behaviour": behaviour,
        "cell": cell,
        "planner": planner,
        "episode": k,
        "outcome": res.outcome,
        "time": res.time,
        "collision_by_robot": None if blame != blame else blame,
    }


def _hybrid(name: str, kwargs: dict):
    """``ompl+<local>`` with settings for the local planner."""
    from baselines.ompl.planner import OMPLGlobalPlanner

    return OMPLGlobalPlanner(local=make_planner(name.partition("+")[2], **kwargs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=200, help="episodes per preset, cell and planner")
    ap.add_argument("--behaviours", default=",".join(CROWD_BEHAVIOURS), help="presets, comma-separated")
    ap.add_argument("--cells", default=",".join(CELLS), help="cells, comma-separated")
    ap.add_argument("--planners", default="", help="only these planners (comma-separated; default all)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes")
    ap.add_argument("--out", type=Path, default=Path("runs/calibration"), help="folder of rows.jsonl and the figure")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows_path = args.out / "rows.jsonl"
    done = set()
    if rows_path.exists():
        for line in rows_path.read_text().splitlines():
            r = json.loads(line)
            done.add((r["behaviour"], r["cell"], r["planner"], r["episode"]))
    only = set(filter(None, args.planners.split(",")))
    jobs = [
        (b, c, p, k)
        for b, c in itertools.product(args.behaviours.split(","), args.cells.split(","))
        for p in _planners(c)
        if not only or p in only
        for k in range(args.episodes)
        if (b, c, p, k) not in done
    ]
    with open(rows_path, "a") as out, mp.get_context("forkserver").Pool(args.workers) as pool:
        for row in tqdm(pool.imap_unordered(_run, jobs), total=len(jobs), desc="calibration"):
            out.write(json.dumps(row) + "\n")
            out.flush()
    summarize(rows_path, args.out / "calibration.png")


class Result(NamedTuple):
    """One preset, cell and planner: successes of n episodes, Wilson 95 % interval, collisions, by the robot."""

    successes: int
    n: int
    lo: float
    hi: float
    collisions: int
    by_robot: int


def summarize(rows_path: Path, figure: Path) -> None:
    """Print the calibration table and the pairwise tests; draw success per preset, cell and planner."""
    rows = [json.loads(line) for line in rows_path.read_text().splitlines()]
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[r["behaviour"], r["cell"], r["planner"]].append(r)
    print("| preset | cell | planner | n | success [95 % CI] | collisions | by the robot |")
    print("|---|---|---|---|---|---|---|")
    table = {}
    for (b, c, p), g in sorted(groups.items()):
        n = len(g)
        s = sum(r["outcome"] == "success" for r in g)
        coll = [r for r in g if r["outcome"] == "collision"]
        by_robot = sum(r["collision_by_robot"] == 1.0 for r in coll)
        lo, hi = wilson(s, n)
        table[b, c, p] = Result(s, n, lo, hi, len(coll), by_robot)
        print(f"| {b} | {c} | {p} | {n} | {s / n:.0%} [{lo:.0%}, {hi:.0%}] | {len(coll)} | {by_robot} |")
    print("\n| preset | cell | pair | success | Holm-adjusted Fisher p |")
    print("|---|---|---|---|---|")
    for b, c in sorted({(b, c) for b, c, _ in table}):
        planners = sorted(p for bb, cc, p in table if (bb, cc) == (b, c))
        pairs = list(itertools.combinations(planners, 2))
        raw = [fisher_success(*table[b, c, x][:2], *table[b, c, y][:2])[1] for x, y in pairs]
        for (x, y), p_adj in zip(pairs, holm(raw), strict=False):
            sx, nx = table[b, c, x][:2]
            sy, ny = table[b, c, y][:2]
            print(f"| {b} | {c} | {x} vs {y} | {sx}/{nx} vs {sy}/{ny} | {p_adj:.2g} |")
    print()
    print(matrix(table))
    _figure(table, figure)


def matrix(table: dict[tuple, Result]) -> str:
    """Per preset: planners × cells, success [%] with n and the collisions the robot caused (of all collisions)."""
    out = []
    cells = [c for c in CELLS if any(k[1] == c for k in table)]
    for b in [b for b in CROWD_BEHAVIOURS if any(k[0] == b for k in table)]:
        planners = list(dict.fromkeys(p for c in cells for p in _planners(c) if (b, c, p) in table))
        out += [f"**{b}** — success % (episodes; collisions: by the robot / all)", ""]
        out += ["| planner | " + " | ".join(cells) + " |", "|---|" + "---|" * len(cells)]
        for p in planners:
            row = []
            for c in cells:
                if (b, c, p) not in table:
                    row.append("–")
                    continue
                t = table[b, c, p]
                row.append(f"{100 * t.successes / t.n:.0f} ({t.n}; {t.by_robot}/{t.collisions})")
            out.append(f"| {p} | " + " | ".join(row) + " |")
        out.append("")
    return "\n".join(out)


def _figure(table: dict[tuple, Result], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    behaviours = [b for b in CROWD_BEHAVIOURS if any(k[0] == b for k in table)]
    cells = [c for c in CELLS if any(k[1] == c for k in table)]
    fig = Figure(figsize=(3.2 * len(cells), 3.0 * len(behaviours)), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(behaviours), len(cells), squeeze=False, sharey=True)
    for i, b in enumerate(behaviours):
        for j, c in enumerate(cells):
            ax = axes[i, j]
            planners = [p for p in _planners(c) if (b, c, p) in table]
            vals = [table[b, c, p] for p in planners]
            rates = [v.successes / v.n for v in vals]
            err = [
                [r - v.lo for r, v in zip(rates, vals, strict=True)],
                [v.hi - r for r, v in zip(rates, vals, strict=True)],
            ]
            ax.bar(range(len(planners)), rates, yerr=err, color="tab:blue", capsize=3)
            ax.set_xticks(range(len(planners)), planners, rotation=30, ha="right", fontsize=8)
            ax.set_ylim(0, 1.05)
            ax.set_title(f"{b} · {c}", fontsize=9)
            if j == 0:
                ax.set_ylabel("success")
    fig.savefig(path, dpi=110)
    print(f"\nfigure: {path}")


if __name__ == "__main__":
    main()
