"""The ``hybridnav`` command line: one subcommand per task.

``hybridnav render`` runs one episode with a planner (default: the built-in
reference planner) to its end and writes a GIF, MP4 or PNG of it, or draws an
episode stored by ``hybridnav benchmark``::

    hybridnav render --scenario crowd --seed 0 --out crowd.gif
    hybridnav render --scenario running --map station --png --out running.png
    hybridnav render --from runs/<run> --key "reference|crowd|0" --out episode.gif

A subcommand is a function ``_add_<name>(subparsers)`` that adds its parser
and sets the default ``handler`` to a function ``(args) -> int`` (the exit
code), bound to its parser for error messages; :func:`main` parses and calls
it. To add one, write ``_add_<name>`` and list it in ``_SUBCOMMANDS``; a
package above hybridnav contributes one through the ``hybridnav.commands``
entry-point group instead (``eval`` adds ``hybridnav benchmark`` so, and the
store ``render --from`` reads through ``hybridnav.stores``): hybridnav never
imports ``eval``.

Options that are a setting of a configuration dataclass (``TrainConfig``,
``ScenarioParams``) are built from its fields (:func:`add_fields`): the
field's default, its documentation, unit and allowed values as the help
text, its choices and the check of a value, all from the field's
declaration (:func:`hybridnav.settings.setting`). Every option's help ends
with its default, taken from the option itself (:class:`Formatter`), so a
default is written once.

Like ``python -m``, the command makes the current folder importable (after
the installed packages): a planner ``"my_planners:MyPlanner"`` defined in
``./my_planners.py`` is found, by the benchmark's worker processes too.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import signal
import sys
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from tqdm import tqdm

from hybridnav import scenarios
from hybridnav.episode import MAX_TIME, WALL_LIMIT_FACTOR, Episode, run_episode
from hybridnav.options import (
    Formatter,
    add_fields,
    add_parser,
    comma_names,
    field_error,
    int_at_least,
    option_type,
    output_file,
    output_folder,
    positive_float,
)
from hybridnav.planners import available_planners, make_planner
from hybridnav.settings import integer, number
from hybridnav.sim import catalog

__all__ = ["build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]


def _map_name(text: str) -> str:
    if text.endswith((".yaml", ".yml")):
        return text  # loaded (and its errors named) when the scenario is made
    try:
        catalog.get(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _not_found(option: str, paths: Any, allowed: str) -> str:
    """The one-line error of an input path (or a list of them) that does not exist: ``argument <option>:
    'x' not found; allowed: ...``."""
    return f"argument {option}: {paths if isinstance(paths, list) else str(paths)!r} not found; allowed: {allowed}"


def _output_file(path: str | Path) -> Path:
    """An output file's path (:func:`~hybridnav.options.output_file`), its folder made first with its parents
    (``--out runs/x.npz`` where ``runs/`` does not exist yet); ``ValueError`` naming the path where that fails."""
    output_folder(Path(path).parent)
    return output_file(path)


# ------------------------------------------------------------------ render
_SCENARIO_FIELDS = ("task", "map", "crowd_behaviour", "n_pedestrians", "fixed")
"""The ``ScenarioParams`` fields ``hybridnav render`` has options for."""
_SCENARIO_FLAGS = {"n_pedestrians": "--pedestrians"}
_EPISODE_OPTIONS = {"scenario": "--scenario", "seed": "--seed", "planner": "--planner", "steps": "--steps"}
MAX_STEPS = 36_000
"""The most steps ``hybridnav render --steps`` runs: an hour of simulated time, a protocol's longest timeout."""
MAX_GIF_FRAMES = 120
"""``hybridnav render`` draws every k-th step so that an animation has at most this many frames, unless
``--stride`` is given: 1-2 MB of GIF (10-15 kB a frame without ``--lidar``, at the default size) whatever
the episode's length (a 60 s episode is 600 steps: every 6th is drawn)."""


def _blame(message: str, args: argparse.Namespace) -> str:
    """Prefix an error of :func:`scenarios.make` with the option that caused it, where that is clear."""
    if "n_pedestrians" in message:
        return f"argument --pedestrians: {message}"
    if message.startswith(("map", args.map)) or str(args.map) in message:
        return f"argument --map: {message}"
    return message


_Drawable = tuple[Any, list, str, str, str]  # map, frames, title, one-line summary, the planner's error or ""


