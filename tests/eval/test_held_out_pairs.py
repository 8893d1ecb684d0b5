"""benchmarks/held_out_pairs.py: per-cell and pooled paired comparisons of one planner against others."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from eval.stats import mcnemar_exact

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "held_out_pairs.py"


def outcomes_csv(folder: Path, rows: list[tuple[str, int, str, str]]) -> Path:
    """``rows`` (cell, episode, planner, outcome) as the compact outcomes CSV the script reads, in ``folder``."""
    source = folder / "outcomes.csv"
    with source.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["cell", "episode", "planner", "outcome"])
        writer.writerows(rows)
    return source


def pairs(source: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), str(source), *args], capture_output=True, text=True)


def test_the_pairs_count_only_shared_episodes_and_pool_them_by_cell_and_episode(tmp_path: Path):
    # Two cells of 10 episodes: "gate" succeeds in 9 and 8, "mpc" in 5 and 8 (the same 8 in b); "mpc" lacks b's last.
    rows = []
    for cell, gate_ok, mpc_ok in (("a", range(9), range(5)), ("b", range(8), range(8))):
        for k in range(10):
            rows.append((cell, k, "gate", "success" if k in gate_ok else "x"))
            if (cell, k) != ("b", 9):
                rows.append((cell, k, "mpc", "success" if k in mpc_ok else "x"))
    source = outcomes_csv(tmp_path, rows)
    ran = pairs(source, "--planner", "gate")
    assert ran.returncode == 0, ran.stderr
    out = ran.stdout
    assert "| a | 10 | 9 | 5 |" in out and "| b | 9 | 8 | 8 |" in out
    assert "Pooled over the 2 cells (19 paired episodes)" in out
    assert f"| mpc | 17 | 13 | +4 / −0 | {mcnemar_exact(4, 0):.3g} |" in out
    # Choosing among the mpc alone is the mpc: no gain by cell or by episode.
    assert "| in each cell | 13 | +0.0 |" in out and "| in each episode | 13 | +0.0 |" in out
    bad = pairs(source, "--planner", "nope")
    assert bad.returncode != 0 and "planners ['nope'] are not in the run; allowed: ['gate', 'mpc']" in bad.stderr


def test_the_choosers_bounds_take_the_better_planner_per_cell_and_per_episode(tmp_path: Path):
    # Two cells of 4 episodes: p1 succeeds in a's 0, 1 and b's 0; p2 in a's 2 and b's 1-3 (pooled 3 and 4).
    wins = {("a", "p1"): {0, 1}, ("a", "p2"): {2}, ("b", "p1"): {0}, ("b", "p2"): {1, 2, 3}}
    rows = []
    for cell in "ab":
        for k in range(4):
            rows.append((cell, k, "x", "timeout"))
            rows += [(cell, k, p, "success" if k in wins[cell, p] else "collision") for p in ("p1", "p2")]
    ran = pairs(outcomes_csv(tmp_path, rows), "--planner", "x")
    assert ran.returncode == 0, ran.stderr
    out = ran.stdout
    # By cell: a's p1 (2) + b's p2 (3) = 5, 1 above p2's 4 of 8; by episode: 3 + 4 = 7.
    assert "| in each cell | 5 | +12.5 |" in out and "| in each episode | 7 | +37.5 |" in out


def test_the_export_gzipped_reads_back_the_same_and_is_the_same_bytes_each_time(tmp_path: Path):
    rows = [
        (cell, k, p, "success" if (k + len(p)) % 3 else "timeout")
        for cell in "ab"
        for k in range(5)
        for p in ("p", "q")
    ]
    plain = outcomes_csv(tmp_path, rows)
    exported = [tmp_path / "one.csv.gz", tmp_path / "two.csv.gz"]
    for path in exported:
        ran = pairs(plain, "--planner", "p", "--export", str(path))
        assert ran.returncode == 0, ran.stderr
    assert exported[0].read_bytes() == exported[1].read_bytes()
    assert exported[0].read_bytes()[:2] == b"\x1f\x8b"  # gzip's magic
    again = pairs(exported[0], "--planner", "p")
    assert again.returncode == 0, again.stderr
    assert again.stdout == pairs(plain, "--planner", "p").stdout


def test_a_store_of_one_planner_is_exported_and_a_comparison_refused_by_name(tmp_path: Path):
    source = outcomes_csv(tmp_path, [("a", k, "p", "success") for k in range(3)])
    exported = pairs(source, "--planner", "p", "--export", str(tmp_path / "p.csv"))
    assert exported.returncode == 0 and "no other planner to compare 'p' with" in exported.stdout
    assert (tmp_path / "p.csv").read_text() == source.read_text()
    refused = pairs(source, "--planner", "p")
    assert refused.returncode == 2 and "holds no planner but 'p' to compare it with; use --against" in refused.stderr
    assert "Traceback" not in refused.stderr
