"""The ``hybridnav`` command line: one subcommand per task.

``hybridnav render`` runs one episode with a planner (default: the built-in
reference planner) and writes a GIF, MP4 or PNG of it::

    hybridnav render --scenario crowd --seed 0 --steps 300 --out crowd.gif
    hybridnav render --scenario running --map station --png --out running.png

A subcommand is a function ``_add_<name>(subparsers)`` that adds its parser
and sets the default ``handler`` to a function ``(args) -> int`` (the exit
code), bound to its parser for error messages; :func:`main` parses and calls
it. To add one, write ``_add_<name>`` and list it in ``_SUBCOMMANDS``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

from tqdm import tqdm

from hybridnav import scenarios
from hybridnav.episode import Episode, run_episode
from hybridnav.planners import available_planners, make_planner
from hybridnav.sim import maps
from hybridnav.sim.awareness import CROWD_BEHAVIOURS
from hybridnav.tasks import TASKS

__all__ = ["build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]


# ------------------------------------------------------------------ argument types
def _int_at_least(low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid int value: {text!r}; allowed: an integer >= {low}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} is too small; allowed: an integer >= {low}")
        return value

    return parse


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}; allowed: a number > 0") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is invalid; allowed: a number > 0")
    return value


def _map_name(text: str) -> str:
    if text.endswith((".yaml", ".yml")):
        return text  # loaded (and its errors named) when the scenario is made
    try:
        maps.get(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


# ------------------------------------------------------------------ render
def _blame(message: str, args: argparse.Namespace) -> str:
    """Prefix an error of :func:`scenarios.make` with the option that caused it, where that is clear."""
    if "n_pedestrians" in message:
        return f"argument --pedestrians: {message}"
    if args.map is not None and (message.startswith(("map", args.map)) or str(args.map) in message):
        return f"argument --map: {message}"
    return message


def _render(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav render``: simulate, then draw; ``parser`` reports bad arguments."""
    from hybridnav.sim import render  # matplotlib only when rendering

    out = Path(args.out) if args.out is not None else Path(f"{args.scenario}.{'png' if args.png else 'gif'}")
    if args.png and out.suffix.lower() != ".png":
        parser.error(f"argument --out: with --png the output must end in .png, got {str(out)!r}")
    try:
        fmt = render.check_output(out)
    except (ValueError, RuntimeError) as e:
        parser.error(f"argument --out: {e}")
    params: dict[str, object] = {"task": args.task}
    if args.map is not None:
        params["map"] = args.map
    params["crowd_behaviour"] = args.crowd_behaviour
    if args.pedestrians is not None:
        params["n_pedestrians"] = args.pedestrians
    try:
        scenario = scenarios.make(args.scenario, seed=args.seed, **params)
    except (ValueError, FileNotFoundError) as e:
        parser.error(_blame(str(e), args))

    try:
        planner = make_planner(args.planner)
    except Exception as e:  # whatever a planner's constructor raises (a corrupt weights file, ...)
        parser.error(f"argument --planner: {e}" if isinstance(e, ValueError) else f"argument --planner: {e!r}")
    t0 = time.perf_counter()
    frames: list[render.Frame] = []

    def draw(episode: Episode) -> None:
        frames.append(
            render.Frame.from_world(episode.world, goal=scenario.goal, subgoal=episode.subgoal, vip=scenario.vip)
        )
        bar.update(len(frames) - 1 - bar.n)

    with tqdm(total=args.steps, desc="simulate", unit="step", leave=False) as bar:
        # run_episode guards the planner: an exception or a non-finite command ends the episode as "error".
        result = run_episode(scenario, planner, args.steps * scenario.params.world.dt, on_step=draw)
    outcome = f"{result.outcome} ({result.reason.splitlines()[0] if result.reason else ''})"
    if fmt == "png":
        render.save_png(scenario.map, frames[-1], out, trails=frames[-args.trail - 1 :] if args.trail else None)
    else:
        render.save_animation(
            scenario.map, frames, out, fps=args.fps, trail=args.trail, stride=args.stride, progress=True
        )
    print(
        f"{args.scenario} seed {args.seed} on {scenario.map.name!r}: {result.steps} steps ({result.time:.1f} s), "
        f"{outcome}; wrote {out} in {time.perf_counter() - t0:.1f} s"
    )
    if result.outcome == "error":
        print(f"error: planner {args.planner!r} failed: {result.reason.splitlines()[0]}", file=sys.stderr)
        return 1
    return 0


def _add_render(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render",
        help="run one episode with a planner and write a GIF/MP4/PNG",
        description="Run one episode with a planner and draw it. "
        "Stops at the step limit or when the episode ends (success, collision, VIP lost).",
    )
    p.add_argument("--scenario", choices=scenarios.SCENARIOS, default="crowd", help="scenario (default: crowd)")
    p.add_argument("--task", choices=TASKS, default="navigation", help="task (default: navigation)")
    p.add_argument("--planner", default="reference", help="planner name, see `hybridnav planners` (default: reference)")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="scenario seed, >= 0 (default: 0)")
    p.add_argument("--steps", type=_int_at_least(1), default=300, help="most steps of 0.1 s (default: 300)")
    p.add_argument(
        "--out", default=None, help="output file .gif, .mp4 or .png (default: <scenario>.gif, or .png with --png)"
    )
    p.add_argument(
        "--map",
        type=_map_name,
        default=None,
        help=f"map: {', '.join(sorted(maps.MAPS))}, 'open WxH', indoor (a generated floor, new for every seed), "
        "'indoor WxH' or a ROS map .yaml (default: the scenario's, open)",
    )
    p.add_argument(
        "--crowd-behaviour",
        choices=CROWD_BEHAVIOURS,
        default=scenarios.ScenarioParams.crowd_behaviour,
        help="how the crowd reacts to the robot: aware (by type and social state), attentive (everyone gives way) "
        "or oblivious (default: aware)",
    )
    p.add_argument(
        "--pedestrians", type=_int_at_least(0), default=None, help="crowd size (default: the scenario's, 20)"
    )
    p.add_argument("--png", action="store_true", help="write one PNG of the last step instead of an animation")
    p.add_argument("--fps", type=_positive_float, default=10.0, help="animation frames per second (default: 10)")
    p.add_argument("--stride", type=_int_at_least(1), default=1, help="draw every k-th step (default: 1)")
    p.add_argument("--trail", type=_int_at_least(0), default=30, help="trail length in steps (default: 30)")
    p.set_defaults(handler=partial(_render, parser=p))