def _run_for_render(args: argparse.Namespace, parser: argparse.ArgumentParser) -> _Drawable:
    """Run the episode ``args`` describe: its map, frames, title, a one-line summary, the planner's error."""
    from hybridnav.sim import render

    params = {name: getattr(args, name) for name in _SCENARIO_FIELDS}
    try:
        scenario = scenarios.make(args.scenario, seed=args.seed, **params)
    except (ValueError, FileNotFoundError) as e:
        parser.error(_blame(str(e), args))
    dt = scenario.params.world.dt
    max_time = MAX_TIME if args.steps is None else args.steps * dt
    limit = args.wall_limit if args.wall_limit is not None else WALL_LIMIT_FACTOR * max_time
    frames: list[render.Frame] = []
    with _wall_clock(limit):
        try:
            planner = make_planner(args.planner)
        except WallClockLimit:
            parser.error(f"argument --planner: its constructor ran longer than the wall-clock limit of {limit:g} s")
        except (Exception, SystemExit) as e:  # whatever a planner's constructor raises (a corrupt weights file, ...)
            parser.error(f"argument --planner: {e}" if isinstance(e, ValueError) else f"argument --planner: {e!r}")
        try:
            result = _simulate(scenario, planner, max_time, frames, args.lidar)
        except WallClockLimit as stop:
            return _stopped(args, scenario, frames, str(stop))

    reason = result.reason.splitlines()[0] if result.reason else ""
    title = f"{args.planner}, {args.task}: {result.outcome} at {result.time:.1f} s"
    summary = (
        f"{args.scenario} seed {args.seed} on {scenario.map.name!r}: {result.steps} steps ({result.time:.1f} s), "
        f"{result.outcome} ({reason})"
    )
    return scenario.map, frames, title, summary, reason if result.outcome == "error" else ""


class WallClockLimit(BaseException):
    """``hybridnav render``'s wall-clock limit was reached (raised in the main thread by ``SIGALRM``; not an
    ``Exception``, so that a planner that catches every ``Exception`` does not swallow it)."""


@contextlib.contextmanager
def _wall_clock(seconds: float) -> Iterator[None]:
    """Raise :class:`WallClockLimit` in the main thread once ``seconds`` of wall-clock time have passed."""

    def expire(signum: int, frame: Any) -> None:
        raise WallClockLimit(
            f"wall-clock limit: the episode ran longer than {seconds:g} s of wall-clock time and was stopped"
        )

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _simulate(scenario: scenarios.Scenario, planner: Any, max_time: float, frames: list, lidar: bool) -> Any:
    """Run the episode, appending a frame of every step to ``frames``; its result."""
    from hybridnav.sim import render

    def draw(episode: Episode) -> None:
        frames.append(
            render.Frame.from_world(
                episode.world, goal=scenario.goal, subgoal=episode.subgoal, vip=scenario.vip, with_scan=lidar
            )
        )
        bar.update(len(frames) - 1 - bar.n)

    dt = scenario.params.world.dt
    with tqdm(total=round(max_time / dt), desc="simulate", unit="step", leave=False) as bar:
        # run_episode guards the planner: an exception or a non-finite command ends the episode as "error".
        return run_episode(scenario, planner, max_time, on_step=draw)


def _stopped(args: argparse.Namespace, scenario: scenarios.Scenario, frames: list, reason: str) -> _Drawable:
    """What is drawn of an episode the wall-clock limit stopped: the frames so far, as an ``error``."""
    t = frames[-1].time if frames else 0.0
    title = f"{args.planner}, {args.task}: error at {t:.1f} s"
    summary = f"{args.scenario} seed {args.seed} on {scenario.map.name!r}: {len(frames) - 1} steps, error ({reason})"
    return scenario.map, frames, title, summary, reason


