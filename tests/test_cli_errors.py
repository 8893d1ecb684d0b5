"""Every command's bad input is a one-line error or a recorded failure, never a traceback (issue 34).

Rows 5 (a teacher's non-finite command), 12 (outputs checked before the simulation), 13 and 15 (``ship``'s
inputs, an agent file that is a folder, a teacher that cannot be made), 16 (``render``: a wall-clock limit, a
planner that exits, a stored episode whose map changed). The commands run in this process (``cli.main``).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from eval.store import Store, encode_trajectory
from hybridnav import cli, run_episode, scenarios
from hybridnav.agents.imitation import Demonstrations
from hybridnav.agents.policy import load_policy
from hybridnav.planners import make_planner
from hybridnav.sim.rosmap import load_ros_map, map_digest, write_ros_map
from tests.commands import cli_error

HERE = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def dummy_planners(monkeypatch: pytest.MonkeyPatch) -> None:
    """The misbehaving planners of ``tests/eval/dummy_planners.py``, importable by name."""
    monkeypatch.syspath_prepend(str(HERE / "eval"))


# ------------------------------------------------------------------ outputs first (row 12)
def test_an_output_that_cannot_be_written_is_refused_before_the_simulation(tmp_path: Path, capsys):
    """``render --out file/x.png`` and ``demonstrate --out file/d.npz`` ran the episodes first."""
    (tmp_path / "file").write_text("")
    message = cli_error(capsys, ["render", "--out", str(tmp_path / "file" / "dir" / "x.png")])
    assert "argument --out" in message and "is a file, not a folder" in message
    message = cli_error(capsys, ["demonstrate", "--episodes", "1", "--out", str(tmp_path / "file" / "d.npz")])
    assert "argument --out" in message and "is a file, not a folder" in message
    (tmp_path / "a.png").mkdir()
    assert "is a folder" in cli_error(capsys, ["render", "--png", "--out", str(tmp_path / "a.png")])


def test_an_outputs_missing_folders_are_made(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """``demonstrate --out runs/x.npz`` where ``runs/`` did not exist was refused ("does not exist"); so was
    ``render --out``'s. The teacher's episodes and the drawing are stubbed: what is checked is the path."""
    from hybridnav.agents import imitation
    from hybridnav.sim import render

    steps = Demonstrations(np.zeros((2, 504), np.float32), np.zeros(2, np.int64), ("success",))
    monkeypatch.setattr(imitation, "demonstrate", lambda *args, **kwargs: steps)
    out = tmp_path / "runs" / "new" / "x.npz"
    assert cli.main(["demonstrate", "--episodes", "1", "--teacher", "reference", "--out", str(out)]) == 0
    assert len(Demonstrations.load(out).actions) == 2
    monkeypatch.setattr(render, "save_png", lambda the_map, frame, path, **kwargs: Path(path).write_bytes(b"png"))
    out = tmp_path / "figures" / "x.png"
    argv = ["render", "--png", "--steps", "1", "--pedestrians", "0", "--wall-limit", "60", "--out", str(out)]
    assert cli.main(argv) == 0 and out.read_bytes() == b"png"


# ------------------------------------------------------------------ a teacher's failure (rows 5, 13)
def test_a_teachers_non_finite_command_is_an_error_and_the_file_is_the_one_named(tmp_path: Path, capsys):
    """A teacher that returned NaN had it executed as action 0 (a collision, rc 0); ``--out noext`` wrote
    ``noext.npz``."""
    out = tmp_path / "noext"
    argv = ["demonstrate", "--episodes", "1", "--teacher", "dummy_planners:ReturnsNaN", "--out", str(out)]
    assert cli.main([*argv, "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "teacher 'dummy_planners:ReturnsNaN' failed in 1 of 1 episodes" in err
    assert "non-finite command v=nan" in err and "Traceback" not in err
    saved = Demonstrations.load(out)  # the file named, not noext.npz
    assert saved.outcomes == ("error",) and len(saved.actions) == 3  # the teacher's three good steps
    message = cli_error(capsys, ["demonstrate", "--teacher", "dummy_planners:NeedsWeights", "--out", str(out)])
    assert "--teacher='dummy_planners:NeedsWeights' is invalid" in message and "no weights installed" in message


# ------------------------------------------------------------------ render (row 16)
def test_render_stops_a_hanging_planner_and_one_that_exits(tmp_path: Path, capsys):
    """A hanging planner hung ``render`` (no wall-clock limit); ``sys.exit(0)`` in ``act`` gave rc 0, no file."""
    argv = ["render", "--png", "--steps", "20", "--pedestrians", "2", "--scenario", "random"]
    out = tmp_path / "hangs.png"
    assert cli.main([*argv, "--planner", "dummy_planners:Hangs", "--wall-limit", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "wall-clock limit: the episode ran longer than 1 s" in err and out.is_file()
    out = tmp_path / "exits.png"
    assert cli.main([*argv, "--planner", "dummy_planners:Exits", "--out", str(out)]) == 1
    assert "planner act raised SystemExit" in capsys.readouterr().err and out.is_file()


def stored_room_episode(folder: Path) -> tuple[Path, str]:
    """A store holding one episode on a ROS map ``room.yaml`` in ``folder``; the store's folder and the key."""
    yaml_path = write_ros_map(folder / "room.yaml", np.zeros((80, 80), dtype=bool), 0.1)
    scenario = scenarios.make("random", seed=1, map=str(yaml_path), n_pedestrians=2, min_goal_distance=3.0)
    result = run_episode(scenario, make_planner("reference"), 1.0)
    row = {
        "key": "reference|a|0",
        "planner": "reference",
        "cell": "a",
        "scenario": "random",
        "task": "navigation",
        "map": str(yaml_path),
        "fixed": False,
        "episode": 0,
        "seed": 1,
        "outcome": result.outcome,
        "reason": result.reason,
        "time": result.time,
        "steps": result.steps,
        "path_length": result.path_length,
        "wall_s": 0.1,
    }
    cell = {"label": "a", "params": {"map": str(yaml_path)}, "map_sha256": map_digest(yaml_path)}
    with Store.create(folder / "run", protocol={"name": "room", "cells": [cell]}, protocol_hash="x") as store:
        store.add(row, encode_trajectory({**result.trajectory, "start": scenario.start}))
    return folder / "run", row["key"]


