"""One planner against others on a benchmark's held-out episodes: per cell (Fisher, Holm) and pooled (McNemar).

Usage::

    python benchmarks/held_out_pairs.py runs/agents-real-gate --planner gate+mpc [--against mpc,sdrl-complete@real]
        [--export benchmarks/results/agents-real-40/outcomes.csv]
    python benchmarks/held_out_pairs.py benchmarks/results/agents-real-40/outcomes.csv --planner gate+mpc

The issue "The hybrid"'s test: in every cell, ``--planner``'s success against each of ``--against`` (default:
every other planner of the run), two-sided Fisher exact tests Holm-adjusted over the cells of a comparison;
pooled over the cells, the episodes paired by cell and episode index (the planners drove the same episodes),
an exact McNemar test of the discordant pairs. Then the bounds of a chooser among ``--against``: the successes of
the better of them in each cell (a choice by cell, as a gate that sees the task and the map could make at best)
and in each episode (a choice that knew each episode's outcome), read off the same episodes, so upper bounds and
not held-out numbers. Only episodes every compared planner ran are counted, so a run
stopped midway compares like with like. The input is a results store (a ``hybridnav benchmark`` folder) or the
compact outcomes CSV that ``--export`` writes from one (``cell,episode,planner,outcome``, gzipped when its name
ends in ``.gz``: what the tables of docs/results.md are computed from).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
from collections import defaultdict
from pathlib import Path

from eval.stats import fisher_success, holm, mcnemar_exact
from eval.store import Store

COLUMNS = ("cell", "episode", "planner", "outcome")


def export(rows: list[dict], path: Path) -> None:
    """``rows`` as the compact outcomes CSV at ``path``, gzipped where it ends in ``.gz``, without a name or a
    timestamp in the gzip header (the same rows give the same bytes)."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, COLUMNS)
    writer.writeheader()
    writer.writerows(sorted(rows, key=lambda r: (r["cell"], r["episode"], r["planner"])))
    data = text.getvalue().encode("utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(data, mtime=0) if path.suffix == ".gz" else data)


def read(source: Path) -> list[dict]:
    """``COLUMNS`` of every stored episode, from a store folder or an exported CSV (``.csv`` or ``.csv.gz``)."""
    if source.name.endswith((".csv", ".csv.gz")):
        with gzip.open(source, "rt", newline="") if source.suffix == ".gz" else source.open(newline="") as f:
            return [{**r, "episode": int(r["episode"])} for r in csv.DictReader(f)]
    with Store.open(source) as store:
        return [{c: r[c] for c in COLUMNS} for r in store.rows()]


def successes(rows: list[dict], planners: list[str]) -> dict[str, dict[tuple[str, int], bool]]:
    """Per planner, success by ``(cell, episode)``, over the episodes that every one of ``planners`` ran."""
    by = defaultdict(dict)
    for r in rows:
        by[r["planner"]][r["cell"], r["episode"]] = r["outcome"] == "success"
    missing = [p for p in planners if p not in by]
    if missing:
        raise SystemExit(f"held_out_pairs: planners {missing} are not in the run; allowed: {sorted(by)}")
    shared = set.intersection(*(set(by[p]) for p in planners))
    return {p: {k: by[p][k] for k in shared} for p in planners}


def pairs_markdown(rows: list[dict], planner: str, against: list[str]) -> str:
    wins = successes(rows, [planner, *against])
    cells = list(dict.fromkeys(r["cell"] for r in rows if (r["cell"], r["episode"]) in wins[planner]))
    keys_of = {cell: [k for k in wins[planner] if k[0] == cell] for cell in cells}
    per_cell = {}
    for other in against:
        ps = []
        for keys in keys_of.values():
            a, b = sum(wins[planner][k] for k in keys), sum(wins[other][k] for k in keys)
            ps.append(fisher_success(a, len(keys), b, len(keys))[1])
        per_cell[other] = dict(zip(cells, holm(ps), strict=True))
    header = ["cell", "episodes", planner, *against, *(f"p vs {o} (Holm)" for o in against)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for cell, keys in keys_of.items():
        counts = [str(sum(wins[p][k] for k in keys)) for p in (planner, *against)]
        tests = (f"{per_cell[o][cell]:.3g}" for o in against)
        lines.append("| " + " | ".join([cell, str(len(keys)), *counts, *tests]) + " |")
    n = len(wins[planner])
    lines += ["", f"Pooled over the {len(cells)} cells ({n} paired episodes):", ""]
    lines += [f"| {planner} against | its successes | theirs | + / − | McNemar p |", "|---|---|---|---|---|"]
    for other in against:
        only_a = sum(wins[planner][k] and not wins[other][k] for k in wins[planner])
        only_b = sum(wins[other][k] and not wins[planner][k] for k in wins[planner])
        mine, theirs = sum(wins[planner].values()), sum(wins[other].values())
        lines.append(f"| {other} | {mine} | {theirs} | +{only_a} / −{only_b} | {mcnemar_exact(only_a, only_b):.3g} |")
    best = max(sum(wins[o].values()) for o in against)
    by_cell = sum(max(sum(wins[o][k] for k in keys) for o in against) for keys in keys_of.values())
    by_episode = sum(any(wins[o][k] for o in against) for k in wins[planner])
    lines += ["", f"A chooser among {', '.join(against)} (upper bounds, read off the same episodes):", ""]
    lines += ["| choosing the better | successes | points above the best of them pooled |", "|---|---|---|"]
    for how, k in (("in each cell", by_cell), ("in each episode", by_episode)):
        lines.append(f"| {how} | {k} | {100 * (k - best) / n:+.1f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "source", type=Path, help="a results store's folder, or an outcomes CSV (--export's: .csv, .csv.gz)"
    )
    parser.add_argument("--planner", required=True, help="the planner tested")
    parser.add_argument("--against", default=None, help="comma-separated planners (default: every other one)")
    parser.add_argument(
        "--export", type=Path, default=None, help="write the compact outcomes CSV here (.csv.gz: gzipped)"
    )
    args = parser.parse_args()
    rows = read(args.source)
    if args.export:
        export(rows, args.export)
    others = list(dict.fromkeys(r["planner"] for r in rows if r["planner"] != args.planner))
    against = args.against.split(",") if args.against else others
    if not against:  # a store of one planner: nothing to compare it with here (its export may be merged)
        if not args.export:
            parser.error(f"{args.source} holds no planner but {args.planner!r} to compare it with; use --against")
        print(f"{len(rows)} episodes written to {args.export}; no other planner to compare {args.planner!r} with")
        return
    print(pairs_markdown(rows, args.planner, against), end="")


if __name__ == "__main__":
    main()