def _stored_for_render(args: argparse.Namespace, parser: argparse.ArgumentParser) -> _Drawable:
    """The episode ``--key`` of the store in ``--from``: its map, frames, title and a summary (no error now)."""
    from hybridnav.sim import render

    options = _EPISODE_OPTIONS | {"lidar": "--lidar"}
    given = [flag for dest, flag in options.items() if getattr(args, dest) != parser.get_default(dest)]
    given += [
        _SCENARIO_FLAGS.get(n, "--" + n.replace("_", "-"))
        for n in _SCENARIO_FIELDS
        if getattr(args, n) != parser.get_default(n)
    ]
    if given:
        parser.error(f"argument --from: {', '.join(given)} cannot be combined with it (the stored episode has its own)")
    if args.key is None:
        parser.error("argument --from: needs --key <episode key> (the `key` column of the run's episodes.csv)")
    if not Path(args.source).exists():
        parser.error(_not_found("--from", args.source, "a `hybridnav benchmark` run folder (its --out)"))
    readers = list(entry_points(group=STORES_GROUP))
    if not readers:
        parser.error("argument --from: no results store is installed here (pip install 'hybridnav[eval]')")
    try:
        row, trajectory = readers[0].load()(args.source, args.key)
    except KeyError as e:
        parser.error(f"argument --key: {e.args[0]}")
    except (OSError, ValueError, RuntimeError) as e:
        parser.error(f"argument --from: {e}")
    the_map = _stored_map(row, parser)
    radius = scenarios.ScenarioParams().world.robot.radius
    try:
        frames = render.frames_from_trajectory(trajectory, radius)
        if not frames:
            raise ValueError("it has no steps")
    except (KeyError, IndexError, TypeError, ValueError) as e:
        why = f"{type(e).__name__}: {e}"
        parser.error(f"argument --from: the stored trajectory of {args.key!r} cannot be drawn ({why})")
    title = f"{row['planner']}, {row['task']}: {row['outcome']} at {frames[-1].time:.1f} s"
    summary = f"{args.key} from {args.source}: {len(frames) - 1} steps ({frames[-1].time:.1f} s), {row['outcome']}"
    return the_map, frames, title, summary, ""


def _stored_map(row: dict, parser: argparse.ArgumentParser) -> Any:
    """The map a stored episode ran on, made again; a ROS map whose files were moved or rewritten since (its
    digest, ``row["map_sha256"]``, differs) is refused rather than drawn in the episode's place."""
    from hybridnav.sim.rosmap import map_digest

    try:
        if row.get("map_sha256") and map_digest(row["map"]) != row["map_sha256"]:
            parser.error(
                f"argument --from: the map {row['map']!r} of the stored episode has changed since it ran (its files' "
                "digest differs from the one stored); restore the map files it ran on"
            )
        return scenarios.scenario_map(row["map"], int(row["seed"]))
    except (OSError, ValueError) as e:
        parser.error(f"argument --from: the map {row['map']!r} of the stored episode cannot be made: {e}")