def test_render_from_a_store_refuses_a_map_that_changed_or_a_damaged_trajectory(tmp_path: Path, capsys):
    """After the ROS image was rewritten ``render --from`` drew the new map silently; moved, a traceback; a
    damaged trajectory, an ``LZMAError``."""
    run, key = stored_room_episode(tmp_path)
    argv = ["render", "--from", str(run), "--key", key, "--png", "--out"]
    assert cli.main([*argv, str(tmp_path / "ok.png")]) == 0
    image = tmp_path / "room.pgm"
    image.write_bytes(image.read_bytes()[:-1] + b"\x00")
    message = cli_error(capsys, [*argv, str(tmp_path / "x.png")])
    assert "argument --from: the map" in message and "has changed since it ran" in message
    image.unlink()
    message = cli_error(capsys, [*argv, str(tmp_path / "x.png")])
    assert "argument --from: the map" in message and "room.pgm" in message
    with sqlite3.connect(run / "results.sqlite") as conn:
        conn.execute("UPDATE trajectories SET npz = ?", (b"HNT1" + bytes(40),))
    message = cli_error(capsys, [*argv, str(tmp_path / "x.png")])
    assert "argument --from" in message and "is damaged" in message


# ------------------------------------------------------------------ ship and agent files (rows 13, 15)
def fake_run(folder: Path, variant: str = "complete", final: str | None = None) -> Path:
    folder.mkdir(parents=True)
    (folder / "final.json").write_text(final if final is not None else json.dumps({"variant": variant, "steps": 1}))
    return folder


