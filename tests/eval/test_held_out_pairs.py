"""benchmarks/held_out_pairs.py: per-cell and pooled paired comparisons of one planner against others."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from eval.stats import mcnemar_exact

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "held_out_pairs.py"


def test_the_pairs_count_only_shared_episodes_and_pool_them_by_cell_and_episode(tmp_path: Path):
    # Two cells of 10 episodes: "gate" succeeds in 9 and 8, "mpc" in 5 and 8 (the same 8 in b); "mpc" lacks b's last.
    rows = []
    for cell, gate_ok, mpc_ok in (("a", range(9), range(5)), ("b", range(8), range(8))):
        for k in range(10):
            rows.append({"cell": cell, "episode": k, "planner": "gate", "outcome": "success" if k in gate_ok else "x"})
            if (cell, k) != ("b", 9):
                rows.append(
                    {"cell": cell, "episode": k, "planner": "mpc", "outcome": "success" if k in mpc_ok else "x"}
                )
    source = tmp_path / "outcomes.csv"
    with source.open("w", newline="") as f:
        writer = csv.DictWriter(f, ["cell", "episode", "planner", "outcome"])
        writer.writeheader()
        writer.writerows(rows)
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(source), "--planner", "gate"], capture_output=True, text=True, check=True
    ).stdout
    assert "| a | 10 | 9 | 5 |" in out and "| b | 9 | 8 | 8 |" in out
    assert "Pooled over the 2 cells (19 paired episodes)" in out
    assert f"| mpc | 17 | 13 | +4 / −0 | {mcnemar_exact(4, 0):.3g} |" in out
    bad = subprocess.run(
        [sys.executable, str(SCRIPT), str(source), "--planner", "nope"], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "planners ['nope'] are not in the run; allowed: ['gate', 'mpc']" in bad.stderr
