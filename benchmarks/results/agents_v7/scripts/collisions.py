"""Who closed the gap: the anatomy of every collision with a person in a benchmark store, per planner and cell.

For each episode that ended in a collision with a pedestrian, from its stored trajectory (positions every
0.1 s step): the robot's and the person's velocity over the last step before contact, and along the line from
the robot to the person the closing speed each contributed. A collision is *passive* when the robot moved
less than 0.05 m/s toward the person (it stood, turned on the spot or drove away: the person walked into it),
which no planner of a forward-only robot at 0.22 m/s can always escape. Run from the repository root:

    .venv/bin/python benchmarks/results/agents_v7/scripts/collisions.py runs/ablation-v7 [runs/targets ...]
"""

import re
import sys
from collections import defaultdict

import numpy as np

from eval.ablation import agent_of
from eval.store import Store

PASSIVE = 0.05  # [m/s] the robot's closing speed below which the person walked into it
_PERSON = re.compile(r"robot hit pedestrian (\d+)")


def anatomy(trajectory: dict, person: int) -> tuple[float, float]:
    """The robot's and the person's closing speed [m/s] over the last step before the contact."""
    t, robot, peds = trajectory["t"], trajectory["robot"][:, :2], trajectory["peds"][:, person]
    dt = float(t[-1] - t[-2])
    gap = peds[-1] - robot[-1]
    n = gap / max(float(np.linalg.norm(gap)), 1e-9)  # from the robot to the person
    robot_v, person_v = (robot[-1] - robot[-2]) / dt, (peds[-1] - peds[-2]) / dt
    return float(robot_v @ n), float(-(person_v @ n))


def main(folders: list[str]) -> None:
    table: dict[tuple[str, str], list] = defaultdict(list)
    for folder in folders:
        with Store.open(folder) as store:
            for row in store.rows():
                key = (agent_of(row["planner"]), row["cell"])
                table[key].append(None)  # the episode count
                hit = _PERSON.match(row["reason"] or "") if row["outcome"] == "collision" else None
                if hit and row["steps"] and row["steps"] > 1:
                    table[key][-1] = anatomy(store.trajectory(row["key"]), int(hit.group(1)))
    print(
        "| planner | cell | episodes | collisions with people | passive (robot < 0.05 m/s toward) "
        "| robot / person closing speed, median [m/s] |"
    )
    print("|---|---|---|---|---|---|")
    for (planner, cell), items in sorted(table.items()):
        hits = [x for x in items if x is not None]
        passive = sum(r < PASSIVE for r, _ in hits)
        speeds = f"{np.median([r for r, _ in hits]):.2f} / {np.median([p for _, p in hits]):.2f}" if hits else "—"
        share = f"{passive} ({100 * passive / len(hits):.0f} %)" if hits else "—"
        print(f"| {planner} | {cell} | {len(items)} | {len(hits)} | {share} | {speeds} |")


if __name__ == "__main__":
    main(sys.argv[1:])