def test_ship_refuses_a_bad_name_a_damaged_run_file_repeated_folders_or_mixed_variants(tmp_path: Path, capsys):
    """``ship --name ""`` wrote ``<weights-dir>.pt`` beside the folder (rc 0); the others were tracebacks."""
    good = fake_run(tmp_path / "a" / "seed0")
    weights = tmp_path / "weights"
    weights.mkdir()
    argv = ["ship", "--weights-dir", str(weights)]
    for name in ("", "../up", "x.pt", "x@a@b", "@real"):
        assert "argument --name: name=" in cli_error(capsys, [*argv, "--name", name, str(good)])
    assert not list(tmp_path.glob("*.pt")) and not list(weights.iterdir())
    broken = fake_run(tmp_path / "b" / "seed1", final="{")
    assert f"{broken / 'final.json'}: cannot be read" in cli_error(
        capsys, [*argv, "--name", "x", str(good), str(broken)]
    )
    twin = fake_run(tmp_path / "c" / "seed0")
    assert "repeat a folder name" in cli_error(capsys, [*argv, "--name", "x", str(good), str(twin)])
    other = fake_run(tmp_path / "d" / "seed2", variant="raw")
    assert "runs of variants" in cli_error(capsys, [*argv, "--name", "x", str(good), str(other)])


def test_an_agent_map_or_demonstrations_file_that_is_damaged_is_named(tmp_path: Path):
    (tmp_path / "d.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ValueError, match=r"demonstrations .*d\.npz: cannot be read"):
        Demonstrations.load(tmp_path / "d.npz")
    (tmp_path / "agent.json").mkdir()
    (tmp_path / "agent.pt").write_bytes(b"")
    with pytest.raises(ValueError, match=r"agent\.json is not a file"):
        load_policy(tmp_path / "agent")
    (tmp_path / "m.yaml").write_bytes("image: caf\xe9.pgm\nresolution: 0.1\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"m\.yaml: not UTF-8 text"):
        load_ros_map(tmp_path / "m.yaml")


# ------------------------------------------------------------------ input paths that do not exist
RECORDED_PROTOCOL = """
name = "t"
base_seed = 0
timeout = 10.0
planners = ["reference"]

[[cells]]
label = "a"
scenario = "recorded"
task = "navigation"
episodes = 1
params = { recording = "nope.txt" }
"""


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["train", "--steps", "64", "--demonstrations", "nope.npz"], "--demonstrations"),  # it said "invalid"
        (["ship", "nope", "--name", "x"], "RUN"),  # it said "hold no finished training"
        (["render", "--from", "nope", "--key", "a|b|0"], "--from"),  # it said "no results store there"
        (["benchmark", "--protocol", "nope.toml"], "--protocol"),  # it said "no such file"
        (["benchmark", "--protocol", "recorded.toml"], "--protocol"),  # it said "[Errno 2] No such file or directory"
    ],
)
def test_an_input_path_that_does_not_exist_is_said_to_be_not_found(argv, option, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "recorded.toml").write_text(RECORDED_PROTOCOL)
    message = cli_error(capsys, argv)
    assert message.split(" error: ")[1].startswith(f"argument {option}: ") and "nope" in message, message
    assert "' not found; allowed: " in message or "'] not found; allowed: " in message, message


def test_a_missing_demonstrations_file_or_agent_given_in_python_is_not_found(tmp_path: Path):
    """``train()`` said "invalid" for a demonstrations file that does not exist, ``load_policy`` "missing nope.json"."""
    from hybridnav.agents.config import TrainConfig
    from hybridnav.agents.policy import WEIGHTS_DIR, SDRLPlanner
    from hybridnav.agents.train import train

    allowed = "allowed: a file written by `hybridnav demonstrate`"
    with pytest.raises(ValueError, match=rf"^TrainConfig\.demonstrations: 'nowhere\.npz' not found; {allowed}$"):
        train(TrainConfig(steps=256, n_envs=2, demonstrations="nowhere.npz"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    (tmp_path / "half.json").write_text("{}")  # the pair without its weights
    for agent, path, missing in [
        ("nope", WEIGHTS_DIR / "nope", "nope.json"),
        (str(tmp_path / "final"), tmp_path / "final", "final.json"),
        (str(tmp_path / "half"), tmp_path / "half", "half.pt"),
    ]:
        with pytest.raises(FileNotFoundError) as info:
            SDRLPlanner(agent=agent)
        message = str(info.value)
        assert message.startswith(f"agent {str(path)!r} not found (no {missing}); allowed: ") and "\n" not in message
        assert "a shipped agent's name ['sdrl-complete', " in message and "the path of a .pt/.json pair" in message
