"""The ``hybridnav`` command line: one subcommand per task.

``hybridnav render`` runs a scenario with a simple built-in controller and
writes a GIF, MP4 or PNG of it::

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

import numpy as np
from tqdm import tqdm

from hybridnav import scenarios
from hybridnav.sim import maps
from hybridnav.sim.robot import wrap_angle
from hybridnav.sim.world import World

__all__ = ["build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]

GOAL_TOLERANCE = 0.3  # [m] the robot has arrived within this distance of the goal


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
    if text in maps.MAPS or text.endswith((".yaml", ".yml")):
        return text
    raise argparse.ArgumentTypeError(
        f"unknown map {text!r}; allowed: {', '.join(sorted(maps.MAPS))} or a path to a ROS map .yaml file"
    )


# ------------------------------------------------------------------ render
def _go_to_goal(world: World, goal: np.ndarray) -> tuple[float, float]:
    """A reactive placeholder controller: turn towards the goal and drive, turn away from what is close ahead.

    Drives at full speed when facing the goal within 20°, slower the more it
    must turn; when the lidar's closest return within ±30° of the heading
    is nearer than 0.8 m it slows down (stops at 0.45 m) and turns towards
    the freer side. Returns ``(v, w)`` [m/s, rad/s].
    """
    r, cfg = world.robot, world.config.robot
    heading_error = float(wrap_angle(math.atan2(goal[1] - r.y, goal[0] - r.x) - r.theta))
    w = float(np.clip(2.0 * heading_error, -cfg.w_max, cfg.w_max))
    v = cfg.v_max if abs(heading_error) < math.radians(20) else cfg.v_max * max(0.0, math.cos(heading_error)) * 0.5
    ranges = world.scan()
    angles = wrap_angle(world.config.lidar.angles)
    front = np.abs(angles) <= math.radians(30)
    nearest = float(ranges[front].min()) if front.any() else math.inf
    if nearest < 0.8:
        v *= min(1.0, max(0.0, (nearest - 0.45) / (0.8 - 0.45)))
        left = ranges[(angles > math.radians(30)) & (angles <= math.radians(100))]
        right = ranges[(angles < -math.radians(30)) & (angles >= -math.radians(100))]
        freer_left = (left.mean() if len(left) else 0.0) >= (right.mean() if len(right) else 0.0)
        w = 0.6 * cfg.w_max * (1.0 if freer_left else -1.0)
    return v, w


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
    params: dict[str, object] = {}
    if args.map is not None:
        params["map"] = args.map
    if args.pedestrians is not None:
        params["n_pedestrians"] = args.pedestrians
    try:
        scenario = scenarios.make(args.scenario, seed=args.seed, **params)
    except (ValueError, FileNotFoundError) as e:
        parser.error(_blame(str(e), args))

    t0 = time.perf_counter()
    world = scenario.build_world()
    goal = scenario.goal
    frames = [render.Frame.from_world(world, goal=goal)]
    outcome = "timeout"
    for _ in tqdm(range(args.steps), desc="simulate", unit="step", leave=False):
        collision = world.step(*_go_to_goal(world, goal))
        frames.append(render.Frame.from_world(world, goal=goal))
        if collision is not None:
            outcome = f"collision with {collision.kind} {collision.index}"
            break
        if math.dist(world.robot.position, goal) < GOAL_TOLERANCE:
            outcome = "goal reached"
            break
    if fmt == "png":
        render.save_png(scenario.map, frames[-1], out, trails=frames[-args.trail - 1 :] if args.trail else None)
    else:
        render.save_animation(
            scenario.map, frames, out, fps=args.fps, trail=args.trail, stride=args.stride, progress=True
        )
    print(
        f"{args.scenario} seed {args.seed} on {scenario.map.name!r}: {world.steps} steps ({world.time:.1f} s), "
        f"{outcome}; wrote {out} in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def _add_render(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render",
        help="run a scenario with a simple controller and write a GIF/MP4/PNG",
        description="Run a scenario with a built-in go-to-goal controller and draw it. "
        "Stops at the step limit, on a collision, or within 0.3 m of the goal.",
    )
    p.add_argument("--scenario", choices=scenarios.SCENARIOS, default="crowd", help="scenario (default: crowd)")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="scenario seed, >= 0 (default: 0)")
    p.add_argument("--steps", type=_int_at_least(1), default=300, help="most steps of 0.1 s (default: 300)")
    p.add_argument(
        "--out", default=None, help="output file .gif, .mp4 or .png (default: <scenario>.gif, or .png with --png)"
    )
    p.add_argument(
        "--map",
        type=_map_name,
        default=None,
        help=f"map: {', '.join(sorted(maps.MAPS))} or a ROS map .yaml (default: the scenario's, open)",
    )
    p.add_argument(
        "--pedestrians", type=_int_at_least(0), default=None, help="crowd size (default: the scenario's, 20)"
    )
    p.add_argument("--png", action="store_true", help="write one PNG of the last step instead of an animation")
    p.add_argument("--fps", type=_positive_float, default=10.0, help="animation frames per second (default: 10)")
    p.add_argument("--stride", type=_int_at_least(1), default=1, help="draw every k-th step (default: 1)")
    p.add_argument("--trail", type=_int_at_least(0), default=30, help="trail length in steps (default: 30)")
    p.set_defaults(handler=partial(_render, parser=p))


# ------------------------------------------------------------------ entry point
_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (_add_render,)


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
