"""The agents' ablation from a benchmark run: per-seed and pooled success, planned tests, distance by type, VIP.

A run of ``eval/protocols/ablation.toml`` names each trained agent
``<agent>.<seed>`` (``sdrl-complete.seed1``: the agent ``sdrl-complete`` of
training seed 1); :func:`ablation_markdown` pools the seeds of an agent and
answers the agents issue's questions:

* success per cell, agent and seed, and pooled over the seeds (Wilson 95 %);
* the planned comparisons :data:`COMPARISONS` on the pooled counts, Fisher's
  exact test, Holm-adjusted over the comparisons of a cell; and pooled over the
  cells (:func:`eval.stats.stratified_difference`: the difference in points with
  its interval, and the difference the test finds with 80 % power), and across
  the training seeds (each seed's rate over the cells, Welch's t-test);
* each agent against the floor, the trivial reference planner (:data:`eval.report.REFERENCE`), when the run
  has it: the difference in points and Fisher's test, Holm over a cell's agents
  (an evaluation that cannot tell an agent from the floor says so here);
* the safety-zone intrusion ratio per pedestrian type, pooled over the
  navigation cells (do the semantic agents keep more distance from children
  and elders?), bootstrap 95 %;
* Fig. 4's claims as numbers: the robot–VIP distance standard deviation and
  the robot–VIP speed correlation in the guiding and following cells.

Run: ``python -m eval.ablation runs/ablation`` writes ``runs/ablation/ablation.md`` (``--episodes N``: only each
cell's first N episodes; ``--out``: elsewhere).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from scipy import stats as sps

from eval.report import REFERENCE, table
from eval.stats import bootstrap_mean, fisher_success, holm, stratified_difference, wilson
from eval.store import Store, StoreError
from hybridnav.sim.pedestrians import PedType

__all__ = ["COMPARISONS", "SEED_SEPARATOR", "ablation_markdown", "agent_of", "main", "planned_comparisons"]

SEED_SEPARATOR = "."
"""Between an agent and its training seed in a planner label: ``sdrl-complete.seed1``."""
COMPARISONS = (
    ("sdrl-complete", "sdrl-raw"),
    ("sdrl-complete", "sdrl-nosafe"),
    ("sdrl-safe", "sdrl-nosafe"),
    ("sdrl-complete", "sdrl-complete-nolookahead"),
)
"""The planned comparisons of the ablation (agents issue): semantics vs none, the safety zone's share, the state's;
and the lookahead's (``eval/protocols/lookahead.toml``: the same agent with ``lookahead = 0``). A run tests those
whose two agents it holds, in each generation it holds (:func:`planned_comparisons`)."""
PERSON_TYPES = tuple(k.name.lower() for k in (PedType.ADULT, PedType.CHILD, PedType.ELDER))
"""The pedestrian types of the intrusion table (``intrusion_<type>`` metrics, :mod:`eval.metrics`)."""

Row = Mapping[str, Any]


def agent_of(label: str) -> str:
    """The agent of a planner label (``sdrl-complete.seed1`` → ``sdrl-complete``; a plain label is its own)."""
    return label.split(SEED_SEPARATOR, 1)[0]


def planned_comparisons(planners: Sequence[str]) -> list[tuple[str, str]]:
    """:data:`COMPARISONS` in every generation among ``planners``' agents (:func:`agent_of`): the plain names'
    and, for each ``@<world>`` suffix there (``sdrl-complete@real``), the same pairs with it
    (``sdrl-complete@real`` against ``sdrl-raw@real``)."""
    agents = [agent_of(p) for p in planners]
    suffixes = dict.fromkeys(["", *(agent[agent.index("@") :] for agent in agents if "@" in agent)])
    return [(a + suffix, b + suffix) for suffix in suffixes for a, b in COMPARISONS]


def _pct(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]" if n else "—"


def _mean(values: Sequence[float]) -> str:
    mean, lo, hi = bootstrap_mean(list(values))
    return "—" if mean != mean else f"{mean:.3f} [{lo:.3f}, {hi:.3f}]"


def _welch(a: Sequence[float], b: Sequence[float]) -> str:
    """Welch's t-test of two sets of seeds' rates; "—" where it is undefined (a side of one seed, or no spread)."""
    if min(len(a), len(b)) < 2:
        return "—"
    shares = [statistics.variance(x) / len(x) for x in (a, b)]  # each mean's variance
    if not sum(shares):
        return "—"
    t = (statistics.fmean(a) - statistics.fmean(b)) / math.sqrt(sum(shares))
    # Welch–Satterthwaite degrees of freedom
    dof = sum(shares) ** 2 / sum(v**2 / (len(x) - 1) for v, x in zip(shares, (a, b), strict=True))
    return f"{2 * sps.t.sf(abs(t), dof):.3g}"


def _success(rows: Sequence[Row]) -> tuple[int, int]:
    return sum(r.get("outcome") == "success" for r in rows), len(rows)


def ablation_markdown(rows: Sequence[Row]) -> str:
    """The ablation tables (Markdown) of a run's episode rows."""
    cells = list(dict.fromkeys(r["cell"] for r in rows))
    labels = list(dict.fromkeys(r["planner"] for r in rows))
    agents = list(dict.fromkeys(agent_of(p) for p in labels))
    by: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        by.setdefault((r["cell"], r["planner"]), []).append(r)

    def pooled(cell: str, agent: str) -> list[Row]:
        return [r for p in labels if agent_of(p) == agent for r in by.get((cell, p), [])]

    out = ["# Ablation of the agents", "", "## Success per seed and pooled (Wilson 95 %)", ""]
    body = []
    for cell in cells:
        for agent in agents:
            seeds = [p for p in labels if agent_of(p) == agent and (cell, p) in by]
            if not seeds:  # an agent a protocol runs in some cells only
                continue
            per_seed = ", ".join(
                f"{p.partition(SEED_SEPARATOR)[2] or p}: {_pct(*_success(by[(cell, p)]))}" for p in seeds
            )
            body.append((cell, agent, per_seed, _pct(*_success(pooled(cell, agent)))))
    out += table(("cell", "agent", "seeds", "pooled"), body)

    def tested(cell: str, pairs: Sequence[tuple[str, str]]) -> list[tuple]:
        """``(a, b, successes a, n a, successes b, n b, odds ratio, p, Holm p)`` of each pair with episodes of
        both in ``cell``: Fisher's exact test on the pooled counts, Holm over the cell's tested pairs."""
        counts = [(a, b, *_success(pooled(cell, a)), *_success(pooled(cell, b))) for a, b in pairs]
        tests = [(*c, *fisher_success(*c[2:])) for c in counts if c[3] and c[5]]
        return [(*t, p_holm) for t, p_holm in zip(tests, holm([t[-1] for t in tests]), strict=True)]

    out += ["", "## Planned comparisons (pooled seeds; Fisher exact, Holm over a cell's comparisons)", ""]
    body = [
        (cell, a, b, f"{sa}/{na}", f"{sb}/{nb}", f"{odds:.3g}", f"{p:.3g}", f"{p_holm:.3g}")
        for cell in cells
        for a, b, sa, na, sb, nb, odds, p, p_holm in tested(cell, planned_comparisons(agents))
    ]
    out += table(("cell", "a", "b", "success a", "success b", "odds ratio", "p", "p (Holm)"), body)

    out += [
        "",
        "## Planned comparisons pooled over the cells, and across the seeds",
        "",
        "The difference of the cells' rates weighted by their episodes, its 95 % interval, a z-test (Holm over the "
        "comparisons) and the difference it finds with 80 % power; then each seed's rate over the cells and "
        "Welch's t-test across the seeds (does the difference hold for other training seeds?).",
        "",
    ]

    def seed_rates(agent: str, shared: Sequence[str]) -> list[float]:
        """Each seed's success rate over the cells ``shared``."""
        counts = [[_success(by.get((c, p), [])) for c in shared] for p in labels if agent_of(p) == agent]
        return [sum(k for k, _ in seed) / n for seed in counts if (n := sum(n for _, n in seed))]

    pooled_tests = []
    for a, b in planned_comparisons(agents):
        shared = [c for c in cells if pooled(c, a) and pooled(c, b)]
        if shared:
            strata = [(*_success(pooled(c, a)), *_success(pooled(c, b))) for c in shared]
            seeds = seed_rates(a, shared), seed_rates(b, shared)
            pooled_tests.append((a, b, strata, stratified_difference(strata), seeds))
    adjusted = holm([t["p"] for _, _, _, t, _ in pooled_tests])
    body = [
        (
            a,
            b,
            len(strata),
            _pct(sum(s[0] for s in strata), sum(s[1] for s in strata)),
            _pct(sum(s[2] for s in strata), sum(s[3] for s in strata)),
            f"{100 * t['difference']:+.1f} [{100 * t['lo']:+.1f}, {100 * t['hi']:+.1f}]",
            f"{p_holm:.3g}",
            f"{100 * t['detectable']:.1f}",
            " / ".join(f"{100 * r:.1f}" for r in seeds[0]),
            " / ".join(f"{100 * r:.1f}" for r in seeds[1]),
            _welch(*seeds),
        )
        for (a, b, strata, t, seeds), p_holm in zip(pooled_tests, adjusted, strict=True)
    ]
    header = ("a", "b", "cells", "success a", "success b", "points", "p (Holm)", "80 % power at")
    out += table((*header, "seeds a [%]", "seeds b [%]", "p (seeds, Welch)"), body)

    if REFERENCE in agents:
        out += ["", f"## Against the floor, `{REFERENCE}` (pooled seeds; Fisher exact, Holm over a cell's agents)", ""]
        versus_floor = [(a, REFERENCE) for a in agents if a != REFERENCE]
        body = [
            (cell, a, f"{k}/{n}", f"{f}/{nf}", f"{100 * (k / n - f / nf):+.0f}", f"{odds:.3g}", f"{p:.3g}", f"{ph:.3g}")
            for cell in cells
            for a, _, k, n, f, nf, odds, p, ph in tested(cell, versus_floor)
        ]
        out += table(("cell", "agent", "success", REFERENCE, "points", "odds ratio", "p", "p (Holm)"), body)

    task = {r["cell"]: r.get("task") for r in rows}
    nav = [c for c in cells if task[c] == "navigation"]
    out += [
        "",
        f"## Safety-zone intrusion ratio per pedestrian type (navigation cells: {', '.join(nav) or 'none'})",
        "",
    ]
    body = []
    for agent in agents:
        navrows = [r for c in nav for r in pooled(c, agent)]
        body.append((agent, *(_mean([r.get(f"intrusion_{k}") for r in navrows]) for k in PERSON_TYPES)))
    out += table(("agent", *PERSON_TYPES), body)

    vip = [c for c in cells if task[c] in ("guiding", "following")]
    if vip:
        out += ["", "## The VIP tasks (Fig. 4): robot–VIP distance std [m] and speed correlation [-]", ""]
        body = []
        for cell in vip:
            for agent in agents:
                rs = pooled(cell, agent)
                if not rs:
                    continue
                ok = sum(bool(r.get("task_success")) for r in rs)
                body.append(
                    (
                        cell,
                        agent,
                        _pct(ok, len(rs)),
                        _mean([r.get("vip_distance_std") for r in rs]),
                        _mean([r.get("vip_speed_corr") for r in rs]),
                    )
                )
        out += table(("cell", "agent", "task success", "vip_distance_std", "vip_speed_corr"), body)
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.ablation", description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a benchmark run folder (hybridnav benchmark --out)")
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="only each cell's first N episodes (so that planners a run took further are counted alike)",
    )
    parser.add_argument("--out", type=Path, default=None, help="the report's path (default: RUN/ablation.md)")
    args = parser.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    try:
        with Store.open(args.run) as store:
            rows = store.rows()
    except StoreError as err:
        parser.error(str(err))
    if args.episodes is not None:
        rows = [r for r in rows if r["episode"] < args.episodes]
    if not rows:
        parser.error(f"run {args.run}: no episodes stored")
    path = args.out or args.run / "ablation.md"
    path.write_text(ablation_markdown(rows))
    sys.stdout.write(f"wrote {path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