def _render(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav render``: simulate (or read a stored episode), then draw; ``parser`` reports bad arguments."""
    from hybridnav.sim import render  # matplotlib only when rendering

    default_name = Path(args.key.replace("|", "_")).name if args.source and args.key else args.scenario
    out = Path(args.out) if args.out is not None else Path(f"{default_name}.{'png' if args.png else 'gif'}")
    if args.png and out.suffix.lower() != ".png":
        parser.error(f"argument --out: with --png the output must end in .png, got {str(out)!r}")
    try:
        fmt = render.check_output(out)
        _output_file(out)
    except (ValueError, RuntimeError) as e:
        parser.error(f"argument --out: {e}")
    t0 = time.perf_counter()
    if args.source is not None:
        the_map, frames, title, summary, failure = _stored_for_render(args, parser)
    else:
        if args.key is not None:
            parser.error("argument --key: needs --from <run folder>")
        the_map, frames, title, summary, failure = _run_for_render(args, parser)
    if not frames:  # stopped before its first step was drawn
        print(f"error: planner {args.planner!r} failed: {failure}; nothing to draw", file=sys.stderr)
        return 1
    if fmt == "png":
        trails = frames[-args.trail - 1 :] if args.trail else None
        render.save_png(the_map, frames[-1], out, trails=trails, title=title)
    else:
        stride = args.stride or max(1, math.ceil(len(frames) / MAX_GIF_FRAMES))
        render.save_animation(
            the_map, frames, out, fps=args.fps, trail=args.trail, stride=stride, progress=True, title=title
        )
    print(f"{summary}; wrote {out} in {time.perf_counter() - t0:.1f} s")
    if failure:
        print(f"error: planner {args.planner!r} failed: {failure}", file=sys.stderr)
        return 1
    return 0


def _add_render(subparsers: argparse._SubParsersAction) -> None:
    p = add_parser(
        subparsers,
        "render",
        help="run one episode with a planner (or read a stored one) and write a GIF/MP4/PNG",
        description="Run one episode with a planner to its end (success, collision, VIP lost, or the time limit) "
        "and draw it, the planner, task, time and outcome in every frame's title; or draw an episode stored by "
        "`hybridnav benchmark` (--from, --key).",
    )
    p.add_argument("--scenario", choices=scenarios.SCENARIOS, default="crowd", help="scenario")
    add_fields(
        p,
        scenarios.ScenarioParams,
        _SCENARIO_FIELDS,
        flags=_SCENARIO_FLAGS,
        types={"map": _map_name},
    )
    p.add_argument("--planner", default="reference", help="planner name, see `hybridnav planners`")
    p.add_argument("--seed", type=int_at_least(0), default=0, help="scenario seed, >= 0")
    p.add_argument(
        "--steps",
        type=option_type(int, integer(ge=1, le=MAX_STEPS)),
        default=None,
        help=f"stop after this many steps of 0.1 s (default: run to the episode's end, at most {MAX_TIME:g} s)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output file .gif, .mp4 or .png, its folder made if missing (default: <scenario>.gif, or .png with --png)",
    )
    p.add_argument("--png", action="store_true", help="write one PNG of the last step instead of an animation")
    p.add_argument(
        "--wall-limit",
        type=positive_float,
        default=None,
        help="wall-clock seconds after which the episode (its planner's construction too) is stopped and drawn "
        f"as an error, as in the benchmark (default: {WALL_LIMIT_FACTOR:g} × the episode's time limit)",
    )
    p.add_argument(
        "--lidar",
        action="store_true",
        help="draw the lidar's beams (left out by default: they are half of a GIF's bytes; a stored episode has none)",
    )
    p.add_argument("--fps", type=positive_float, default=10.0, help="animation frames per second")
    p.add_argument(
        "--stride",
        type=int_at_least(1),
        default=None,
        help=f"draw every k-th step (default: the smallest k that draws at most {MAX_GIF_FRAMES} frames)",
    )
    p.add_argument("--trail", type=int_at_least(0), default=30, help="trail length in steps")
    p.add_argument(
        "--from",
        dest="source",
        default=None,
        metavar="RUN",
        help="draw a stored episode of this `hybridnav benchmark` run folder instead of running one (with --key)",
    )
    p.add_argument("--key", default=None, help="the stored episode: its key '<planner>|<cell>|<episode>'")
    p.set_defaults(handler=partial(_render, parser=p))


# ------------------------------------------------------------------ train
def _train(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav train``: PPO with the curriculum; resumes a run in the same folder."""
    from hybridnav.agents.config import TrainConfig
    from hybridnav.agents.train import train

    settings = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig) if hasattr(args, f.name)}
    settings["reward"] = {**TrainConfig().reward, **args.reward}
    try:
        config = TrainConfig(**settings)
    except ValueError as e:
        parser.error(field_error(str(e), TrainConfig))
    if config.demonstrations and not Path(config.demonstrations).exists():
        parser.error(_not_found("--demonstrations", config.demonstrations, "a file written by `hybridnav demonstrate`"))
    out = Path(args.out) if args.out else Path("runs") / "train" / f"{config.agent}__seed{config.seed}"
    try:
        train(config, out, resume=not args.fresh, progress=not args.no_progress)
    except ValueError as e:  # a resume with other settings, a damaged checkpoint, a folder that cannot be written
        parser.error(field_error(str(e), TrainConfig))
    print(f"trained {config.agent} for {config.steps} steps; weights and logs in {out}")
    return 0


def _reward_table(text: str) -> dict[str, Any]:
    """``hybridnav train --reward``: a TOML inline table of :class:`~hybridnav.agents.reward.RewardConfig`
    settings, each checked as ``RewardConfig`` checks it (with the training's other overrides)."""
    from hybridnav.agents.config import TrainConfig
    from hybridnav.agents.reward import RewardConfig

    example = "allowed: a TOML inline table of RewardConfig settings, e.g. '{ lost = -4.0 }'"
    try:
        table = tomllib.loads(f"reward = {text}")["reward"]
    except tomllib.TOMLDecodeError as e:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid ({e}); {example}") from None
    if not isinstance(table, dict):
        raise argparse.ArgumentTypeError(f"{text!r} is invalid; {example}")
    names = [f.name for f in dataclasses.fields(RewardConfig)]
    unknown = [key for key in table if key not in names]
    if unknown:
        raise argparse.ArgumentTypeError(f"RewardConfig has no setting {unknown[0]!r}; allowed: {names}")
    try:
        RewardConfig(**{**TrainConfig().reward, **table})
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return table


