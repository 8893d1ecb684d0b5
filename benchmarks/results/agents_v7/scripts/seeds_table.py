"""The seeds of the recipe as a Markdown table: per run its validation (``validation.json``) of ``best`` and
``final``, the candidate ``hybridnav ship`` would take (``choice``) and its success per cell, and per variant the
seed whose candidate is the median of its seeds (``median_run``, the one ``hybridnav ship`` installs):

    .venv/bin/python benchmarks/results/agents_v7/scripts/seeds_table.py
"""

import json
from pathlib import Path

from hybridnav.agents.train import HELD_OUT, choice, median_run

RECORD = Path(__file__).resolve().parents[1]
VARIANTS = ("complete", "safe", "nosafe", "raw")

cells = [c.label for c in HELD_OUT]
print("| run | best at step | validation best / final | candidate | " + " | ".join(cells) + " |")
print("|---|---|---|---|" + "---|" * len(cells))
medians = {}
for variant in VARIANTS:
    runs = sorted(RECORD.glob(f"{variant}-seed*-open-w0.3/validation.json"))
    chosen = {}
    for path in runs:
        record = json.loads(path.read_text())
        scores, pick = record["scores"], choice(record["scores"])
        chosen[path.parent.name] = scores[pick]["success"]
        per_cell = " | ".join(f"{scores[pick][f'success_{c}']:.2f}" for c in cells)
        print(
            f"| {path.parent.name} | {record['steps']['best']:,} | {scores['best']['success']:.2f} / "
            f"{scores['final']['success']:.2f} | {pick} | {per_cell} |"
        )
    if chosen:
        medians[variant] = (median_run(chosen), len(chosen))
print()
for variant, (run, n) in medians.items():
    print(f"- {variant}: median of {n} seed(s): {run}")
