"""``hybridnav benchmark``: the subcommand ``eval`` contributes to the ``hybridnav`` command line.

Declared in the ``hybridnav.commands`` entry-point group (pyproject.toml), so that
:mod:`hybridnav.cli` builds it without importing ``eval``.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

from hybridnav.options import add_parser, int_at_least, output_file, output_folder, positive_float

__all__ = ["EXPORTS", "add_benchmark"]

EXPORTS = ("episodes.csv", "episodes.parquet", "report.md", "report-pairwise.md")
"""The files ``hybridnav benchmark`` writes beside the store (and the folder ``figures/``): checked before any
episode runs."""


def _check_outputs(out: Path) -> None:
    """Check that the run folder, its store, the exports and ``figures/`` can be written (``ValueError`` naming
    the path), before anything runs and without making anything: no run is lost to an output that fails."""
    output_folder(out, make=False)
    if out.is_dir():
        for name in EXPORTS:
            output_file(out / name)
        output_folder(out / "figures", make=False)


def _write_figures(rows: list, store, meta: dict, folder: Path) -> list[Path]:
    """The figures of the store in ``folder``, and only those: a figure of an earlier run into the folder that
    this one does not make (a planner or cell no longer there, a store discarded with ``--force``) is removed."""
    from eval.plots import make_figures

    figures = make_figures(rows, store.trajectory, meta, folder)
    for stale in set(folder.glob("*.png")) - {Path(f) for f in figures}:
        stale.unlink(missing_ok=True)
    return figures


def _benchmark(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav benchmark``: run a protocol into a store, then export, plot and report from the store alone."""
    from eval import protocol as protocols
    from eval.runner import default_workers, run_protocol
    from eval.store import Store, StoreError

    try:
        protocol = protocols.load(args.protocol)
    except ValueError as e:
        parser.error(f"argument --protocol: {e}")
    out = Path(args.out) if args.out else Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}_{protocol.name}"
    try:
        planners = protocols.parse_planners_text(args.planners) if args.planners is not None else None
    except ValueError as e:
        parser.error(f"argument --planners: {e}")
    if planners is not None and not planners:
        parser.error("argument --planners: empty; allowed: comma-separated planner names (see `hybridnav planners`)")
    if args.address is not None and args.backend != "ray":
        parser.error("argument --address: needs --backend ray")
    try:
        _check_outputs(out)
    except ValueError as e:
        parser.error(f"argument --out: {e}")
    try:
        summary = run_protocol(
            protocol,
            out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            episodes=args.episodes,
            first_episode=args.first_episode,
            planners=planners,
            episode_wall_limit=args.episode_wall_limit,
            force=args.force,
            retries=args.retries,
            progress=not args.no_progress,
        )
    except ValueError as e:
        if str(e).startswith(("planner", protocols.SELECTED)):
            parser.error(f"argument --planners: {e}")
        if str(e).startswith("first_episode"):
            parser.error(f"argument --first-episode: {e}")
        parser.error(f"argument --protocol: {e}" if str(e).startswith(protocol.path) else str(e))
    except StoreError as e:
        parser.error(f"argument --out: {e}")
    except KeyboardInterrupt:
        print(f"interrupted; the finished episodes are in {out}; rerun the same command to resume", file=sys.stderr)
        return 130
    where = "Ray" if args.backend == "ray" else f"{args.workers or default_workers()} local workers"
    print(
        f"benchmark {protocol.name}: {summary.total} episodes of {len(summary.planners)} planners "
        f"({summary.done_before} stored before, {summary.ran} run now, {summary.errors} errors) "
        f"in {summary.wall_s:.1f} s on {where}"
    )
    try:
        with Store.open(out) as store:
            rows, meta = store.rows(), store.meta()
            size = store.size()
            per = size["file_bytes"] / max(len(rows), 1)
            print(f"  store:    {store.path} ({size['file_bytes'] / 1e6:.1f} MB, {per / 1e3:.1f} KB per episode)")
            print(f"  episodes: {store.export_csv(out / 'episodes.csv')}")
            try:
                print(f"  parquet:  {store.export_parquet(out / 'episodes.parquet')}")
            except ImportError:
                print("  parquet:  skipped (needs pyarrow: pip install 'hybridnav[eval]')")
            try:
                from eval.ablation import planned_comparisons
                from eval.report import PAIRWISE, summary, summary_text, write_report
            except ImportError as e:
                print(f"  figures and report: skipped ({e})")
                return 0
            figures = _write_figures(rows, store, meta, out / "figures")
            print(f"  figures:  {out / 'figures'} ({len(figures)} PNG)")
            planned = planned_comparisons(list(dict.fromkeys(r["planner"] for r in rows)))
            print(f"  report:   {write_report(rows, meta, figures, out, planned=planned)}")
            print(f"  pairwise: {out / PAIRWISE}")
            print(summary_text(summary(rows, meta, planned=planned)))
    except (OSError, StoreError) as e:  # the episodes are stored: a rerun of the same command writes the rest
        print(f"error: the exports of {out} could not be written ({e}); the episodes are stored", file=sys.stderr)
        return 1
    return 0


