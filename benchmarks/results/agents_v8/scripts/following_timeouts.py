"""How following episodes time out: at the task's 4 m boundary, or elsewhere.

    python benchmarks/results/agents_v8/scripts/following_timeouts.py RUN [RUN ...]

For each planner of each benchmark store ``RUN`` (``hybridnav benchmark --out RUN``), its following episodes'
outcomes and, of its timeouts, how many spent the episode at the boundary: the robot's mean distance to the
VIP within ``BAND`` of the task's ``start_distance`` (4 m) and its standard deviation below ``STEADY`` — a robot
that stands just outside the distance at which the VIP walks on, beside a VIP that waits for it to come within
it (``TaskConfig.vip_waits``); and of its collisions, how many came with the robot (nearly) standing (below
``STANDING``).
"""

from __future__ import annotations

import sys
from collections import Counter, defaultdict

from eval.store import Store
from hybridnav.tasks import TaskConfig

BAND = 0.15  # [m]
STEADY = 0.5  # [m]
STANDING = 0.05  # [m/s]


def main() -> None:
    start = TaskConfig().start_distance
    print("| run | planner | episodes | success | collision | of them standing | timeout | of them at the boundary |")
    print("|---|---|---|---|---|---|---|---|")
    for run in sys.argv[1:]:
        with Store.open(run) as store:
            rows = [r for r in store.rows() if r["task"] == "following"]
        by_planner = defaultdict(list)
        for r in rows:
            by_planner[r["planner"]].append(r)
        for planner, episodes in sorted(by_planner.items()):
            outcomes = Counter(r["outcome"] for r in episodes)
            boundary = sum(
                r["outcome"] == "timeout"
                and abs(r["vip_distance_mean"] - start) < BAND
                and r["vip_distance_std"] < STEADY
                for r in episodes
            )
            standing = sum(r["outcome"] == "collision" and r["collision_robot_speed"] < STANDING for r in episodes)
            print(
                f"| {run} | {planner} | {len(episodes)} | {outcomes['success']} | {outcomes['collision']} | "
                f"{standing} | {outcomes['timeout']} | {boundary} |"
            )


if __name__ == "__main__":
    main()
