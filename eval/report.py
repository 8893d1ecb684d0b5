"""``report.md`` from the results store: a summary that answers, outcome rates, metric means, tests, the paper's
numbers, figures.

:func:`write_report` works on the stored rows and the run's metadata only; it
never runs the world. The report opens with the protocol's description and
:func:`summary`: per cell with random start and goal, its description, each
planner's success, the best planner, whether each planner differs from the
reference planner (Fisher's exact test, Holm-adjusted over the report's
comparisons: each planner against the reference, and the planned comparisons)
and the smallest difference the cell's episode count could show at all. The
comparisons are tabulated below it; every pair of planners per cell goes to
the appendix ``report-pairwise.md``. Rates carry Wilson 95 % intervals, means
bootstrap 95 % intervals (:mod:`eval.stats`), both only where there is more
than one value; metric definitions are in :mod:`eval.metrics`.
"""

from __future__ import annotations

import math
import os
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from eval import protocol as protocols
from eval.metrics import METRICS
from eval.stats import fisher_min_difference, group_rows, pairwise_success, success_tests, summarize, wilson
from eval.worker import HARNESS_ERROR
from hybridnav.tasks import OUTCOMES, TASKS

__all__ = [
    "ALPHA",
    "NAV_METRICS",
    "PAIRWISE",
    "PAPER_CONDITIONS",
    "PAPER_SUCCESS",
    "REFERENCE",
    "VIP_METRICS",
    "cell_description",
    "paper_cells",
    "paper_comparison",
    "reproduce_command",
    "summary",
    "summary_text",
    "table",
    "write_report",
]

Row = Mapping[str, Any]

REFERENCE = "reference"
"""The planner every other is compared with by default: the built-in reference planner (:mod:`hybridnav.planners`)."""
ALPHA = 0.05
"""Significance level of the report's tests (after Holm's adjustment)."""
PAIRWISE = "report-pairwise.md"
"""The appendix beside ``report.md``: every pair of planners per cell."""

NAV_METRICS = ("time_to_goal", "path_length", "spl", "min_distance", "intrusion_ratio", "jerk_v", "jerk_w")
"""Metric means tabulated for every task."""
VIP_METRICS = ("vip_distance_mean", "vip_distance_std", "vip_band_share", "vip_lost_events", "vip_speed_corr")
"""Metric means tabulated, in addition, for the guiding and following tasks."""

PAPER_SUCCESS: dict[tuple[str, str], tuple[str, float]] = {
    ("sdrl-complete", "random"): (">", 0.90),
    ("sdrl-complete", "crowd"): (">", 0.90),
    ("sdrl-complete", "running"): ("=", 0.74),
    ("sdrl-safe", "random"): (">", 0.80),
    ("sdrl-safe", "crowd"): (">", 0.80),
    ("sdrl-safe", "running"): ("=", 0.63),
    ("sdrl-nosafe", "random"): ("<", 0.50),
    ("sdrl-nosafe", "crowd"): ("<", 0.50),
    ("sdrl-nosafe", "running"): ("<", 0.50),
    ("sdrl-raw", "random"): ("=", 0.67),
    ("sdrl-raw", "crowd"): ("=", 0.67),
    ("sdrl-raw", "running"): ("=", 0.47),
}
"""Paper Sec. IV navigation success rates (``docs/design.md``, Metrics) by (planner, scenario): ``(relation, rate)``.
The paper's "20 obstacles" scenario is our ``random``."""
PAPER_CONDITIONS: dict[str, dict[str, Any]] = {
    "random": {"map": "open", "n_pedestrians": 20, "speed": 0.3},
    "crowd": {"map": "open", "n_pedestrians": 20, "speed": 0.3},
    "running": {"map": "open", "n_pedestrians": 20, "speed": 1.0},
}
"""The paper's navigation cells by scenario: its open room, 20 pedestrians, their speed [m/s]. A protocol cell
is compared with :data:`PAPER_SUCCESS` only under these conditions (a parameter the cell leaves out has the
scenario's default, which is the paper's: ``hybridnav.scenarios.ScenarioParams``)."""


