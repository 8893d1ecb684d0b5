"""Who walks into the robot: the social states of the people in the collisions the benchmark's
``collision_by_robot`` metric (``eval.metrics``) puts on them, per planner (seeds pooled) and cell.

``collision_by_robot`` is 0 when a person walked into a robot that (nearly) stood or backed off; the report's
"Collisions by who moved into whom" counts them. This adds, from each such episode's stored trajectory, the
social state of the person named in the outcome (``robot hit pedestrian <j>``) at the contact. Run from the
repository root:

    .venv/bin/python benchmarks/results/agents_v7/scripts/collisions.py runs/ablation-v7 [runs/targets ...]
"""

import re
import sys
from collections import Counter, defaultdict

from eval.ablation import agent_of
from eval.store import Store
from hybridnav.sim.pedestrians import SocialState

_PERSON = re.compile(r"robot hit pedestrian (\d+)")


def main(folders: list[str]) -> None:
    episodes: Counter = Counter()
    collisions: Counter = Counter()
    walked_in: dict[tuple[str, str], Counter] = defaultdict(Counter)
    for folder in folders:
        with Store.open(folder) as store:
            for row in store.rows():
                key = (agent_of(row["planner"]), row["cell"])
                episodes[key] += 1
                collisions[key] += row["outcome"] == "collision"
                hit = _PERSON.match(row["reason"] or "")
                if row["outcome"] == "collision" and row.get("collision_by_robot") == 0 and hit:
                    state = store.trajectory(row["key"])["ped_state"][-1, int(hit.group(1))]
                    walked_in[key][SocialState(int(state)).name.lower()] += 1
    print("| planner | cell | episodes | collisions | a person walked in | the walkers-in's states |")
    print("|---|---|---|---|---|---|")
    for key in sorted(episodes):
        n = sum(walked_in[key].values())
        share = f"{n} ({100 * n / collisions[key]:.0f} %)" if collisions[key] else "—"
        states = ", ".join(f"{s} {100 * k / n:.0f} %" for s, k in walked_in[key].most_common(3)) if n else "—"
        print(f"| {key[0]} | {key[1]} | {episodes[key]} | {collisions[key]} | {share} | {states} |")


if __name__ == "__main__":
    main(sys.argv[1:])