# ------------------------------------------------------------------ train
def _train(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav train``: PPO with the curriculum; resumes a run in the same folder."""
    from hybridnav.agents.train import TrainConfig, train

    try:
        config = TrainConfig(
            agent=args.agent,
            steps=args.steps,
            seed=args.seed,
            n_envs=args.envs,
            workers=args.workers,
            network=args.network,
        )
    except ValueError as e:
        parser.error(str(e))
    out = Path(args.out) if args.out else Path("runs") / "train" / f"{args.agent}__seed{args.seed}"
    train(config, out, resume=not args.fresh)
    print(f"trained {args.agent} for {args.steps} steps; weights and logs in {out}")
    return 0


def _add_train(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("train", help="train a semantic DRL agent (PPO + curriculum)")
    p.add_argument("--agent", choices=("complete", "safe", "nosafe", "raw"), default="complete")
    p.add_argument("--steps", type=_int_at_least(1), default=1_500_000, help="environment steps (default: 1.5M)")
    p.add_argument("--seed", type=_int_at_least(0), default=0)
    p.add_argument("--envs", type=_int_at_least(1), default=16, help="sub-environments (default: 16)")
    p.add_argument("--workers", type=_int_at_least(1), default=1, help="env processes (default: 1)")
    p.add_argument("--network", choices=("sarl", "mlp"), default="sarl")
    p.add_argument("--out", default=None, help="run folder (default: runs/train/<agent>__seed<seed>)")
    p.add_argument("--fresh", action="store_true", help="start over instead of resuming a run in --out")
    p.set_defaults(handler=partial(_train, parser=p))


# ------------------------------------------------------------------ planners
def _planners(args: argparse.Namespace) -> int:
    for name in available_planners():
        print(name + ("<local>" if name.endswith("+") else ""))
    return 0


def _add_planners(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("planners", help="list the planners make_planner knows")
    p.set_defaults(handler=_planners)


# ------------------------------------------------------------------ benchmark
def _benchmark(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav benchmark``: run a protocol into a store, then export, plot and report from the store alone."""
    from eval import protocol as protocols
    from eval.runner import default_workers, run_protocol
    from eval.store import Store, StoreError

    try:
        protocol = protocols.load(args.protocol)
    except ValueError as e:
        parser.error(f"argument --protocol: {e}")
    planners = [p.strip() for p in args.planners.split(",") if p.strip()] if args.planners is not None else None
    if planners is not None and not planners:
        parser.error("argument --planners: empty; allowed: comma-separated planner names (see `hybridnav planners`)")
    if args.address is not None and args.backend != "ray":
        parser.error("argument --address: needs --backend ray")
    out = Path(args.out) if args.out else Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}_{protocol.name}"
    try:
        summary = run_protocol(
            protocol,
            out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            episodes=args.episodes,
            planners=planners,
            episode_wall_limit=args.episode_wall_limit,
            force=args.force,
            progress=not args.no_progress,
        )
    except ValueError as e:
        parser.error(f"argument --planners: {e}" if str(e).startswith("planner") else str(e))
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
            from eval.plots import make_figures
            from eval.report import write_report
        except ImportError as e:
            print(f"  figures and report: skipped ({e})")
            return 0
        figures = make_figures(rows, store.trajectory, meta, out / "figures")
        print(f"  figures:  {out / 'figures'} ({len(figures)} PNG)")
        print(f"  report:   {write_report(rows, meta, figures, out)}")
    return 0


def _add_benchmark(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "benchmark",
        help="run a benchmark protocol (planners × scenarios × tasks × seeds) and write its report",
        description="Run a benchmark protocol into a results store (a rerun into the same --out resumes it), "
        "then export episodes.csv/.parquet and write figures and report.md from the store.",
    )
    p.add_argument("--protocol", default="quick", help="quick, paper or a protocol .toml file (default: quick)")
    p.add_argument(
        "--planners",
        default=None,
        help="comma-separated planners to run (default: every planner of the protocol that can be made here)",
    )
    p.add_argument(
        "--episodes", type=_int_at_least(1), default=None, help="at most N episodes per cell (default: the protocol's)"
    )
    p.add_argument("--workers", type=_int_at_least(1), default=None, help="worker processes (default: CPU count)")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="local process pool or Ray")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--out", default=None, help="run folder (default: runs/<timestamp>_<protocol>)")
    p.add_argument(
        "--episode-wall-limit",
        type=_positive_float,
        default=None,
        help="wall-clock seconds after which an episode is stopped and recorded as error (default: 10 × timeout)",
    )
    p.add_argument("--force", action="store_true", help="discard a store of another protocol or code version in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=partial(_benchmark, parser=p))


# ------------------------------------------------------------------ entry point
_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_render,
    _add_train,
    _add_planners,
    _add_benchmark,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``hybridnav`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="hybridnav", description="Crowd navigation for mobile service robots.")
    subparsers = parser.add_subparsers(dest="command", title="commands", required=True)
    for add in _SUBCOMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``hybridnav`` command line with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
