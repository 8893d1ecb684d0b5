"""The README's facts: its length, its Concepts, its results table (recomputed from the stored counts, the same
table in docs/results.md, every count checked against the stored record it names), and the library files'
docstrings (no dated measurements, no citation of a records folder: they point to docs/results.md)."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results.md"
HELD_OUT = ROOT / "benchmarks" / "results" / "held_out.json"
LIBRARY = ("hybridnav", "eval", "baselines")

CONCEPTS = (
    "protocol",
    "cell",
    "planner",
    "task",
    "held-out episodes",
    "reference planner",
    "the agents' check",
    "subgoal",
    "VIP",
    "episode",
    "run",
    "aware crowd",
    "oblivious crowd",
    "indoor floor",
    "success",
)
"""The terms the README's Concepts section defines, each as ``**term**`` at the start of a bullet."""


def readme() -> str:
    return README.read_text(encoding="utf-8")


def section(text: str, title: str) -> str:
    """The body of the ``## title`` section of a markdown text."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, flags=re.S | re.M)
    assert match, f"no section '## {title}'"
    return match[1]


def test_the_readme_is_short():
    assert len(readme().splitlines()) <= 250


def test_each_concept_is_defined_in_the_concepts_section():
    concepts = section(readme(), "Concepts")
    defined = re.findall(r"^- \*\*(.+?)\*\*", concepts, flags=re.M)
    assert sorted(defined) == sorted(CONCEPTS), set(defined) ^ set(CONCEPTS)


def test_the_reference_planner_has_one_name():
    """'The floor' named the reference planner while indoor floors are buildings: the lower bound is its name."""
    for path in (README, ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))):
        text = path.read_text(encoding="utf-8")
        assert not re.search(r"\bthe floor\b", text, flags=re.I), path
    assert "lower bound" in section(readme(), "Concepts")


def percent(successes: int, episodes: int) -> str:
    return f"{100 * successes / episodes:.1f}".removesuffix(".0") + " %"


def results_table() -> str:
    """The results table, computed from benchmarks/results/held_out.json (README.md and docs/results.md show it)."""
    held_out = json.loads(HELD_OUT.read_text(encoding="utf-8"))
    cells = list(held_out["cells"])
    rows: dict[str, dict[str, tuple[int, int]]] = {}
    for r in held_out["records"]:
        rows.setdefault(r["row"], {})[r["cell"]] = (r["successes"], r["episodes"])
    lines = ["| success, held-out | " + " | ".join(cells) + " |", "|---" * (len(cells) + 1) + "|"]
    for row, counts in rows.items():
        shown = []
        for cell in cells:
            behind_ompl = counts.get(f"{cell}, OMPL's path")
            shown.append(percent(*counts[cell]) + (f" (`ompl+` {percent(*behind_ompl)})" if behind_ompl else ""))
        lines.append(f"| {row} | " + " | ".join(shown) + " |")
        assert all(n == 200 for _, n in counts.values()), row  # what the footnote says
    lines += ["", "200 episodes per planner and cell."]
    return "\n".join(lines)


def test_the_readme_and_docs_results_show_the_table_computed_from_the_stored_counts():
    table = results_table()
    assert table in readme(), "README.md's results table differs from benchmarks/results/held_out.json"
    assert table in RESULTS.read_text(encoding="utf-8"), "docs/results.md's table differs from held_out.json"


def held_out_pairs() -> ModuleType:
    """``benchmarks/held_out_pairs.py`` as a module: its ``read`` knows the outcomes CSV's format."""
    spec = importlib.util.spec_from_file_location("held_out_pairs", ROOT / "benchmarks" / "held_out_pairs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def real_table() -> str:
    """The table of the agents among recorded people and the fitted crowd, computed from the outcomes CSV that
    held_out.json's ``"real"`` names (README.md and docs/results.md show it)."""
    real = json.loads(HELD_OUT.read_text(encoding="utf-8"))["real"]
    episodes = real["episodes"]
    columns: dict[str, list[str]] = real["columns"]
    counts: dict[tuple[str, str], list[int]] = {}
    for row in held_out_pairs().read(ROOT / real["record"]):
        if row["episode"] < episodes:
            tally = counts.setdefault((row["cell"], row["planner"]), [0, 0])
            tally[0] += row["outcome"] == "success"
            tally[1] += 1
    lines = ["| success, held-out | " + " | ".join([*columns, "all"]) + " |", "|---" * (len(columns) + 2) + "|"]
    for row, label in real["rows"].items():
        shown, total = [], [0, 0]
        for cells in columns.values():
            tallies = [counts[(cell, label)] for cell in cells]
            assert all(n == episodes for _, n in tallies), (row, cells)  # what the footnote says
            s, n = sum(t[0] for t in tallies), sum(t[1] for t in tallies)
            shown.append(percent(s, n))
            total = [total[0] + s, total[1] + n]
        lines.append(f"| {row} | " + " | ".join([*shown, percent(*total)]) + " |")
    lines += ["", f"{episodes} episodes per planner and cell; {real['note']}"]
    return "\n".join(lines)


def test_the_readme_and_docs_results_show_the_real_table_computed_from_the_stored_outcomes():
    table = real_table()
    assert table in readme(), "README.md's table of recorded people differs from its stored outcomes"
    assert table in RESULTS.read_text(encoding="utf-8"), "docs/results.md's table of recorded people differs"


def ablation_counts(path: Path) -> dict[tuple[str, str], tuple[int, int]]:
    """``(cell, planner) -> (successes, episodes)`` of an ``eval.ablation`` report's first table."""
    found = re.findall(r"^\| ([\w-]+) \| ([\w+-]+) \| [\w+-]+: (\d+)/(\d+) =", path.read_text(), flags=re.M)
    return {(cell, planner): (int(s), int(n)) for cell, planner, s, n in found}


def stored_count(record: dict, sources: dict) -> tuple[int, int]:
    """A held_out.json record's count as its stored record gives it."""
    path = ROOT / sources[record["source"]]["record"]
    kind = record["source"]
    if kind in ("lookahead", "hybrid"):
        return ablation_counts(path)[(record["protocol_cell"], record["label"])]
    if kind == "lookahead-turn":  # scripts/paired.py's table: success B is the label's
        for line in path.read_text().splitlines():
            c = [x.strip() for x in line.strip().strip("|").split("|")]
            if len(c) == 10 and c[1] == record["label"] and c[2] == record["protocol_cell"]:
                return int(c[5].split()[0]), int(c[3])
    if kind == "following_wait":
        lines = [json.loads(x) for x in path.read_text().splitlines()]
        (line,) = [
            x
            for x in lines
            if x.get("seeds") == "held-out" and x["vip_wait_margin"] == 0.2 and x["planner"] == record["label"]
            and (x.get("settings") or {}) == record["settings"]
        ]  # fmt: skip
        return round(line["success"] * line["episodes"]), line["episodes"]
    if kind == "hybrid-outcomes":  # the outcomes CSV: the cell's first episodes of the label
        rows = [r for r in held_out_pairs().read(path) if (r["cell"], r["planner"]) == (record["protocol_cell"],
                record["label"]) and r["episode"] < record["episodes"]]  # fmt: skip
        return sum(r["outcome"] == "success" for r in rows), len(rows)
    if kind == "agents-ompl-turn":
        text = " ".join(path.read_text().split())
        found = re.search(rf"`{re.escape(record['label'])}` [\d.]+ % \((\d+) of (\d+) indoors", text)
        return int(found[1]), int(found[2])
    raise AssertionError(f"{record}: not found in {path}")


def test_every_count_of_the_table_is_its_stored_record():
    held_out = json.loads(HELD_OUT.read_text(encoding="utf-8"))
    for record in held_out["records"]:
        assert stored_count(record, held_out["sources"]) == (record["successes"], record["episodes"]), record


def library_files() -> list[Path]:
    done = subprocess.run(["git", "-C", str(ROOT), "ls-files", *LIBRARY], capture_output=True, text=True, check=False)
    if done.returncode != 0:  # not a git checkout: every text file there
        return [p for f in LIBRARY for p in (ROOT / f).rglob("*") if p.suffix in (".py", ".md", ".toml")]
    return [ROOT / f for f in done.stdout.splitlines() if f.endswith((".py", ".md", ".toml"))]


def test_no_library_file_cites_a_records_folder():
    """Records live in docs/results.md (and the commits it names), not in the library's text."""
    citing = [str(p.relative_to(ROOT)) for p in library_files() if "benchmarks/results" in p.read_text("utf-8")]
    assert not citing


def test_no_library_source_carries_a_dated_measurement():
    """Docstrings and --help say what the code does; when something was measured is docs/results.md's."""
    dated = [
        f"{p.relative_to(ROOT)}: {m[0]}"
        for p in library_files()
        if p.suffix == ".py"
        for m in [re.search(r"20\d\d-\d\d-\d\d", p.read_text("utf-8"))]
        if m
    ]
    assert not dated
