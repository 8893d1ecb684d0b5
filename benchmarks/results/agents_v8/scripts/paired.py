"""Two benchmark runs of the same episodes, planner against planner: successes per cell and the exact McNemar test.

    .venv/bin/python benchmarks/results/agents_v8/scripts/paired.py runs/lookahead runs/lookahead-turn \
        sdrl-complete=sdrl-complete-turn45 sdrl-safe=sdrl-safe-turn45 sdrl-nosafe=sdrl-nosafe-turn45

Each ``A=B`` pairs planner ``A`` of the first run (run 1) with planner ``B`` of the second (run 2) on the
episodes both ran (same cell label and episode index: the same seed when both protocols share base seed and
labels). Per cell and pooled over the cells: successes of each, the episodes only one of them succeeded in, and
the two-sided exact McNemar p-value (a binomial test on those discordant episodes), Holm-adjusted over the cells
of a pair; with several pairs, a last row pools them all (a summary: the pairs share their episodes). Markdown
out.
"""

import sys
from pathlib import Path

from eval.stats import holm, mcnemar_exact
from eval.store import Store


def outcomes(run: Path, planner: str) -> dict[tuple[str, int], bool]:
    """``(cell, episode) -> success`` of ``planner`` in the run folder ``run`` (its store: a run still going too)."""
    with Store.open(run) as store:
        rows = store.rows()
    return {(r["cell"], int(r["episode"])): r["outcome"] == "success" for r in rows if r["planner"] == planner}


first, second, pairs = Path(sys.argv[1]), Path(sys.argv[2]), [p.split("=") for p in sys.argv[3:]]
print("| A (run 1) | B (run 2) | cell | episodes | success A | success B | only A | only B | p (McNemar) | p (Holm) |")
print("|---|---|---|---|---|---|---|---|---|---|")
total = [0, 0, 0, 0, 0]  # episodes, successes A, B, only A, only B over every pair
for a, b in pairs:
    oa, ob = outcomes(first, a), outcomes(second, b)
    shared = sorted(set(oa) & set(ob))
    cells = sorted({c for c, _ in shared})
    rows = []
    for cell in [*cells, "all"]:
        keys = [k for k in shared if cell in ("all", k[0])]
        sa, sb = sum(oa[k] for k in keys), sum(ob[k] for k in keys)
        only_a, only_b = sum(oa[k] and not ob[k] for k in keys), sum(ob[k] and not oa[k] for k in keys)
        rows.append([cell, len(keys), sa, sb, only_a, only_b, mcnemar_exact(only_a, only_b)])
    total = [t + x for t, x in zip(total, rows[-1][1:6], strict=True)]
    adjusted = [*holm([r[-1] for r in rows[:-1]]), "–"]
    for (cell, n, sa, sb, only_a, only_b, p), q in zip(rows, adjusted, strict=True):
        q = q if isinstance(q, str) else f"{q:.3g}"
        rates = f"{sa} ({sa / n:.0%}) | {sb} ({sb / n:.0%})"
        print(f"| {a} | {b} | {cell} | {n} | {rates} | {only_a} | {only_b} | {p:.3g} | {q} |")
if len(pairs) > 1:  # every pair's episodes pooled (the same episodes recur across pairs: a summary, not independent)
    n, sa, sb, only_a, only_b = total
    rates = f"{sa} ({sa / n:.0%}) | {sb} ({sb / n:.0%})"
    p = mcnemar_exact(only_a, only_b)
    print(f"| every A | every B | all | {n} | {rates} | {only_a} | {only_b} | {p:.3g} | – |")