def _add_train(subparsers: argparse._SubParsersAction) -> None:
    from hybridnav.agents.config import TrainConfig  # no torch: that is imported when training

    p = add_parser(
        subparsers,
        "train",
        help="train a semantic DRL agent (PPO + curriculum)",
        description="Train a semantic DRL agent with PPO and the pedestrian curriculum "
        "(hybridnav.agents.train; the options are TrainConfig's fields). A run resumes from its --out folder.",
    )
    plain = [f.name for f in dataclasses.fields(TrainConfig) if f.name != "reward"]
    add_fields(p, TrainConfig, plain)
    p.add_argument(
        "--reward",
        type=_reward_table,
        default={},
        metavar="TABLE",
        help="RewardConfig settings on top of TrainConfig.reward's, a TOML inline table such as "
        "'{ lost = -4.0, progress_still = -0.06 }' (hybridnav.agents.reward; docs/settings.md lists them)",
    )
    p.add_argument("--out", default=None, help="run folder (default: runs/train/<agent>__seed<seed>)")
    p.add_argument(
        "--force",
        "--fresh",
        dest="fresh",
        action="store_true",
        help="start afresh in --out (removing the run there) instead of resuming it; a resume keeps the run's "
        "settings, and refuses others but --steps and --workers",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=partial(_train, parser=p))


def _demonstrate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav demonstrate``: a teacher planner's steps on the curriculum's last stage, for behaviour cloning."""
    try:
        _output_file(args.out)
    except ValueError as e:
        parser.error(f"argument --out: {e}")
    try:
        make_planner(args.teacher)
    except Exception as e:  # whatever a planner's constructor raises (a corrupt weights file, ...)
        parser.error(f"--teacher={args.teacher!r} is invalid: {e if isinstance(e, ValueError) else repr(e)}")
    from hybridnav.agents.imitation import demonstrate
    from hybridnav.agents.train import WORLDS

    world = WORLDS[args.world]
    final = world.stages[-1]
    maps = args.maps or final.maps
    for name in maps:
        try:
            scenarios.scenario_map(name, 0)  # as CrowdEnv checks its maps: the map's own message
        except ValueError as e:
            parser.error(f"--maps={','.join(args.maps)!r} is invalid: {e}")
    started = time.time()
    demonstrations = demonstrate(
        args.episodes,
        final.scenarios,
        maps,
        teacher=args.teacher,
        noise=args.noise,
        workers=args.workers,
        progress=not args.no_progress,
        params=world.params,
    )
    demonstrations.save(args.out)
    outcomes = Counter(demonstrations.outcomes)
    print(
        f"{len(demonstrations.actions)} steps of {args.teacher} in {args.episodes} episodes "
        f"({outcomes['success']} successes) in {time.time() - started:.0f} s, written to {args.out}"
    )
    if demonstrations.failures:
        print(
            f"error: teacher {args.teacher!r} failed in {len(demonstrations.failures)} of {args.episodes} episodes "
            f"(outcome error), the first: {demonstrations.failures[0]}",
            file=sys.stderr,
        )
        return 1
    return 0


def _add_demonstrate(subparsers: argparse._SubParsersAction) -> None:
    from hybridnav.agents.config import DEMONSTRATION_NOISE, DEMONSTRATION_TEACHER, TRAINING_WORLDS  # no torch

    p = add_parser(
        subparsers,
        "demonstrate",
        help="record a teacher planner's steps for the agents' behaviour cloning",
        description="Run a teacher planner on episodes of the curriculum's last stage and record the agents' "
        "observation and the discrete action nearest to its command at every step (hybridnav.agents.imitation); "
        "`hybridnav train --demonstrations FILE` clones the policy from them before PPO.",
    )
    p.add_argument("--episodes", type=int_at_least(1), default=252, help="episodes to record")
    p.add_argument(
        "--teacher", default=DEMONSTRATION_TEACHER, help="the planner to imitate (a `hybridnav planners` name)"
    )
    p.add_argument(
        "--noise",
        type=option_type(float, number(ge=0, le=1)),
        default=DEMONSTRATION_NOISE,
        help="share of steps that execute a random action (labels: the teacher's)",
    )
    p.add_argument(
        "--maps",
        type=comma_names,
        default=(),
        metavar="A,B,...",
        help="maps the episodes rotate over (default: the last stage's; a recorded scenario's map is its scene)",
    )
    p.add_argument(
        "--world",
        choices=TRAINING_WORLDS,
        default="paper",
        help="the training world whose last curriculum stage the episodes are of, with its robot and crowd "
        "(`hybridnav train --world`)",
    )
    p.add_argument(
        "--workers", type=option_type(int, integer(ge=1, le=1024)), default=1, help="processes to run the episodes on"
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the demonstrations file to write (.npz), checked first; its folder is made",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=partial(_demonstrate, parser=p))


def _ship(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``hybridnav ship``: the median of an agent's trainings over seeds into the weights folder."""
    from hybridnav.agents.train import check_agent_name, ship

    missing = [r for r in args.runs if not Path(r).exists()]
    if missing:
        parser.error(_not_found("RUN", missing, "`hybridnav train` --out folders"))
    missing = [r for r in args.runs if not Path(r, "final.json").is_file()]
    if missing:
        parser.error(f"runs={missing} hold no finished training (final.json); allowed: `hybridnav train` --out folders")
    try:
        check_agent_name(args.name)
    except ValueError as e:
        parser.error(f"argument --name: {e}")
    if args.weights_dir is not None:
        try:
            output_folder(args.weights_dir, make=False)
        except ValueError as e:
            parser.error(f"argument --weights-dir: {e}")
    try:
        meta = ship(list(args.runs), args.name, episodes=args.episodes, weights_dir=args.weights_dir, force=args.force)
    except ValueError as e:  # a damaged run file, runs of one folder name or of several variants, a weak median
        parser.error(str(e))
    for run, score in meta["seeds"].items():
        print(f"{run}: {score['shipped_candidate']} validates {score['success']:.3f}")
    print(f"the reference planner validates {meta['reference_validation']['success']:.3f} on the same episodes")
    target = args.weights_dir or "the package's weights folder"
    print(f"shipped {meta['shipped_from']} (the median) as {args.name} into {target}")
    if "shipped_despite" in meta:
        print(f"warning: shipped with --force although it {meta['shipped_despite']}", file=sys.stderr)
    return 0


