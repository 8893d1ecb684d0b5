"""The ``attentive`` crowd preset replays the crowd model of before robot awareness, bit for bit.

``tests/data/attentive_golden.npz`` holds trajectories recorded with the
model as it was at commit aae94a0 (every pedestrian reacts to the robot within
3 m): the reference planner on open-room scenarios of every kind and task.
Regenerate it (only after an intended change of the ``attentive`` model) with
``HYBRIDNAV_REGEN_GOLDEN=1 python -m pytest tests/test_attentive_golden.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from hybridnav import scenarios
from hybridnav.episode import run_episode
from hybridnav.planners import ReferencePlanner

GOLDEN = Path(__file__).parent / "data" / "attentive_golden.npz"
CASES = [
    ("random", "navigation", 3),
    ("crowd", "navigation", 5),
    ("running", "navigation", 7),
    ("crowd", "guiding", 11),
    ("crowd", "following", 13),
    ("random", "navigation", 17),
]
STEPS = 300
STRIDE = 10  # pedestrians are kept every 10th step (keeps the file small)


def _record(scenario: str, task: str, seed: int, **params) -> dict[str, np.ndarray]:
    sc = scenarios.make(scenario, seed=seed, task=task, n_pedestrians=20, **params)
    res = run_episode(sc, ReferencePlanner(), max_time=STEPS * sc.params.world.dt)
    traj = res.trajectory
    return {"robot": traj["robot"], "peds": traj["peds"][::STRIDE]}


def _key(scenario: str, task: str, seed: int, what: str) -> str:
    return f"{scenario}-{task}-{seed}-{what}"


def _params() -> dict:
    # The preset is named where the parameter exists; before it did, the model was this one. So is the
    # following task's VIP of then: it waited wherever the robot was farther than start_distance.
    from hybridnav.scenarios import ScenarioParams
    from hybridnav.tasks import TaskConfig

    fields = ScenarioParams.__dataclass_fields__
    out = {"crowd_behaviour": "attentive"} if "crowd_behaviour" in fields else {}
    if "vip_wait_margin" in TaskConfig.__dataclass_fields__:
        out["task_config"] = TaskConfig(vip_wait_margin=0.0)
    return out


if os.environ.get("HYBRIDNAV_REGEN_GOLDEN") == "1":  # pragma: no cover - explicit regeneration only
    arrays = {}
    for case in CASES:
        for what, value in _record(*case, **_params()).items():
            arrays[_key(*case, what)] = value
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **arrays)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}")
def test_attentive_preset_reproduces_the_recorded_trajectories(case):
    golden = np.load(GOLDEN)
    got = _record(*case, **_params())
    for what, value in got.items():
        np.testing.assert_array_equal(value, golden[_key(*case, what)], err_msg=f"{case} {what}")
