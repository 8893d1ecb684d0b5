"""Statistics: Wilson intervals, bootstrap means, Fisher tests, Holm correction, summaries of rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from eval import stats


@pytest.mark.parametrize(
    ("k", "n", "expected"),
    [(0, 10, (0.0, 0.2775)), (5, 10, (0.2366, 0.7634)), (10, 10, (0.7225, 1.0)), (1, 3, (0.0615, 0.7923))],
)
def test_wilson_known_values(k, n, expected):
    assert stats.wilson(k, n) == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize(("k", "n"), [(0, 1), (3, 7), (42, 500), (499, 500), (250, 500)])
def test_wilson_matches_scipy(k, n):
    ci = sps.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert stats.wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_wilson_edge_cases():
    assert all(math.isnan(x) for x in stats.wilson(0, 0))
    with pytest.raises(ValueError, match="successes"):
        stats.wilson(11, 10)


def test_bootstrap_contains_the_mean_and_is_deterministic():
    x = np.random.default_rng(3).normal(2.0, 1.0, size=50)
    mean, lo, hi = stats.bootstrap_mean(x, seed=7)
    assert mean == pytest.approx(x.mean())
    assert lo < mean < hi
    assert stats.bootstrap_mean(x, seed=7) == (mean, lo, hi)
    assert stats.bootstrap_mean(x, seed=8) != (mean, lo, hi)
    half = 1.96 * x.std(ddof=1) / math.sqrt(len(x))  # roughly the normal interval
    assert hi - lo == pytest.approx(2 * half, rel=0.25)


def test_bootstrap_drops_nans():
    assert stats.bootstrap_mean([1.0, np.nan, 3.0], seed=0)[0] == pytest.approx(2.0)
    assert stats.bootstrap_mean([5.0, np.nan]) == (5.0, 5.0, 5.0)
    assert all(math.isnan(v) for v in stats.bootstrap_mean([np.nan, np.nan]))
    assert all(math.isnan(v) for v in stats.bootstrap_mean([]))


def test_fisher_known_case():
    # Fisher's tea-tasting table [[3, 1], [1, 3]]: two-sided p = 34/70, odds ratio 9.
    odds, p = stats.fisher_success(3, 4, 1, 4)
    assert p == pytest.approx(34 / 70)
    assert odds == pytest.approx(9.0)
    assert stats.fisher_success(10, 10, 0, 10)[1] == pytest.approx(2 / math.comb(20, 10))


def test_mcnemar_exact():
    # 2 of 10 discordant pairs one way: 2 × P(X <= 2), X ~ Bin(10, 1/2) = 2 × 56 / 1024
    assert stats.mcnemar_exact(2, 8) == pytest.approx(112 / 1024)
    assert stats.mcnemar_exact(8, 2) == stats.mcnemar_exact(2, 8)
    assert stats.mcnemar_exact(5, 5) == 1.0 and stats.mcnemar_exact(0, 0) == 1.0
    assert stats.mcnemar_exact(0, 12) == pytest.approx(2 / 4096)


def test_stratified_difference_of_one_stratum_is_the_two_sample_z_test():
    # 60/100 against 45/100: difference 0.15, se = sqrt(0.6 * 0.4 / 100 + 0.45 * 0.55 / 100)
    got = stats.stratified_difference([(60, 100, 45, 100)])
    se = math.sqrt(0.6 * 0.4 / 100 + 0.45 * 0.55 / 100)
    assert got["difference"] == pytest.approx(0.15)
    assert (got["lo"], got["hi"]) == pytest.approx((0.15 - 1.959964 * se, 0.15 + 1.959964 * se))
    assert got["p"] == pytest.approx(2 * sps.norm.sf(0.15 / se))
    assert got["detectable"] == pytest.approx((1.959964 + 0.841621) * se)


def test_stratified_difference_weighs_cells_not_episodes():
    """Simpson's paradox: A is ahead in both cells, but ran most of its episodes in the harder one, so its
    pooled rate is below B's. Weighted by cell, the difference is A's lead (+10 points in each)."""
    strata = [(90, 100, 800, 1000), (300, 1000, 20, 100)]  # A 90 % vs B 80 %; A 30 % vs B 20 %
    assert (90 + 300) / 1100 < (800 + 20) / 1100
    got = stats.stratified_difference(strata)
    assert got["difference"] == pytest.approx(0.10)
    assert got["lo"] > 0 and got["p"] < 0.05
    assert math.isnan(stats.stratified_difference([(3, 5, 0, 0)])["difference"])  # no stratum with both sides
    assert stats.stratified_difference([(5, 5, 5, 5)])["p"] == 1.0
    with pytest.raises(ValueError, match="0 <= k <= n"):
        stats.stratified_difference([(6, 5, 1, 5)])


def test_holm():
    assert stats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert stats.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert stats.holm([]) == []


def _rows():
    rows = []
    for planner, successes in (("a", 8), ("b", 2), ("c", 5)):
        for i in range(10):
            outcome = "success" if i < successes else ("collision" if i % 2 else "timeout")
            rows.append(
                {"planner": planner, "cell": "x", "outcome": outcome, "path_length": float(i)}
                | {"time_to_goal": 10.0 + i if outcome == "success" else math.nan}
            )
    return rows


def test_summarize():
    out = stats.summarize(_rows(), metrics=("path_length", "time_to_goal"))
    assert [(s["planner"], s["cell"], s["n"]) for s in out] == [("a", "x", 10), ("b", "x", 10), ("c", "x", 10)]
    a = out[0]
    assert a["success"] == 8 and a["success_rate"] == 0.8
    assert (a["success_lo"], a["success_hi"]) == stats.wilson(8, 10)
    assert a["success_rate"] + a["collision_rate"] + a["timeout_rate"] + a["vip_lost_rate"] == pytest.approx(1.0)
    assert a["path_length"] == pytest.approx(4.5) and a["path_length_lo"] <= 4.5 <= a["path_length_hi"]
    assert a["time_to_goal"] == pytest.approx(13.5) and a["time_to_goal_n"] == 8
    assert stats.summarize(_rows(), metrics=("path_length",)) == stats.summarize(_rows(), metrics=("path_length",))


def test_pairwise_success():
    tests = stats.pairwise_success(_rows(), "x")
    assert [(t["a"], t["b"]) for t in tests] == [("a", "b"), ("a", "c"), ("b", "c")]
    ab = tests[0]
    assert (ab["success_a"], ab["n_a"], ab["success_b"], ab["n_b"]) == (8, 10, 2, 10)
    assert ab["p"] == pytest.approx(sps.fisher_exact([[8, 2], [2, 8]]).pvalue)
    assert all(t["p_holm"] >= t["p"] for t in tests)
    assert stats.pairwise_success(_rows(), "missing") == []