def _add_ship(subparsers: argparse._SubParsersAction) -> None:
    from hybridnav.agents.config import VALIDATION_EPISODES  # no torch

    p = add_parser(
        subparsers,
        "ship",
        help="install the median of an agent's trainings over seeds as a named agent",
        description="Validate each run's best and final weights on fresh episodes (kept in the run's "
        "validation.json), take each run's better one, and install the run whose score is the median of the "
        "runs' as <name>.pt/.json (hybridnav.agents.train.ship); a median at zero or below the reference "
        "planner on the same episodes is refused unless --force.",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="`hybridnav train` run folders of one agent, one per seed")
    p.add_argument("--name", required=True, help="the agent's name, e.g. sdrl-complete")
    p.add_argument(
        "--episodes", type=int_at_least(1), default=VALIDATION_EPISODES, help="validation episodes per candidate"
    )
    p.add_argument(
        "--weights-dir", type=Path, default=None, help="where to install (default: the package's shipped weights)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="ship a median that validates at zero or below the reference planner on the same episodes "
        "(refused without it)",
    )
    p.set_defaults(handler=partial(_ship, parser=p))


# ------------------------------------------------------------------ planners
def _planners(args: argparse.Namespace) -> int:
    for name in available_planners():
        print(name + ("<local>" if name.endswith("+") else ""))
    return 0


def _add_planners(subparsers: argparse._SubParsersAction) -> None:
    p = add_parser(subparsers, "planners", help="list the planners make_planner knows")
    p.set_defaults(handler=_planners)


# ------------------------------------------------------------------ entry point
_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_render,
    _add_train,
    _add_demonstrate,
    _add_ship,
    _add_planners,
)
COMMANDS_GROUP = "hybridnav.commands"
"""Entry-point group of subcommands other packages contribute (``eval``: ``benchmark``), each ``add(subparsers)``."""
STORES_GROUP = "hybridnav.stores"
"""Entry-point group of the readers ``render --from`` uses: ``read(source, key) -> (row, trajectory)``
(``eval``: :func:`eval.store.read_episode`); raises ``KeyError`` for the key, ``OSError``, ``ValueError`` or
``RuntimeError`` for the source."""


def build_parser() -> argparse.ArgumentParser:
    """The ``hybridnav`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="hybridnav", description="Crowd navigation for mobile service robots.", formatter_class=Formatter
    )
    subparsers = parser.add_subparsers(dest="command", title="commands", required=True)
    contributed = sorted(entry_points(group=COMMANDS_GROUP), key=lambda ep: ep.name)
    for add in (*_SUBCOMMANDS, *(ep.load() for ep in contributed)):
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``hybridnav`` command line with ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    The current folder is appended to ``sys.path`` (see the module docstring).
    """
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
