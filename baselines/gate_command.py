"""``hybridnav train-gate`` and ``hybridnav ship-gate``: the gate's commands (``hybridnav.commands`` entry points).

The options of ``train-gate`` are :class:`~baselines.gate_config.GateConfig`'s fields; torch is imported only when
a command runs.
"""

from __future__ import annotations

import argparse
import dataclasses
from functools import partial
from pathlib import Path

from baselines.gate_config import GateConfig
from hybridnav.options import add_fields, add_parser, field_error, int_at_least, output_folder

__all__ = ["add_ship_gate", "add_train_gate"]


def _train_gate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    settings = {f.name: getattr(args, f.name) for f in dataclasses.fields(GateConfig)}
    try:
        config = GateConfig(**settings)
    except ValueError as e:
        parser.error(field_error(str(e), GateConfig))
    out = Path(args.out) if args.out else Path("runs") / "gate" / f"{Path(config.agent).name}__seed{config.seed}"
    from baselines.gate_training import train_gate

    try:
        train_gate(config, out, resume=not args.fresh, progress=not args.no_progress)
    except (ValueError, FileNotFoundError) as e:  # a resume with other settings, an unknown agent
        parser.error(field_error(str(e), GateConfig))
    print(f"trained the gate of {config.agent} for {config.decisions} decisions; its files are in {out}")
    return 0


def add_train_gate(subparsers: argparse._SubParsersAction) -> None:
    """Add ``hybridnav train-gate``."""
    p = add_parser(
        subparsers,
        "train-gate",
        help="train a gate that picks the agent or its partner (the MPC, the hybrid) to drive (PPO)",
        description="Train a gate (baselines.gate) with PPO in its agent's own training world "
        "(baselines.gate_training; the options are GateConfig's fields). A run resumes from its --out folder.",
    )
    add_fields(p, GateConfig, [f.name for f in dataclasses.fields(GateConfig)])
    p.add_argument("--out", default=None, help="run folder (default: runs/gate/<agent>__seed<seed>)")
    p.add_argument("--force", dest="fresh", action="store_true", help="start afresh in --out instead of resuming")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=partial(_train_gate, parser=p))


def _ship_gate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    missing = [r for r in args.runs if not Path(r, "final.json").is_file()]
    if missing:
        parser.error(
            f"runs={missing} hold no finished gate (final.json); allowed: `hybridnav train-gate` --out folders"
        )
    if args.gates_dir is not None:
        try:
            output_folder(args.gates_dir, make=False)
        except ValueError as e:
            parser.error(f"argument --gates-dir: {e}")
    from baselines.gate_training import ship_gate

    try:
        meta = ship_gate(list(args.runs), args.name, args.episodes, args.gates_dir, args.force)
    except ValueError as e:  # a bad name, runs of several agents, a median below its better part
        parser.error(str(e))
    for run, score in meta["seeds"].items():
        print(f"{run}: validates {score['success']:.3f}")
    for part, score in meta["parts_validation"].items():
        print(f"{part} alone validates {score['success']:.3f} on the same episodes")
    print(f"shipped {meta['shipped_from']} (the median) as {args.name}")
    return 0


def add_ship_gate(subparsers: argparse._SubParsersAction) -> None:
    """Add ``hybridnav ship-gate``."""
    from hybridnav.agents.config import VALIDATION_EPISODES  # no torch

    p = add_parser(
        subparsers,
        "ship-gate",
        help="install the median of a gate's trainings over seeds as a named gate",
        description="Validate each run's final gate on its agent's held-out conditions (kept in the run's "
        "validation.json) beside its two parts alone, and install the run whose score is the median as "
        "<name>.pt/.json (baselines.gate_training.ship_gate); a median below the better part is refused unless "
        "--force.",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="`hybridnav train-gate` run folders, one per seed")
    p.add_argument("--name", required=True, help="the gate's name, e.g. gate-complete@real")
    p.add_argument(
        "--episodes", type=int_at_least(1), default=VALIDATION_EPISODES, help="validation episodes per run and part"
    )
    p.add_argument("--gates-dir", type=Path, default=None, help="where to install (default: the shipped gates')")
    p.add_argument("--force", action="store_true", help="ship a median below the better part (refused without it)")
    p.set_defaults(handler=partial(_ship_gate, parser=p))
