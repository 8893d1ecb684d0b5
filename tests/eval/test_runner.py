"""Tests for eval.runner: identical numbers on every backend, misbehaving planners, kill and resume.

The misbehaving planners live in ``dummy_planners.py`` next to this file
(pytest puts this folder on ``sys.path``; worker processes inherit it).
"""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from eval import protocol as protocols
from eval.runner import run_protocol
from eval.store import FILENAME, Store

HERE = Path(__file__).resolve().parent
BAD = ["reference", "dummy_planners:Raises", "dummy_planners:Hangs", "dummy_planners:Dies"]
# [s] the hanging planner's episode is stopped after this; a replaced worker must start within it, under load too
WALL_LIMIT = 30.0


def tiny() -> protocols.Protocol:
    """Two small cells for reference and OMPL, and one cell of misbehaving planners."""
    cell = {"scenario": "random", "task": "navigation", "params": {"n_pedestrians": 5}}
    return protocols.parse(
        {
            "name": "tiny",
            "base_seed": 5,
            "timeout": 20.0,
            "planners": ["reference", "ompl"],
            "cells": [
                {**cell, "label": "nav", "episodes": 2},
                {"label": "follow", "scenario": "crowd", "task": "following", "episodes": 1, "params": cell["params"]},
                {**cell, "label": "bad", "episodes": 1, "planners": BAD},
            ],
        }
    )


def run(out: Path, **kw) -> list[dict]:
    run_protocol(tiny(), out, progress=False, episode_wall_limit=WALL_LIMIT, log=lambda _: None, **kw)
    with Store.open(out) as store:
        return [r | {"_trajectory": _trajectory(store, r["key"])} for r in store.rows()]


def _trajectory(store: Store, key: str) -> dict | None:
    try:
        return store.trajectory(key)
    except KeyError:
        return None


def assert_same_results(a: list[dict], b: list[dict]) -> None:
    """Every stored number and trajectory equal, except the wall-clock time (and the text of a dead worker)."""
    assert [r["key"] for r in a] == [r["key"] for r in b]
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            if k == "wall_s" or (k == "reason" and x["_trajectory"] is None):
                continue
            if k == "_trajectory":
                assert (x[k] is None) == (y[k] is None), x["key"]
                if x[k] is not None:
                    assert x[k].keys() == y[k].keys()
                    for name in x[k]:
                        np.testing.assert_array_equal(x[k][name], y[k][name], err_msg=f"{x['key']} {name}")
            elif isinstance(x[k], float) and math.isnan(x[k]):
                assert isinstance(y[k], float) and math.isnan(y[k]), (x["key"], k)
            else:
                assert x[k] == y[k], (x["key"], k, x[k], y[k])


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    return run(tmp_path_factory.mktemp("one") / "run", workers=1)


def test_misbehaving_planners_are_recorded_and_the_run_completes(one_worker: list[dict]):
    rows = {r["key"]: r for r in one_worker}
    assert len(rows) == len(protocols.expand(tiny()))
    raised = rows["dummy_planners:Raises|bad|0"]
    assert raised["outcome"] == "error" and "dummy planner failure" in raised["reason"]
    assert raised["steps"] == 3 and raised["_trajectory"] is not None
    hung = rows["dummy_planners:Hangs|bad|0"]
    assert hung["outcome"] == "error" and hung["reason"].startswith("wall-clock limit")
    assert hung["wall_s"] >= WALL_LIMIT and hung["steps"] is None and math.isnan(hung["time"])
    assert hung["_trajectory"] is None
    died = rows["dummy_planners:Dies|bad|0"]
    assert died["outcome"] == "error" and "worker process died" in died["reason"] and "exit code 3" in died["reason"]
    # The episodes after them ran normally, in the replaced worker.
    assert rows["reference|bad|0"]["outcome"] != "error"
    assert all(r["outcome"] != "error" for k, r in rows.items() if not k.startswith("dummy"))
    assert all(not math.isnan(r["spl"]) for r in rows.values() if r["_trajectory"] is not None)