def _pct(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{100 * x:.0f}"


def _rate(k: int, n: int) -> str:
    """A rate [%] with its Wilson 95 % interval; a single episode's without one (it is 0 or 100)."""
    if not n:
        return "–"
    if n == 1:
        return _pct(k / n)
    lo, hi = wilson(k, n)
    return f"{_pct(k / n)} [{_pct(lo)}, {_pct(hi)}]"


def _num(x: Any) -> str:
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return "–"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


def _mean(s: Mapping[str, Any], m: str) -> str:
    """A mean with its bootstrap interval, the interval left out where it is one value (one episode, all equal)."""
    if not s.get(f"{m}_n"):
        return "–"
    lo, hi = _num(s[f"{m}_lo"]), _num(s[f"{m}_hi"])
    return _num(s[m]) if s[f"{m}_n"] < 2 or lo == hi else f"{_num(s[m])} [{lo}, {hi}]"


def _p(p: float) -> str:
    return f"{p:.2g}"


def table(header: Sequence[str], body: Sequence[Sequence[Any]]) -> list[str]:
    """A Markdown table's lines: ``header``, then a row per item of ``body`` (``|`` in a cell escaped)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in body]


def _cell_label(rows: Sequence[Row], cell: Any) -> str:
    fixed = any(r.get("fixed") for r in rows if r.get("cell") == cell)
    return f"{cell} (fixed)" if fixed else str(cell)


def paper_cells(cells: Sequence[Mapping[str, Any]]) -> set[str]:
    """Labels of the protocol cells (``Protocol.to_dict()["cells"]``) that are one of the paper's.

    That is: navigation from a random start to a random goal, on a scenario of :data:`PAPER_CONDITIONS`, with
    its map, crowd size and speed (the station map, indoor floors, other crowds are not the paper's).
    """
    out = set()
    for cell in cells:
        conditions = PAPER_CONDITIONS.get(cell.get("scenario", ""))
        if conditions is None or cell.get("task") != "navigation" or cell.get("fixed"):
            continue
        params = cell.get("params") or {}
        if all(params.get(k) is None or params.get(k) == v for k, v in conditions.items()):
            out.add(str(cell.get("label")))
    return out


def paper_comparison(rows: Sequence[Row], cells: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Our navigation success beside the paper's, per planner × cell that is one of the paper's (:func:`paper_cells`).

    ``cells`` are the protocol's cells as stored (``meta["protocol"]["cells"]``). ``agrees`` says whether the
    paper's claim is compatible with our Wilson interval: ``> x`` needs hi > x, ``< x`` needs lo < x,
    ``= x`` needs lo ≤ x ≤ hi.
    """
    theirs = paper_cells(cells)
    nav = [r for r in rows if r.get("cell") in theirs]
    out = []
    for (planner, cell, scenario), group in group_rows(nav, ("planner", "cell", "scenario")).items():
        if (planner, scenario) not in PAPER_SUCCESS:
            continue
        relation, value = PAPER_SUCCESS[(planner, scenario)]
        n, k = len(group), sum(r.get("outcome") == "success" for r in group)
        lo, hi = wilson(k, n)
        agrees = {">": hi > value, "<": lo < value, "=": lo <= value <= hi}[relation]
        out.append(
            {"planner": planner, "cell": cell, "scenario": scenario, "paper": f"{relation} {100 * value:.0f} %"}
            | {"n": n, "success": k, "rate": k / n, "lo": lo, "hi": hi, "agrees": agrees}
        )
    return out


def cell_description(cell: Mapping[str, Any]) -> str:
    """A stored cell's ``description``, else one made of its scenario, task, fixed start and goal and parameters."""
    if cell.get("description"):
        return str(cell["description"])
    words = [f"{cell.get('scenario', '?')} scenario, {cell.get('task', '?')}"]
    words += ["the map's fixed start and goal"] if cell.get("fixed") else []
    words += [f"{k} = {v}" for k, v in (cell.get("params") or {}).items()]
    return ", ".join(words)


def _cells(rows: Sequence[Row], meta: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The stored protocol's cells that have rows, in its order, then any other cell of the rows (from a row)."""
    protocol = meta.get("protocol") if isinstance(meta.get("protocol"), Mapping) else {}
    present = dict.fromkeys(str(r.get("cell")) for r in rows)
    out = {str(c.get("label")): dict(c) for c in protocol.get("cells", []) if str(c.get("label")) in present}
    for r in rows:
        keys = ("scenario", "task", "fixed")
        out.setdefault(str(r.get("cell")), {"label": str(r.get("cell"))} | {k: r.get(k) for k in keys})
    return list(out.values())


def _comparisons(
    rows: Sequence[Row], cells: Sequence[Mapping[str, Any]], reference: str, planned: Sequence[tuple[str, str]]
) -> list[dict[str, Any]]:
    """The comparisons that matter, per cell with random start and goal: each planner against ``reference``, then
    the ``planned`` pairs the cell holds; Fisher's test, Holm over all of them. Each test has ``planned`` (bool)."""
    pairs = []
    for cell in cells:
        label = cell["label"]
        planners = list(dict.fromkeys(r["planner"] for r in rows if r.get("cell") == label))
        mine = [(a, reference) for a in planners if a != reference] if reference in planners else []
        mine += [
            (a, b) for a, b in planned if a in planners and b in planners and (a, b) not in mine and (b, a) not in mine
        ]
        pairs += [(label, a, b) for a, b in mine]
    tests = success_tests([r for r in rows if not r.get("fixed")], pairs)
    return [t | {"planned": t["b"] != reference} for t in tests]


def summary(
    rows: Sequence[Row],
    meta: Mapping[str, Any],
    *,
    reference: str = REFERENCE,
    planned: Sequence[tuple[str, str]] = (),
) -> dict[str, Any]:
    """What the report's first screen says: per cell with random start and goal, each planner's success, the
    best planners, which differ from ``reference``, and the smallest difference the cell's n could show.

    Returns ``tests`` (the comparisons: each planner against ``reference`` per cell, then the ``planned`` pairs
    of planners a cell holds; Fisher, Holm over all of them, :func:`eval.stats.success_tests`), ``threshold``
    (Holm's first, the smallest: :data:`ALPHA` over the number of tests), ``qualitative`` (the fixed start
    and goal cells) and ``cells``: ``label``, ``description`` (:func:`cell_description`), ``n_min``,
    ``n_max``, ``planners`` (each: ``planner``, ``n``, ``success``, ``rate``, ``test`` against the reference
    or ``None``, ``differs``: p (Holm) < :data:`ALPHA`), ``best`` (the planners of the highest rate),
    ``reference`` (whether the cell ran it) and ``detectable``: the smallest difference of success rates
    that could reach p (Holm) < :data:`ALPHA` with ``n_min`` episodes a planner (nan: none could).
    """
    rows = list(rows)
    cells = _cells(rows, meta)
    quantitative = [c for c in cells if not c.get("fixed")]
    tests = _comparisons(rows, quantitative, reference, planned)
    against = {(t["cell"], t["a"]): t for t in tests if not t["planned"]}
    threshold = ALPHA / max(len(tests), 1)
    out = []
    for cell in quantitative:
        planners = []
        for (planner,), group in group_rows([r for r in rows if r.get("cell") == cell["label"]], ("planner",)).items():
            k, n = sum(r.get("outcome") == "success" for r in group), len(group)
            test = against.get((cell["label"], planner))
            differs = test is not None and test["p_holm"] < ALPHA
            planners.append({"planner": planner, "n": n, "success": k, "rate": k / n, "test": test, "differs": differs})
        top = max(p["rate"] for p in planners)
        n_min, n_max = min(p["n"] for p in planners), max(p["n"] for p in planners)
        out.append(
            {"label": cell["label"], "description": cell_description(cell), "n_min": n_min, "n_max": n_max}
            | {"planners": planners, "best": [p["planner"] for p in planners if p["rate"] == top]}
            | {"reference": any(p["planner"] == reference for p in planners)}
            | {"detectable": fisher_min_difference(n_min, n_min, threshold)}
        )
    qualitative = [c for c in cells if c.get("fixed")]
    return {"reference": reference, "tests": tests, "threshold": threshold, "cells": out, "qualitative": qualitative}


def _best_text(cell: Mapping[str, Any], names: int | None = None) -> str:
    """The cell's best planners and their success; a tie says so, and beyond ``names`` names says how many more."""
    best = [p for p in cell["planners"] if p["planner"] in cell["best"]]
    if not best[0]["success"]:
        return "none succeeded"
    shown = best if names is None else best[:names]
    more = f" and {len(best) - len(shown)} more" if len(shown) < len(best) else ""
    tie = f"tie of {len(best)}: " if len(best) > 1 else ""
    if len({p["n"] for p in best}) == 1:
        return f"{tie}{', '.join(p['planner'] for p in shown)}{more}: {_rate(best[0]['success'], best[0]['n'])}"
    return tie + ", ".join(f"{p['planner']} {_rate(p['success'], p['n'])}" for p in shown) + more


def _differs_text(cell: Mapping[str, Any], reference: str) -> str:
    if not cell["reference"]:
        return f"– (no {reference} planner here)"
    tested = [p for p in cell["planners"] if p["test"] is not None]
    if not tested:
        return f"– ({reference} alone)"
    ref = next(p for p in cell["planners"] if p["planner"] == reference)
    differ = [p for p in tested if p["differs"]]
    if not differ:
        return f"none (smallest p = {_p(min(p['test']['p_holm'] for p in tested))})"
    return ", ".join(
        f"{p['planner']} {'higher' if p['rate'] > ref['rate'] else 'lower'} (p = {_p(p['test']['p_holm'])})"
        for p in differ
    )


def _detectable_text(cell: Mapping[str, Any]) -> str:
    d = cell["detectable"]
    return "none: n too small" if not math.isfinite(d) else f"≥ {100 * d:.0f} points"


def _summary_rows(
    s: Mapping[str, Any], *, described: bool, names: int | None = None
) -> tuple[list[str], list[list[Any]]]:
    header = ["cell", *(["what it is"] if described else []), "n", "best: success [%]"]
    header += [f"differs from {s['reference']}", "smallest detectable difference"]
    body = []
    for c in s["cells"]:
        n = str(c["n_min"]) if c["n_min"] == c["n_max"] else f"{c['n_min']}–{c['n_max']}"
        described_cell = [c["description"]] if described else []
        answer = [_best_text(c, names), _differs_text(c, s["reference"]), _detectable_text(c)]
        body.append([c["label"], *described_cell, n, *answer])
    return header, body


def _caveat(s: Mapping[str, Any]) -> list[str]:
    """The sample-size warning where no cell's n can show any difference after Holm's adjustment."""
    if not s["cells"] or any(math.isfinite(c["detectable"]) for c in s["cells"]):
        return []
    return [
        f"**At these sample sizes no difference can be significant** (p (Holm) < {ALPHA:g} over {len(s['tests'])} "
        "comparisons): this run shows that the pipeline works, not which planner is better."
    ]


def summary_text(s: Mapping[str, Any]) -> str:
    """:func:`summary` as aligned plain text, what ``hybridnav benchmark`` prints at its end."""
    if not s["cells"]:
        return "summary: no cell with random start and goal"
    header, body = _summary_rows(s, described=False, names=3)
    grid = [header, *([str(c) for c in row] for row in body)]
    widths = [max(len(row[i]) for row in grid) for i in range(len(header))]
    lines = [
        f"summary: success [%] with Wilson 95 % intervals; differs: Fisher, Holm over {len(s['tests'])} comparisons, "
        f"p < {ALPHA:g}"
    ]
    lines += ["  " + "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in grid]
    return "\n".join(lines + [line.replace("**", "") for line in _caveat(s)])


def _summary_lines(s: Mapping[str, Any]) -> list[str]:
    lines = ["## Summary", ""]
    if not s["cells"]:
        return [*lines, "No cell with random start and goal: nothing to compare.", ""]
    m, ref = len(s["tests"]), s["reference"]
    lines += [
        f"Success [%] with Wilson 95 % intervals, over the cell's n episodes per planner. *Differs from {ref}*: "
        f"two-sided Fisher exact test of the planner's success against the reference planner's (`{ref}`) in the "
        f"cell, Holm-adjusted over the report's {m} comparisons ([Comparisons](#comparisons)), listed where "
        f"p (Holm) < {ALPHA:g}. *Smallest detectable difference*: the smallest difference in success that can "
        f"reach p (Holm) < {ALPHA:g} with the cell's n (Fisher at Holm's first threshold, {ALPHA:g} / {m}); a "
        "smaller true difference cannot show in this run.",
        "",
    ]
    lines += table(*_summary_rows(s, described=True))
    lines += ["", *_caveat(s)] if _caveat(s) else []
    planners = list(dict.fromkeys(p["planner"] for c in s["cells"] for p in c["planners"]))
    planners.sort(key=lambda name: name != ref)  # the reference first
    body = []
    for c in s["cells"]:
        by = {p["planner"]: p for p in c["planners"]}
        ref_rate = by[ref]["rate"] if ref in by else math.nan
        row = [c["label"]]
        for name in planners:
            p = by.get(name)
            if p is None:
                row.append("")
                continue
            text = _rate(p["success"], p["n"]) + ((" ▲" if p["rate"] > ref_rate else " ▼") if p["differs"] else "")
            row.append(f"**{text}**" if name in c["best"] and p["success"] else text)
        body.append(row)
    lines += ["", f"Success [%] of every planner: **bold** the cell's best, ▲/▼ higher/lower than `{ref}` at"]
    lines += [f"p (Holm) < {ALPHA:g}, blank where the cell did not run the planner.", ""]
    lines += table(["cell", *planners], body)
    if s["qualitative"]:
        lines += ["", "Qualitative cells, one figure each (`figures/traj_<cell>.png`), outcomes in the task sections:"]
        lines += ["", *(f"- {c['label']}: {cell_description(c)}" for c in s["qualitative"])]
    return [*lines, ""]


def _test_row(t: Mapping[str, Any]) -> list[Any]:
    difference = 100 * (t["success_a"] / t["n_a"] - t["success_b"] / t["n_b"])
    counts = [f"{t['success_a']}/{t['n_a']}", f"{t['success_b']}/{t['n_b']}"]
    return [t["cell"], t["a"], t["b"], *counts, f"{difference:+.0f}", _p(t["p"]), _p(t["p_holm"])]


_TEST_HEADER = ["cell", "planner a", "planner b", "success a", "success b", "a − b [points]", "p", "p (Holm)"]


def _comparison_lines(s: Mapping[str, Any]) -> list[str]:
    lines = ["## Comparisons", ""]
    if not s["tests"]:
        return [*lines, f"No cell with random start and goal holds `{s['reference']}` or a planned pair.", ""]
    lines += [
        f"Each planner against `{s['reference']}` in every cell with random start and goal, then the planned "
        f"comparisons a cell holds: two-sided Fisher exact tests, Holm-adjusted over these {len(s['tests'])}. "
        f"Every pair of planners per cell: [{PAIRWISE}]({PAIRWISE}).",
        "",
    ]
    body = [[*_test_row(t), "planned" if t["planned"] else f"vs {s['reference']}"] for t in s["tests"]]
    return [*lines, *table([*_TEST_HEADER, "comparison"], body), ""]


def _pairwise_appendix(rows: Sequence[Row], meta: Mapping[str, Any], name: str) -> str:
    """``report-pairwise.md``: Fisher's test of every pair of planners per cell (the protocol's order), Holm within
    the cell."""
    quantitative = [r for r in rows if not r.get("fixed")]
    cells = [c["label"] for c in _cells(rows, meta) if not c.get("fixed")]
    tests = [t for cell in cells for t in pairwise_success(quantitative, cell)]
    lines = [f"# hybridnav benchmark: {name}, every pair of planners", ""]
    lines += [
        "Success of every pair of planners in each cell with random start and goal: two-sided Fisher exact tests,",
        "Holm-adjusted within each cell (the summary's comparisons are adjusted together instead: `report.md`).",
        "",
    ]
    if not tests:
        return "\n".join([*lines, "No cell with two planners.", ""])
    body = [[*_test_row(t), _num(t["odds_ratio"])] for t in tests]
    return "\n".join([*lines, *table([*_TEST_HEADER, "odds ratio"], body), ""])


def _agrees(comparison: Mapping[str, Any]) -> str:
    return "yes" if comparison["agrees"] else "**no**"


def _meta_lines(meta: Mapping[str, Any]) -> list[str]:
    protocol = meta.get("protocol") or {}
    name = protocol.get("name", "?") if isinstance(protocol, Mapping) else str(protocol)
    machine = meta.get("machine") or {}
    machine_text = ", ".join(f"{k}: {v}" for k, v in machine.items()) if isinstance(machine, Mapping) else str(machine)
    return [
        f"- Protocol: **{name}** (hash `{meta.get('protocol_hash', '?')}`)",
        f"- Code version: `{meta.get('code_version', '?')}`",
        f"- Machine: {machine_text or '?'}",
        f"- Created: {meta.get('created', '?')}",
    ]


def _task_section(task: str, rows: Sequence[Row], seed: int) -> list[str]:
    metrics = NAV_METRICS + (VIP_METRICS if task != "navigation" else ())
    summary = summarize(rows, by=("cell", "planner"), metrics=metrics, seed=seed)
    outcomes = [o for o in OUTCOMES if o != "error" or any(s["error"] for s in summary)]
    lines = [f"## Task: {task}", "", "Outcome rates [%] with Wilson 95 % intervals (none for a single episode).", ""]
    lines += table(
        ["cell", "planner", "n", *outcomes],
        [
            [_cell_label(rows, s["cell"]), s["planner"], s["n"], *(_rate(s[o], s["n"]) for o in outcomes)]
            for s in summary
        ],
    )
    lines += _collision_lines(rows)
    lines += ["", "Means with bootstrap 95 % intervals where there are two values or more (time to goal over successes"]
    lines += ["only; see definitions below).", ""]
    lines += table(
        ["cell", "planner", *metrics],
        [[_cell_label(rows, s["cell"]), s["planner"], *(_mean(s, m) for m in metrics)] for s in summary],
    )
    return [*lines, ""]


def _collision_lines(rows: Sequence[Row]) -> list[str]:
    """Collisions by who moved into whom (``collision_by_robot``): the robot, or an agent walking into it."""
    collided = [r for r in rows if r.get("outcome") == "collision"]
    if not collided or not any("collision_by_robot" in r for r in collided):
        return []
    groups = group_rows(collided, ("cell", "planner"))
    body = []
    for (cell, planner), g in groups.items():
        blame = [r.get("collision_by_robot") for r in g]
        by_robot = sum(b == 1.0 for b in blame)
        by_agent = sum(b == 0.0 for b in blame)
        standing = sum(r.get("collision_into_standing") == 1.0 for r in g)
        unknown = len(g) - by_robot - by_agent
        body.append([_cell_label(rows, cell), planner, len(g), by_robot, by_agent, standing, unknown])
    lines = ["", "Collisions by who moved into whom (`collision_by_robot`): the robot drove into it, or an agent"]
    lines += ["walked into a robot that (nearly) stood or backed off; of those, how many walked into a robot that"]
    lines += ["had stood still in their view for a second or more (`collision_into_standing`).", ""]
    header = ["cell", "planner", "collisions", "robot drove in", "agent walked in", "into a standing robot", "unknown"]
    return lines + table(header, body)


def reproduce_command(meta: Mapping[str, Any], out_dir: str | Path) -> str:
    """The ``hybridnav benchmark`` command that runs what the store of ``out_dir`` holds (``meta``: its metadata).

    Every run into the store is recorded (``meta["runs"]``, :func:`eval.runner.run_protocol`); the command
    selects their union: ``--planners`` unless no run selected planners, ``--first-episode`` (the
    smallest) unless every run started at 0, ``--episodes`` (up to the last episode any run ran) unless
    a run ran the protocol's counts, and ``--episode-wall-limit`` when one was given.
    Run into the same folder it resumes and adds nothing; into a new one it reruns the same episodes.
    """
    protocol = meta.get("protocol") or {}
    source = protocol.get("path") or protocol.get("name", "quick") if isinstance(protocol, Mapping) else protocol
    runs = [r for r in meta.get("runs") or [] if isinstance(r, Mapping)]
    words = ["hybridnav", "benchmark", "--protocol", str(source), "--out", Path(out_dir).as_posix()]
    options = [r.get("options", {"episodes": r.get("episodes")}) for r in runs]
    if any(o.get("planners") is not None for o in options):
        entries = {}  # label → entry, in first-run order; a run of the protocol's planners adds those it ran
        for run, o in zip(runs, options, strict=True):
            for entry in o["planners"] if o.get("planners") is not None else run.get("planners", []):
                entries.setdefault(entry if isinstance(entry, str) else entry["label"], entry)
        words += ["--planners", protocols.planners_text(list(entries.values()))]
    first = min((int(o.get("first_episode") or 0) for o in options), default=0)
    if first:
        words += ["--first-episode", str(first)]
    if options and all(o.get("episodes") is not None for o in options):
        stop = max(int(o.get("first_episode") or 0) + int(o["episodes"]) for o in options)
        words += ["--episodes", str(stop - first)]
    limits = [o["episode_wall_limit"] for o in options if o.get("episode_wall_limit") is not None]
    if limits:
        words += ["--episode-wall-limit", f"{limits[-1]:g}"]
    return shlex.join(words)


def _paper_lines(rows: Sequence[Row], protocol: Mapping[str, Any]) -> list[str]:
    comparison = paper_comparison(rows, protocol.get("cells", []))
    lines = ["## Paper's navigation success beside ours", ""]
    if not comparison:
        text = "No navigation cell of a paper planner (sdrl-*) under the paper's conditions (random start and goal in "
        text += "the open room, 20 pedestrians at the scenario's speed: random, crowd, running)."
        return [*lines, text, ""]
    lines += ["Paper Sec. IV, 500 episodes per planner × scenario; ours with Wilson 95 % intervals.", ""]
    lines += table(
        ["planner", "scenario", "cell", "paper", "ours [%]", "n", "compatible"],
        [
            [c["planner"], c["scenario"], c["cell"], c["paper"], _rate(c["success"], c["n"]), c["n"], _agrees(c)]
            for c in comparison
        ],
    )
    n = max(c["n"] for c in comparison)
    widths = [hi - lo for lo, hi in (wilson(k, n) for k in range(n + 1))]
    text = f"*Compatible*: the paper's figure lies in our 95 % interval. With {n} episodes a planner that interval "
    text += f"is {100 * min(widths):.0f} to {100 * max(widths):.0f} points wide (narrowest at 0 or {n} successes), "
    text += "and the wider it is, the less a *yes* says."
    return [*lines, "", text, ""]


def write_report(
    rows: Sequence[Row],
    meta: Mapping[str, Any],
    figures: Sequence[str | Path],
    out_dir: str | Path,
    *,
    reference: str = REFERENCE,
    planned: Sequence[tuple[str, str]] = (),
    seed: int = 0,
) -> Path:
    """Write ``out_dir/report.md`` (and its appendix :data:`PAIRWISE`) from the stored rows, the run's metadata
    and the figure paths; returns the report's path.

    ``reference`` is the planner every other is compared with, ``planned`` the protocol's planned comparisons
    (pairs of planners, tested in each cell that ran both): :func:`summary`. ``seed`` seeds the bootstrap
    intervals (the report is reproducible).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = list(rows)
    protocol = meta.get("protocol") if isinstance(meta.get("protocol"), Mapping) else {}
    name = protocol.get("name", "quick") if protocol else str(meta.get("protocol", "quick"))
    lines = [f"# hybridnav benchmark: {name}", ""]
    lines += [str(protocol["description"]), ""] if protocol.get("description") else []
    s = summary(rows, meta, reference=reference, planned=planned)
    lines += _summary_lines(s)
    errors = sum(r.get("outcome") == "error" for r in rows)
    harness = sum(r.get("outcome") == "error" and str(r.get("reason", "")).startswith(HARNESS_ERROR) for r in rows)
    lines += ["## Run", "", *_meta_lines(meta)]
    lines += [
        f"- Episodes: {len(rows)} ({errors} ended with an error: {errors - harness} of the planner or its worker, "
        f"{harness} of the harness, whose scenario could not be made; see the `reason` column)",
        "",
    ]
    if not rows:
        lines += ["No episodes in the store.", ""]
    lines += _comparison_lines(s)
    tasks = [t for t in TASKS if any(r.get("task") == t for r in rows)]
    tasks += sorted({str(r.get("task")) for r in rows} - set(TASKS))
    for task in tasks:
        lines += _task_section(task, [r for r in rows if r.get("task") == task], seed)
    lines += _paper_lines(rows, protocol)
    lines += ["## Figures", ""]
    for fig in figures:
        rel = Path(os.path.relpath(Path(fig).resolve(), out.resolve())).as_posix()
        lines += [f"![{Path(fig).stem}]({rel})", ""]
    if not figures:
        lines += ["No figures.", ""]
    used = dict.fromkeys(NAV_METRICS + (VIP_METRICS if any(t != "navigation" for t in tasks) else ()))
    lines += ["## Metric definitions", "", *(f"- `{m}`: {METRICS[m]}" for m in used), ""]
    lines += ["## How to reproduce", "", "```", reproduce_command(meta, out), "```", ""]
    (out / PAIRWISE).write_text(_pairwise_appendix(rows, meta, name), encoding="utf-8")
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