def add_benchmark(subparsers: argparse._SubParsersAction) -> None:
    """Add ``hybridnav benchmark`` (the ``hybridnav.commands`` entry point of ``eval``)."""
    from eval.protocol import BUILTIN_PROTOCOLS
    from eval.runner import BACKENDS, RETRIES, WALL_LIMIT_FACTOR

    p = add_parser(
        subparsers,
        "benchmark",
        help="run a benchmark protocol (planners × scenarios × tasks × seeds) and write its report",
        description="Run a benchmark protocol into a results store (a rerun into the same --out resumes it), "
        "then export episodes.csv/.parquet and write figures and report.md from the store.",
    )
    p.add_argument(
        "--protocol",
        default=BUILTIN_PROTOCOLS[0],
        help=f"a built-in protocol {list(BUILTIN_PROTOCOLS)} or a .toml file",
    )
    p.add_argument(
        "--planners",
        default=None,
        help="comma-separated planners to run: names (`hybridnav planners`, 'my_planners:MyPlanner', "
        "'ompl+my_planners:MyPlanner'), labels of the protocol, or TOML tables with settings, "
        '\'{ name = "mpc", label = "mpc-h12", horizon = 12 }\'; a planner of the protocol runs in the cells that list '
        "it, one that no cell lists in every cell (default: every planner of the protocol that can be made here)",
    )
    p.add_argument(
        "--episodes", type=int_at_least(1), default=None, help="at most N episodes per cell (default: the protocol's)"
    )
    p.add_argument(
        "--first-episode",
        type=int_at_least(0),
        default=0,
        help="start each cell at episode N (default 0): every episode keeps its seed, so a run from 100 on "
        "extends one of the first 100",
    )
    p.add_argument("--workers", type=int_at_least(1), default=None, help="worker processes (default: CPU count)")
    p.add_argument("--backend", choices=BACKENDS, default=BACKENDS[0], help="local process pool or Ray")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--out", default=None, help="run folder (default: runs/<timestamp>_<protocol>)")
    p.add_argument(
        "--episode-wall-limit",
        type=positive_float,
        default=None,
        help="wall-clock seconds after which an episode is stopped and recorded as error "
        f"(default: {WALL_LIMIT_FACTOR:g} × the protocol's timeout)",
    )
    p.add_argument("--force", action="store_true", help="discard a store of another protocol or code version in --out")
    p.add_argument(
        "--retries",
        type=int_at_least(0),
        default=RETRIES,
        help="times a rerun retries an episode whose worker was killed from outside (a signal such as the OOM "
        "killer's), before its error stays",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=partial(_benchmark, parser=p))
