"""report.md's summary from synthetic rows: the best planner, who differs from the reference, what n can show."""

from __future__ import annotations

import math

import pytest

from eval import stats
from eval.report import PAIRWISE, summary, summary_text, write_report


def _rows(cell: str, planner: str, successes: int, n: int, **extra) -> list[dict]:
    base = {"cell": cell, "planner": planner, "scenario": "crowd", "task": "navigation", "fixed": False} | extra
    return [
        base | {"key": f"{planner}|{cell}|{i}", "episode": i, "outcome": "success" if i < successes else "collision"}
        for i in range(n)
    ]


CELLS = [
    {"label": "big", "scenario": "crowd", "task": "navigation", "description": "a crowd, many episodes"},
    {"label": "small", "scenario": "crowd", "task": "navigation", "description": "a crowd, two episodes"},
    {"label": "alone", "scenario": "random", "task": "navigation", "params": {"n_pedestrians": 5}},
    {"label": "fx", "scenario": "random", "task": "navigation", "fixed": True},
]
DESCRIPTION = "A unit protocol: it shows the report, nothing else."
META = {"protocol": {"name": "unit", "description": DESCRIPTION, "cells": CELLS}}
ROWS = (
    _rows("big", "reference", 4, 20)
    + _rows("big", "good", 19, 20)
    + _rows("big", "same", 5, 20)
    + _rows("big", "other", 6, 20)
    + _rows("small", "reference", 1, 2)
    + _rows("small", "good", 2, 2)
    + _rows("small", "same", 2, 2)
    + _rows("alone", "good", 1, 3)
    + _rows("fx", "reference", 1, 1, fixed=True, time_to_goal=102.0)
)


def test_fisher_min_difference_is_the_smallest_difference_fisher_calls():
    for n_a in range(1, 7):
        for n_b in range(1, 7):
            called = [
                abs(k_a / n_a - k_b / n_b)
                for k_a in range(n_a + 1)
                for k_b in range(n_b + 1)
                if stats.fisher_success(k_a, n_a, k_b, n_b)[1] < 0.05 * (1 - 1e-9)
            ]
            expected = min(called) if called else math.nan
            assert stats.fisher_min_difference(n_a, n_b) == pytest.approx(expected, nan_ok=True), (n_a, n_b)
    assert math.isnan(stats.fisher_min_difference(3, 3)) and stats.fisher_min_difference(4, 4) == 1.0
    assert stats.fisher_min_difference(20, 20) < stats.fisher_min_difference(20, 20, alpha=0.001)
    with pytest.raises(ValueError, match="n_a and n_b must be >= 1"):
        stats.fisher_min_difference(0, 4)


def test_success_tests_adjust_over_all_pairs_and_skip_absent_planners():
    tests = stats.success_tests(ROWS, [("big", "good", "reference"), ("small", "good", "reference"), ("big", "x", "y")])
    assert [(t["cell"], t["a"]) for t in tests] == [("big", "good"), ("small", "good")]
    assert [t["p_holm"] for t in tests] == pytest.approx(stats.holm([t["p"] for t in tests]))
    assert tests[0]["p"] == pytest.approx(stats.fisher_success(19, 20, 4, 20)[1])


def test_summary_names_the_best_who_differs_and_what_n_can_show():
    s = summary(ROWS, META, planned=[("same", "other"), ("good", "reference")])
    # each planner against the reference in each cell that has it, then the planned pair the cell holds
    pairs = [(t["cell"], t["a"], t["b"], t["planned"]) for t in s["tests"]]
    assert pairs == [
        ("big", "good", "reference", False),
        ("big", "same", "reference", False),
        ("big", "other", "reference", False),
        ("big", "same", "other", True),
        ("small", "good", "reference", False),
        ("small", "same", "reference", False),
    ]
    assert s["threshold"] == pytest.approx(0.05 / 6)
    big, small, alone = s["cells"]
    assert [c["label"] for c in s["qualitative"]] == ["fx"]
    assert big["best"] == ["good"] and big["description"] == "a crowd, many episodes"
    assert [p["planner"] for p in big["planners"] if p["differs"]] == ["good"]
    assert big["detectable"] == pytest.approx(stats.fisher_min_difference(20, 20, 0.05 / 6))
    assert small["best"] == ["good", "same"] and not any(p["differs"] for p in small["planners"])
    assert math.isnan(small["detectable"])
    assert not alone["reference"] and alone["description"] == "random scenario, navigation, n_pedestrians = 5"
    text = summary_text(s)
    for expected in ("big", "good: 95 [76, 99]", "good higher (p = ", "small", "tie of 2: good, same: 100 [34, 100]"):
        assert expected in text
    assert "none: n too small" in text and "– (no reference planner here)" in text
    assert "no difference can be significant" not in text  # the big cell can show one


def test_summary_warns_when_no_cell_can_show_a_difference():
    s = summary([r for r in ROWS if r["cell"] == "small"], META)
    assert "At these sample sizes no difference can be significant" in summary_text(s)


def test_report_opens_with_the_description_and_the_summary(tmp_path):
    text = write_report(ROWS, META, [], tmp_path, planned=[("same", "other")]).read_text()
    head = text.split("## Run")[0]
    assert head.startswith("# hybridnav benchmark: unit\n\nA unit protocol: it shows the report, nothing else.\n")
    assert "| big | a crowd, many episodes | 20 | good: 95 [76, 99] | good higher (p = " in head
    assert "| small | a crowd, two episodes | 2 | tie of 2: good, same: 100 [34, 100] |" in head
    assert "none: n too small" in head and "fx: random scenario, navigation, the map's fixed start and goal" in head
    assert "| big | 20 [8, 42] | **95 [76, 99] ▲** | 25 [11, 47] | 30 [15, 52] |" in head  # reference first
    # the comparisons that matter in the report, every pair in the appendix
    comparisons = text.split("## Comparisons")[1].split("## Task")[0]
    assert comparisons.count("| vs reference |") == 5 and comparisons.count("| planned |") == 1
    assert f"]({PAIRWISE})" in comparisons
    appendix = (tmp_path / PAIRWISE).read_text()
    assert appendix.count("\n| big |") == 6 and appendix.count("\n| small |") == 3 and "| fx |" not in appendix
    # a single episode has no interval, neither its rate nor its mean
    assert "| fx (fixed) | reference | 1 | 100 | 0 |" in text and "[102, 102]" not in text


def test_paper_comparison_says_what_n_can_tell(tmp_path):
    cells = [{"label": "r", "scenario": "random", "task": "navigation", "params": {}}]
    rows = _rows("r", "sdrl-nosafe", 4, 4, scenario="random")
    text = write_report(rows, {"protocol": {"name": "p", "cells": cells}}, [], tmp_path).read_text()
    paper = text.split("## Paper's navigation success beside ours")[1].split("## Figures")[0]
    assert "| sdrl-nosafe | random | r | < 50 % | 100 [51, 100] | 4 | **no** |" in paper
    lo, hi = stats.wilson(4, 4)
    assert f"With 4 episodes a planner that interval is {100 * (hi - lo):.0f} to " in paper