def test_two_workers_store_the_same_numbers(one_worker: list[dict], tmp_path: Path):
    assert_same_results(one_worker, run(tmp_path / "run", workers=2))


def test_ray_stores_the_same_numbers(one_worker: list[dict], tmp_path: Path):
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    rows = run(tmp_path / "run", workers=2, backend="ray")  # run_protocol starts and stops a local instance
    assert not ray.is_initialized()
    assert_same_results(one_worker, rows)
    died = next(r for r in rows if r["key"] == "dummy_planners:Dies|bad|0")
    assert died["outcome"] == "error" and "worker process died" in died["reason"]


def test_missing_planners_are_skipped_unless_asked_for(tmp_path: Path):
    p = protocols.parse(
        {
            "name": "skip",
            "base_seed": 0,
            "timeout": 5.0,
            "planners": ["reference", "dummy_planners:NeedsWeights"],
            "cells": [{"label": "a", "scenario": "random", "task": "navigation", "episodes": 1}],
        }
    )
    notes: list[str] = []
    summary = run_protocol(p, tmp_path / "a", workers=1, progress=False, log=notes.append)
    assert summary.planners == ["reference"] and "dummy_planners:NeedsWeights" in summary.skipped
    assert any("skipping planner 'dummy_planners:NeedsWeights'" in n and "no weights" in n for n in notes)
    with pytest.raises(ValueError, match="cannot be made here"):
        run_protocol(p, tmp_path / "b", planners=["dummy_planners:NeedsWeights"], progress=False)
    with pytest.raises(ValueError, match="planner 'refrence' is unknown; allowed"):
        run_protocol(p, tmp_path / "c", planners=["refrence"], progress=False)
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()  # refused before anything ran


KILL_PROTOCOL = """
name = "kill"
base_seed = 11
timeout = 30.0
planners = ["dummy_planners:Slow"]
[[cells]]
label = "a"
scenario = "random"
task = "navigation"
episodes = 10
params = { n_pedestrians = 5 }
"""


def stored(path: Path, *, recover: bool = False) -> int:
    """Episodes in the store; ``recover``: through a writing connection, which first replays what a killed
    writer committed to the journal but not yet to its index (as the resuming runner does; a read-only
    connection may count one episode fewer)."""
    if not path.exists():
        return 0
    uri = path.as_uri() if recover else f"{path.as_uri()}?mode=ro"
    try:
        with sqlite3.connect(uri, uri=True, timeout=1) as conn:
            return conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    except sqlite3.OperationalError:  # not created yet
        return 0


def test_a_run_killed_midway_resumes_without_loss_or_duplicates(tmp_path: Path):
    proto = tmp_path / "kill.toml"
    proto.write_text(KILL_PROTOCOL)
    out = tmp_path / "run"
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    argv = [sys.executable, "-m", "hybridnav.cli", "benchmark", "--protocol", str(proto), "--out", str(out)]
    proc = subprocess.Popen(
        [*argv, "--workers", "2", "--no-progress"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill takes its workers too
    )
    try:
        deadline = time.monotonic() + 120
        while stored(out / FILENAME) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = stored(out / FILENAME, recover=True)
    assert 3 <= before < 10, f"the run was not killed in the middle ({before} of 10 episodes stored)"

    notes: list[str] = []
    summary = run_protocol(proto, out, workers=2, progress=False, log=notes.append)
    assert summary.done_before == before and summary.ran == 10 - before
    assert any(f"{before} of 10 episodes already stored" in n for n in notes)
    with Store.open(out) as store:
        keys = [r["key"] for r in store.rows()]
        assert sorted(keys) == sorted(s.key for s in protocols.expand(protocols.load(proto)))
        assert len(keys) == len(set(keys)) == 10
        assert all(store.trajectory(k)["t"].size for k in keys)
        assert len(store.meta()["runs"]) == 2
