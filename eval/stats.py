"""Aggregates over stored episode rows: rates with Wilson intervals, means with bootstrap intervals, Fisher and
McNemar tests.

Every function works on plain data (counts, arrays, ``list[dict]`` rows from
the results store); nothing here runs an episode.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps
from scipy.special import gammaln

from hybridnav.tasks import OUTCOMES

__all__ = [
    "DEFAULT_METRICS",
    "bootstrap_mean",
    "fisher_min_difference",
    "fisher_success",
    "group_rows",
    "holm",
    "mcnemar_exact",
    "pairwise_success",
    "stratified_difference",
    "success_tests",
    "summarize",
    "wilson",
]

DEFAULT_METRICS = (
    "time_to_goal",
    "path_length",
    "spl",
    "min_distance",
    "intrusion_ratio",
    "jerk_v",
    "jerk_w",
    "frozen_time",
)
"""Metric columns :func:`summarize` averages unless told otherwise."""

_Z95 = 1.959963984540054  # standard normal 97.5 % quantile
_Z80 = 0.8416212335729143  # standard normal 80 % quantile (a test's power of 80 %)


def wilson(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval ``(lo, hi)`` for a rate ``successes / n`` (95 % for the default ``z``); nan for n = 0."""
    if n <= 0:
        return math.nan, math.nan
    if not 0 <= successes <= n:
        raise ValueError(f"wilson: successes must be in [0, n={n}], got {successes}")
    p = successes / n
    denominator = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_mean(
    values: Iterable[float], *, level: float = 0.95, n_boot: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of the finite values and its percentile bootstrap interval.

    NaNs (undefined metrics) are dropped first; ``(nan, nan, nan)`` when none is
    left, and ``(x, x, x)`` for a single value. The resampling uses its own
    ``numpy.random.Generator`` seeded with ``seed``, so the interval is
    reproducible.
    """
    x = np.asarray(list(values), dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if len(x) == 1:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(n_boot, len(x)))].mean(axis=1)
    alpha = (1 - level) / 2
    lo, hi = np.quantile(means, [alpha, 1 - alpha])
    return mean, float(lo), float(hi)


def fisher_success(successes_a: int, n_a: int, successes_b: int, n_b: int) -> tuple[float, float]:
    """Two-sided Fisher exact test of equal success rates: ``(odds_ratio, p_value)``."""
    table = [[successes_a, n_a - successes_a], [successes_b, n_b - successes_b]]
    result = sps.fisher_exact(table, alternative="two-sided")
    return float(result.statistic), float(result.pvalue)


def fisher_min_difference(n_a: int, n_b: int, alpha: float = 0.05) -> float:
    """The smallest difference of success rates, ``|k_a / n_a - k_b / n_b|``, that a two-sided Fisher exact test
    (:func:`fisher_success`) finds significant, ``p < alpha``, with ``n_a`` and ``n_b`` episodes; nan where no
    outcome at those sizes is (one or two episodes a side at ``alpha = 0.05``).

    Every table of the two sizes is tested: under fixed margins (``K`` successes in all) the first row's count is
    hypergeometric, and a table's p-value is the probability of the tables no likelier than it, as scipy's
    ``fisher_exact`` computes it.
    """
    if n_a < 1 or n_b < 1:
        raise ValueError(f"fisher_min_difference: n_a and n_b must be >= 1, got {n_a} and {n_b}")
    best = math.inf
    for total in range(n_a + n_b + 1):
        k_a = np.arange(max(0, total - n_b), min(n_a, total) + 1)
        pmf = np.exp(_log_choose(n_a, k_a) + _log_choose(n_b, total - k_a) - _log_choose(n_a + n_b, total))
        ordered = np.sort(pmf)
        p = np.cumsum(ordered)[np.searchsorted(ordered, pmf * (1 + 1e-7), side="right") - 1]
        difference = np.abs(k_a / n_a - (total - k_a) / n_b)[p < alpha * (1 - 1e-9)]  # p = alpha is not below it
        if difference.size:
            best = min(best, float(difference.min()))
    return best if math.isfinite(best) else math.nan


def stratified_difference(strata: Iterable[tuple[int, int, int, int]]) -> dict[str, float]:
    """The difference of two success rates pooled over strata (cells), each ``(k_a, n_a, k_b, n_b)``.

    Each stratum's difference ``k_a / n_a - k_b / n_b`` is weighted by ``n_a n_b / (n_a + n_b)`` (the
    Mantel–Haenszel weight), so that cells with more episodes of one side do not tilt it, and its variance is the
    weighted sum of the strata's binomial variances. Returns ``difference``, its 95 % interval ``lo`` and
    ``hi``, the two-sided ``p`` of the z-test of no difference, and ``detectable``: the difference such a test
    finds with 80 % power at ``p < 0.05`` with these episodes. Strata without episodes of a side are skipped;
    nan everywhere when none is left.
    """
    weight = weighted = variance = 0.0
    for k_a, n_a, k_b, n_b in strata:
        if not (0 <= k_a <= n_a and 0 <= k_b <= n_b):
            raise ValueError(f"stratified_difference: a stratum must have 0 <= k <= n, got {(k_a, n_a, k_b, n_b)}")
        if not (n_a and n_b):
            continue
        p_a, p_b, w = k_a / n_a, k_b / n_b, n_a * n_b / (n_a + n_b)
        weight += w
        weighted += w * (p_a - p_b)
        variance += w**2 * (p_a * (1 - p_a) / n_a + p_b * (1 - p_b) / n_b)
    if not weight:
        return dict.fromkeys(("difference", "lo", "hi", "p", "detectable"), math.nan)
    difference, se = weighted / weight, math.sqrt(variance) / weight
    if se:
        p = float(2 * sps.norm.sf(abs(difference) / se))
    else:  # every stratum at a rate of 0 or 1 on both sides
        p = 1.0 if difference == 0 else 0.0
    return {
        "difference": difference,
        "lo": difference - _Z95 * se,
        "hi": difference + _Z95 * se,
        "p": p,
        "detectable": (_Z95 + _Z80) * se,
    }


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value of paired outcomes from the discordant pairs: ``only_a`` episodes that only
    A succeeded in, ``only_b`` only B (a binomial test at 1/2; 1 without discordant pairs)."""
    n = only_a + only_b
    return float(sps.binomtest(only_a, n, 0.5).pvalue) if n else 1.0


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values (monotone, capped at 1), in the input order."""
    p = np.asarray(p_values, dtype=float)
    m = len(p)
    if not m:
        return []
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate(p[order] * (m - np.arange(m))))
    out = np.empty(m)
    out[order] = adjusted
    return out.tolist()


def group_rows(rows: Iterable[Mapping[str, Any]], by: Sequence[str]) -> dict[tuple, list[Mapping[str, Any]]]:
    """Rows grouped by the values of the ``by`` columns, groups in first-seen order."""
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(k) for k in by), []).append(row)
    return groups


def summarize(
    rows: Iterable[Mapping[str, Any]],
    by: Sequence[str] = ("planner", "cell"),
    metrics: Sequence[str] = DEFAULT_METRICS,
    *,
    seed: int = 0,
    n_boot: int = 2000,
) -> list[dict[str, Any]]:
    """One dict per group of ``by``: the group's keys, ``n``, outcome rates and metric means.

    For each outcome ``o`` of :data:`hybridnav.tasks.OUTCOMES`: ``o`` (count),
    ``o_rate``, ``o_lo``, ``o_hi`` (Wilson 95 %). For each metric ``m``:
    ``m`` (mean of the finite values), ``m_lo``, ``m_hi`` (bootstrap 95 %),
    ``m_n`` (finite values). A metric missing from a row counts as nan.
    """
    out = []
    for key, group in group_rows(rows, by).items():
        n = len(group)
        summary: dict[str, Any] = dict(zip(by, key, strict=True)) | {"n": n}
        outcomes = [row.get("outcome") for row in group]
        for o in OUTCOMES:
            k = outcomes.count(o)
            lo, hi = wilson(k, n)
            summary |= {o: k, f"{o}_rate": k / n, f"{o}_lo": lo, f"{o}_hi": hi}
        for m in metrics:
            values = np.array([_float(row.get(m)) for row in group])
            mean, lo, hi = bootstrap_mean(values, seed=seed, n_boot=n_boot)
            summary |= {m: mean, f"{m}_lo": lo, f"{m}_hi": hi, f"{m}_n": int(np.isfinite(values).sum())}
        out.append(summary)
    return out


def success_tests(rows: Iterable[Mapping[str, Any]], pairs: Iterable[tuple[Any, str, str]]) -> list[dict[str, Any]]:
    """Fisher exact tests of success for the ``(cell, a, b)`` pairs (planners ``a`` and ``b`` in ``cell``),
    Holm-adjusted over all of them; a pair with a planner the cell did not run is left out.

    Each dict: ``cell``, ``a``, ``b``, ``success_a``, ``n_a``, ``success_b``, ``n_b``, ``odds_ratio``, ``p``,
    ``p_holm``, in the order of ``pairs``.
    """
    counts: dict[tuple[Any, str], list[int]] = {}
    for row in rows:
        c = counts.setdefault((row.get("cell"), row["planner"]), [0, 0])
        c[0] += row.get("outcome") == "success"
        c[1] += 1
    out = []
    for cell, a, b in pairs:
        if (cell, a) not in counts or (cell, b) not in counts:
            continue
        (sa, na), (sb, nb) = counts[(cell, a)], counts[(cell, b)]
        odds, p = fisher_success(sa, na, sb, nb)
        out.append(
            {"cell": cell, "a": a, "b": b, "success_a": sa, "n_a": na, "success_b": sb, "n_b": nb}
            | {"odds_ratio": odds, "p": p}
        )
    for test, adjusted in zip(out, holm([t["p"] for t in out]), strict=True):
        test["p_holm"] = adjusted
    return out


def pairwise_success(rows: Iterable[Mapping[str, Any]], cell: str) -> list[dict[str, Any]]:
    """:func:`success_tests` of every pair of planners in ``cell`` (first-seen order), Holm over the cell's pairs."""
    rows = [row for row in rows if row.get("cell") == cell]
    planners = dict.fromkeys(row["planner"] for row in rows)
    return success_tests(rows, [(cell, a, b) for a, b in itertools.combinations(planners, 2)])


def _log_choose(n: int, k: np.ndarray | int) -> np.ndarray:
    """``log(n choose k)``, elementwise."""
    return gammaln(n + 1) - gammaln(np.asarray(k) + 1) - gammaln(n - np.asarray(k) + 1)


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
