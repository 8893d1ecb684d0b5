"""The MPC's tracker: the cost of one frame's update against the number of people it tracks.

Usage::

    python benchmarks/tracker_speed.py [--frames 200] [--json out.json]

For crowds of 10, 30, 60 and 100 people standing in view of a robot (detections with the tracker's default noise
and dropouts, one frame per 0.1 s), reports the median milliseconds of :meth:`baselines.tracking.Tracker.update`
with the tracks updated in chunks of :data:`~baselines.tracking.UPDATE_CHUNK` (the tracker's) and, as the
reference in the same process, in one block-diagonal call over all of them; and their ratio. The two give the same
tracks (``tests/baselines/test_tracking.py``).

Markdown goes to stdout; ``--json FILE`` writes every number.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from unittest import mock

import numpy as np

from baselines import tracking
from baselines.tracking import Tracker, TrackerConfig
from hybridnav.interface import Humans

CROWDS = (10, 30, 60, 100)
CONFIG = TrackerConfig(detection_range=30.0, fov_deg=360.0)  # everyone in view: the crowd is the tracks


def frames(n: int, count: int, rng: np.random.Generator) -> list:
    """``count`` frames of detections of ``n`` people walking slowly in a 16 m square ahead of the robot."""
    pos = rng.uniform([-8.0, -8.0], [8.0, 8.0], size=(n, 2))
    vel = rng.normal(0.0, 0.5, size=(n, 2))
    out = []
    for _ in range(count):
        pos = pos + 0.1 * vel
        humans = Humans(
            pos=pos.copy(),
            vel=vel.copy(),
            radius=np.full(n, 0.3),
            kind=np.zeros(n, dtype=np.int64),
            state=np.zeros(n, dtype=np.int64),
            safety_distance=np.full(n, 0.5),
            id=np.arange(n),
        )
        out.append(tracking.detect(humans, np.zeros(3), CONFIG, rng))
    return out


def update_ms(detections: list, config: TrackerConfig) -> float:
    """The median milliseconds of a tracker's update over ``detections``, one frame after another."""
    tracker = Tracker(config, 0.1)
    times = []
    for det in detections:
        t = time.perf_counter()
        tracker.update(det)
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times[5:])  # the first frames give birth to the tracks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames per crowd")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for n in CROWDS:
        detections = frames(n, args.frames, np.random.default_rng(n))
        chunked = update_ms(detections, CONFIG)
        with mock.patch.object(tracking, "UPDATE_CHUNK", 10**6):
            whole = update_ms(detections, CONFIG)
        rows.append({"people": n, "chunked_ms": chunked, "one_block_ms": whole, "ratio": chunked / whole})
    print(f"median ms per frame's update, chunks of {tracking.UPDATE_CHUNK} against one block-diagonal call\n")
    print("| people | chunks [ms] | one block [ms] | ratio |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['people']} | {r['chunked_ms']:.3f} | {r['one_block_ms']:.3f} | {r['ratio']:.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"chunk": tracking.UPDATE_CHUNK, "frames": args.frames, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
