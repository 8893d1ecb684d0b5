"""Regression tests of issue 13 for the benchmark: results that can be trusted.

The store never mixes runs (map contents and uncommitted code are part of
what a resume checks), input never exhausts memory before a check, an
episode that cannot be placed is a result, a planner that cannot be built
is skipped with a message, a planner name is never an arbitrary callable, and
a worker never outlives its benchmark process. The command-line cases run
``hybridnav`` as a user does, in a subprocess (``docs/reliability.md`` lists
what each test shows).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from eval import protocol as protocols
from eval.report import write_report
from eval.runner import run_protocol
from eval.store import SOURCE_PACKAGES, Store, code_version, source_digest
from eval.worker import HARNESS_ERROR
from hybridnav import scenarios
from hybridnav.agents.policy import WEIGHTS_DIR
from hybridnav.sim.rosmap import write_ros_map

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def hybridnav(
    *args: str, pythonpath: Sequence[Path] = (), cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """``python -m hybridnav.cli <args>`` in a subprocess in ``cwd``, with ``pythonpath`` (and this folder) importable.

    ``-m`` puts ``cwd`` first on ``sys.path``: run from the repository, the repository's packages win.
    """
    path = os.pathsep.join([*map(str, pythonpath), str(HERE), os.environ.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "hybridnav.cli", *args],
        env=os.environ | {"PYTHONPATH": path},
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def room(yaml_path: Path, *, block: bool = False, resolution: float = 0.1) -> Path:
    """A 10 × 10 m ROS map (100 × 100 cells at 0.1 m), with a solid 1 m block in one corner if ``block``."""
    solid = np.zeros((round(10 / resolution),) * 2, dtype=bool)
    if block:
        solid[:10, :10] = True
    return write_ros_map(yaml_path, solid, resolution)


ROOM_PROTOCOL = """
name = "room"
base_seed = 1
timeout = 5.0
planners = ["reference"]
[[cells]]
label = "a"
scenario = "random"
task = "navigation"
episodes = 2
params = { map = "room.yaml", n_pedestrians = 2, min_goal_distance = 3.0 }
"""
PLAIN_PROTOCOL = ROOM_PROTOCOL.replace('map = "room.yaml", ', "")  # the same on the built-in open map


# ------------------------------------------------------------------ 1. resume never mixes results
def test_the_protocol_hash_covers_the_map_files(tmp_path: Path):
    room(tmp_path / "room.yaml")
    (tmp_path / "p.toml").write_text(ROOM_PROTOCOL)
    first = protocols.load(tmp_path / "p.toml")
    assert protocols.load(tmp_path / "p.toml").hash == first.hash  # unchanged files: the same hash
    cell = first.to_dict()["cells"][0]
    assert cell["map_sha256"] == first.cells[0].map_sha256 and len(cell["map_sha256"]) == 64
    room(tmp_path / "room.yaml", block=True)  # the image rewritten, the yaml the same
    image_changed = protocols.load(tmp_path / "p.toml")
    room(tmp_path / "room.yaml", block=True, resolution=0.2)  # the yaml rewritten too
    yaml_changed = protocols.load(tmp_path / "p.toml")
    assert len({first.hash, image_changed.hash, yaml_changed.hash}) == 3
    # A protocol on built-in maps hashes as it did before map contents counted.
    assert all(c.map_sha256 is None for c in protocols.load("quick").cells)


def test_a_resume_after_the_map_file_changed_is_refused(tmp_path: Path):
    room(tmp_path / "room.yaml")
    (tmp_path / "p.toml").write_text(ROOM_PROTOCOL)
    out = tmp_path / "run"
    argv = ["benchmark", "--protocol", str(tmp_path / "p.toml"), "--out", str(out), "--workers", "1", "--no-progress"]
    done = hybridnav(*argv)
    assert done.returncode == 0, done.stderr
    room(tmp_path / "room.yaml", block=True)
    again = hybridnav(*argv)
    assert again.returncode == 2 and "Traceback" not in again.stderr
    assert "argument --out" in again.stderr and "--force" in again.stderr and "new --out folder" in again.stderr
    assert "map file" in again.stderr
    with Store.open(out) as store:
        assert len(store) == 2  # nothing of the other map was added
    forced = hybridnav(*argv, "--force")
    assert forced.returncode == 0, forced.stderr
    assert "0 stored before, 2 run now" in forced.stdout


def copy_sources(dest: Path) -> list[Path]:
    """A copy of the installed packages (what ``code_version`` hashes) in ``dest``; returns their folders."""
    folders = []
    for name in SOURCE_PACKAGES:
        folders.append(dest / name)
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
    return folders


def test_the_code_version_covers_uncommitted_changes(tmp_path: Path):
    folders = copy_sources(tmp_path)
    before = source_digest(folders)
    assert f"sources {source_digest([ROOT / n for n in SOURCE_PACKAGES])}" in code_version()
    (tmp_path / "hybridnav" / "agents" / "weights" / "README.md").write_text("docs do not change results\n")
    assert source_digest(folders) == before
    with (tmp_path / "hybridnav" / "sim" / "pedestrians.py").open("a") as f:
        f.write("\n# an uncommitted edit\n")
    assert source_digest(folders) != before
    (tmp_path / "baselines" / "new_planner.py").write_text("X = 1\n")  # a new file counts too
    edited = source_digest(folders)
    (tmp_path / "hybridnav" / "sim" / "pedestrians.py").write_bytes(
        (ROOT / "hybridnav/sim/pedestrians.py").read_bytes()
    )
    (tmp_path / "baselines" / "new_planner.py").unlink()
    assert source_digest(folders) == before != edited


def test_a_resume_after_an_uncommitted_code_change_is_refused(tmp_path: Path):
    """``hybridnav benchmark`` run from a copy of the code, the copy edited, the same command again."""
    code = tmp_path / "code"
    copy_sources(code)
    out = tmp_path / "run"
    argv = ["benchmark", "--planners", "reference", "--episodes", "1", "--out", str(out), "--no-progress"]
    first = hybridnav(*argv, "--workers", "2", pythonpath=[code], cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    with Store.open(out) as store:
        assert (
            store.meta()["code_version"] == f"hybridnav 0.1.0 (sources {source_digest(copy_sources(tmp_path / 'x'))})"
        )
    with (code / "hybridnav" / "planners.py").open("a") as f:
        f.write("\n# an uncommitted edit\n")
    again = hybridnav(*argv, pythonpath=[code], cwd=tmp_path)
    assert again.returncode == 2 and "Traceback" not in again.stderr
    assert "code version" in again.stderr and "--force" in again.stderr and "new --out folder" in again.stderr


# ------------------------------------------------------------------ 2. no unbounded memory
def test_a_huge_episode_count_is_refused_and_specs_are_made_lazily(tmp_path: Path):
    data = {
        "name": "big",
        "base_seed": 0,
        "timeout": 5.0,
        "planners": ["reference"],
        "cells": [{"label": "a", "scenario": "random", "task": "navigation", "episodes": 10**12}],
    }
    with pytest.raises(
        ValueError, match=r"cells\[0\] \(a\): episodes=1000000000000 is invalid; allowed: an integer in 1\.\.100000"
    ):
        protocols.parse(data)
    data["cells"][0]["episodes"] = protocols.MAX_EPISODES
    data["cells"].append({"label": "b", "scenario": "crowd", "task": "navigation", "episodes": protocols.MAX_EPISODES})
    big = protocols.parse(data)
    tracemalloc.start()
    try:
        episodes = protocols.select(big, planners=["reference", "dummy_planners:Slow"])
        assert len(episodes) == 4 * protocols.MAX_EPISODES
        assert "reference|b|99999" in episodes and "reference|b|100000" not in episodes
        assert "dummy_planners:Slow|a|0" in episodes and "mpc|a|0" not in episodes and "x" not in episodes
        first = next(iter(episodes))
        assert first.key == "reference|a|0" and first.seed == protocols.episode_seed(0, "a", 0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000, f"selecting 400000 episodes took {peak} bytes"  # a list of them takes > 100 MB

    # The runner never builds the list either: resuming a store of such a protocol, up to the point where
    # the workers would start (the resume note), takes little memory.
    out = tmp_path / "run"
    run_protocol(big, out, episodes=1, workers=1, progress=False, log=lambda _: None)

    class Stop(Exception):
        pass

    def log(note: str) -> None:
        if note.startswith("resuming"):
            notes.append(note)
            raise Stop

    notes: list[str] = []
    tracemalloc.start()
    try:
        with pytest.raises(Stop):
            run_protocol(big, out, workers=1, progress=False, log=log)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert notes and "2 of 200000 episodes already stored, 199998 to run" in notes[0]
    assert peak < 5_000_000, f"starting a run of 200000 episodes took {peak} bytes"


def test_a_huge_crowd_is_refused_before_any_allocation():
    """``scenarios.make("random", n_pedestrians=10**9)`` sampled 10⁹ types first (the OOM killer stopped it at 23 GB).

    Run under a 2 GB address-space limit, so that the old behaviour fails with ``MemoryError`` here rather
    than exhausting the machine.
    """
    code = (
        "import resource; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
        "from hybridnav import scenarios\n"
        "try:\n"
        "    scenarios.make('random', n_pedestrians=10**9)\n"
        "except ValueError as e:\n"
        "    print(e)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (
        f"ScenarioParams.n_pedestrians=1000000000 is invalid; allowed: an integer in 0..{scenarios.MAX_PEDESTRIANS}"
        in done.stdout
    )


# ------------------------------------------------------------------ 3. an unplaceable episode is a result
def test_an_episode_that_cannot_be_placed_is_recorded_and_the_run_goes_on(tmp_path: Path):
    params = {"map": "open 10x10", "min_goal_distance": 10.0, "n_pedestrians": 3}
    data = {
        "name": "tight",
        "base_seed": 4,
        "timeout": 5.0,
        "planners": ["reference"],
        "cells": [{"label": "tight", "scenario": "random", "task": "navigation", "episodes": 8, "params": params}],
    }
    proto = protocols.parse(data)  # episode 0 can be placed: the protocol passes validation

    def placeable(index: int) -> bool:
        try:
            scenarios.make("random", seed=protocols.episode_seed(4, "tight", index), **params)
        except ValueError:
            return False
        return True

    unplaceable = {i for i in range(8) if not placeable(i)}
    assert unplaceable and 0 not in unplaceable  # the case of the issue: a later episode cannot be placed
    summary = run_protocol(proto, tmp_path / "run", workers=1, progress=False, log=lambda _: None)
    assert summary.ran == 8 and summary.errors == len(unplaceable)
    with Store.open(tmp_path / "run") as store:
        rows = {r["episode"]: r for r in store.rows()}
        assert sorted(rows) == list(range(8))
        for i, row in rows.items():
            if i in unplaceable:
                assert row["outcome"] == "error" and row["reason"].startswith(HARNESS_ERROR)
                assert "min_goal_distance=10.0" in row["reason"] and f"reference|tight|{i}" in row["reason"]
                with pytest.raises(KeyError):
                    store.trajectory(row["key"])
            else:
                assert row["outcome"] != "error" and store.trajectory(row["key"])["t"].size
        report = write_report(store.rows(), store.meta(), [], tmp_path / "run").read_text()
    assert (
        f"({len(unplaceable)} ended with an error: 0 of the planner or its worker, {len(unplaceable)} of the harness"
        in report
    )
    # A rerun has nothing left to do (it stopped at the same episode every time before).
    assert run_protocol(proto, tmp_path / "run", workers=1, progress=False, log=lambda _: None).ran == 0


# ------------------------------------------------------------------ 4. a planner that cannot be built
CORRUPT_AGENT = """
from dataclasses import dataclass
from pathlib import Path

from hybridnav.agents.policy import SDRLPlanner


@dataclass
class Corrupt(SDRLPlanner):
    agent: str | Path = str(Path(__file__).with_name("corrupt"))
"""


def corrupt_agent(folder: Path) -> Path:
    """A module ``corrupt_agent`` with a planner class whose weights file is truncated; returns the ``.pt``."""
    (folder / "corrupt_agent.py").write_text(CORRUPT_AGENT)
    shutil.copy(WEIGHTS_DIR / "sdrl-safe.json", folder / "corrupt.json")
    weights = (WEIGHTS_DIR / "sdrl-safe.pt").read_bytes()
    (folder / "corrupt.pt").write_bytes(weights[: len(weights) // 2])
    return folder / "corrupt.pt"


def test_a_corrupt_weights_file_skips_its_planner_in_the_default_benchmark(tmp_path: Path):
    weights = corrupt_agent(tmp_path)
    (tmp_path / "p.toml").write_text(PLAIN_PROTOCOL.replace('["reference"]', '["reference", "corrupt_agent:Corrupt"]'))
    out = tmp_path / "run"
    argv = ["benchmark", "--protocol", str(tmp_path / "p.toml"), "--out", str(out), "--workers", "1", "--no-progress"]
    done = hybridnav(*argv, pythonpath=[tmp_path])
    assert done.returncode == 0, done.stderr
    assert "skipping planner 'corrupt_agent:Corrupt': ValueError: agent weights" in done.stdout
    assert str(weights) in done.stdout
    with Store.open(out) as store:
        assert {r["planner"] for r in store.rows()} == {"reference"} and len(store) == 2
    # Asked for by name, the planner is an argument error naming the file, not a traceback.
    named = hybridnav(*argv, "--planners", "corrupt_agent:Corrupt", pythonpath=[tmp_path])
    assert named.returncode == 2 and "Traceback" not in named.stderr
    assert "argument --planners" in named.stderr and str(weights) in named.stderr


def test_render_refuses_a_planner_that_cannot_be_built(tmp_path: Path):
    weights = corrupt_agent(tmp_path)
    done = hybridnav(
        "render", "--planner", "corrupt_agent:Corrupt", "--out", str(tmp_path / "x.gif"), pythonpath=[tmp_path]
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "argument --planner" in done.stderr and str(weights) in done.stderr
    assert not (tmp_path / "x.gif").exists()


@pytest.mark.parametrize(
    ("planner", "words"),
    [
        ("dummy_planners:Raises", ["RuntimeError", "dummy planner failure"]),
        ("dummy_planners:ReturnsNaN", ["non-finite"]),
    ],
)
def test_render_records_a_failing_planner_as_an_error_and_still_draws(tmp_path: Path, planner: str, words: list[str]):
    out = tmp_path / "x.gif"
    done = hybridnav("render", "--scenario", "random", "--steps", "20", "--planner", planner, "--out", str(out))
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert f"error: planner {planner!r} failed" in done.stderr and all(w in done.stderr for w in words)
    assert "3 steps" in done.stdout and "error (" in done.stdout
    assert out.stat().st_size > 0


# ------------------------------------------------------------------ 5. a planner name is not any callable
@pytest.mark.parametrize("name", ["os:abort", "sys:exit"])
def test_a_planner_name_that_is_not_a_planner_class_is_refused_before_it_is_called(tmp_path: Path, name: str):
    done = hybridnav("benchmark", "--planners", name, "--episodes", "1", "--out", str(tmp_path / "run"))
    assert done.returncode == 2 and "Traceback" not in done.stderr  # os:abort ended the run with 134, sys:exit with 0
    assert f"argument --planners: planner {name!r}" in done.stderr and "not a planner" in done.stderr
    assert "a class with reset(info) and act(obs)" in done.stderr
    assert not (tmp_path / "run").exists()
    render = hybridnav("render", "--planner", name, "--out", str(tmp_path / "x.gif"))
    assert render.returncode == 2 and "not a planner" in render.stderr


# ------------------------------------------------------------------ 7. no orphaned workers
def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie waiting to be reaped counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except FileNotFoundError:
        return True
    return state in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process states from /proc")
def test_a_worker_exits_when_the_benchmark_process_is_killed(tmp_path: Path):
    (tmp_path / "p.toml").write_text(PLAIN_PROTOCOL.replace('"reference"', '"dummy_planners:TellsAndHangs"'))
    pidfile = tmp_path / "worker.pid"
    path = os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
    argv = [sys.executable, "-m", "hybridnav.cli", "benchmark", "--protocol", str(tmp_path / "p.toml")]
    proc = subprocess.Popen(
        [*argv, "--out", str(tmp_path / "run"), "--workers", "1", "--episode-wall-limit", "600", "--no-progress"],
        env=os.environ | {"PYTHONPATH": path, "HYBRIDNAV_TEST_PIDFILE": str(pidfile)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: cleaned up below whatever happens
    )
    try:
        deadline = time.monotonic() + 120
        while not (pidfile.exists() and pidfile.read_text()) and time.monotonic() < deadline:
            assert proc.poll() is None, "the benchmark ended before its worker hung"
            time.sleep(0.05)
        worker = int(pidfile.read_text())
        time.sleep(0.5)  # the worker is inside the hung act() now
        assert not _gone(worker)
        os.kill(proc.pid, signal.SIGKILL)  # the main process alone
        proc.wait()
        deadline = time.monotonic() + 10
        while not _gone(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _gone(worker), "the worker outlived its benchmark process"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
