"""Results that can be trusted, second round (issue 34): the benchmark's rows 6-11, 13, 14 and 17.

Runs grow and heal (a planner table joins a run; an episode whose worker was killed from outside is retried;
a planner that cannot be made in a worker is an error for it alone), nothing is left behind (a worker's
process group ends with it), outputs are checked before any episode runs, and every bad input is a one-line
error naming the file, the key or the text (``docs/reliability.md`` lists what each test shows).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from eval import protocol as protocols
from eval.command import _write_figures
from eval.runner import run_protocol
from eval.store import Store, StoreError, read_episode
from eval.worker import HARNESS_ERROR, KILLED
from hybridnav.sim.rosmap import write_ros_map
from tests.commands import cli_error

HERE = Path(__file__).resolve().parent


def tiny(episodes: int = 2, planners: list | None = None, **params) -> protocols.Protocol:
    """One small cell of ``episodes`` episodes, 5 s each."""
    cell = {"label": "a", "scenario": "random", "task": "navigation", "episodes": episodes}
    cell["params"] = {"n_pedestrians": 2, **params}
    data = {"name": "tiny", "base_seed": 3, "timeout": 5.0, "planners": planners or ["reference"], "cells": [cell]}
    return protocols.parse(data)


def run(protocol: protocols.Protocol, out: Path, **kw) -> list[dict]:
    kw = {"progress": False, "log": lambda _: None, "workers": 1, **kw}
    run_protocol(protocol, out, **kw)
    with Store.open(out) as store:
        return store.rows()


# ------------------------------------------------------------------ runs grow and heal (rows 7-10)
REF_SLOW = {"name": "reference", "label": "ref-slow", "turn_gain": 0.5}


@pytest.fixture(scope="module")
def grown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run of ``reference`` grown by the planner table ``ref-slow`` in the same folder."""
    out = tmp_path_factory.mktemp("grown") / "run"
    assert len(run(tiny(), out)) == 2
    assert len(run(tiny(), out, planners=["reference", REF_SLOW])) == 4
    return out


def test_a_planner_table_joins_a_run_and_a_label_keeps_its_definition(grown: Path, tmp_path: Path):
    """Row 7: a run grown by a planner table was refused ("name, cells, seeds, ... differ")."""
    with Store.open(grown) as store:
        assert sorted(r["planner"] for r in store.rows()) == ["ref-slow", "ref-slow", "reference", "reference"]
    out = tmp_path / "run"
    shutil.copytree(grown, out)
    with pytest.raises(StoreError, match=r"planner 'ref-slow' defined as .*0\.5.*not as .*0\.7.*another label"):
        run(tiny(), out, planners=[{**REF_SLOW, "turn_gain": 0.7}])
    # What it was is remembered, even after a run that does not name it (all stored: nothing runs).
    run(tiny(), out, planners=["reference"])
    with pytest.raises(StoreError, match="'ref-slow'"):
        run(tiny(), out, planners=[{**REF_SLOW, "turn_gain": 0.7}])


KILLED_AND_SPAWNING = ["reference", "dummy_planners:KilledOnce", "dummy_planners:AlwaysKilled",
                       "dummy_planners:SpawnsAndHangs"]  # fmt: skip
UNMADE = ["dummy_planners:BreaksInWorkers", "dummy_planners:BlocksInWorkers"]
LIMIT = 2.0  # [s] the episodes' wall-clock limit


def misfit_protocol() -> protocols.Protocol:
    cell = {"scenario": "random", "task": "navigation", "params": {"n_pedestrians": 2}}
    cells = [
        {**cell, "label": "a", "episodes": 1, "planners": KILLED_AND_SPAWNING},
        {**cell, "label": "b", "episodes": 2, "planners": ["reference", *UNMADE]},
    ]
    return protocols.parse(
        {"name": "misfits", "base_seed": 3, "timeout": 5.0, "planners": ["reference"], "cells": cells}
    )


@pytest.fixture(scope="module")
def misfits(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One episode of each of :data:`KILLED_AND_SPAWNING` (a worker killed from outside once, one every time,
    a planner whose child process hangs), two of each of :data:`UNMADE` (a planner that raises and one that
    blocks when it is made in a worker), on two workers; then two reruns."""
    folder = tmp_path_factory.mktemp("misfits")
    env = {"HYBRIDNAV_TEST_MARK": str(folder / "killed-once"), "HYBRIDNAV_TEST_PIDFILE": str(folder / "child.pid")}
    os.environ.update(env)
    out, notes, rows = folder / "run", [], {}
    try:
        for name in ("first", "second", "third"):
            started = time.monotonic()
            stored = run(misfit_protocol(), out, workers=2, retries=1, episode_wall_limit=LIMIT, log=notes.append)
            rows[name] = {(r["planner"].removeprefix("dummy_planners:"), r["episode"]): r for r in stored}
            rows[f"{name} wall"] = time.monotonic() - started
    finally:
        for key in env:
            del os.environ[key]
    return {"rows": rows, "notes": notes, "child": int((folder / "child.pid").read_text())}


def test_a_worker_killed_from_outside_is_retried_on_resume_at_most_n_times(misfits: dict):
    """Row 8: a worker killed by SIGKILL (the OOM killer) was a permanent error; a rerun said "0 to run"."""
    first, second, third = (misfits["rows"][k] for k in ("first", "second", "third"))
    killed = sorted(key for key, row in first.items() if row["reason"].startswith(KILLED))
    assert killed == [("AlwaysKilled", 0), ("KilledOnce", 0)], killed
    for key in killed:
        assert "by SIGKILL from outside" in first[key]["reason"]
        assert first[key]["reason"].endswith("(attempt 1 of 2; a rerun retries it)")
    assert "2 of them again: their worker was killed from outside" in misfits["notes"][0]
    assert second["KilledOnce", 0]["outcome"] != "error"  # healed: it ran this time
    assert second["AlwaysKilled", 0]["reason"].endswith("(attempt 2 of 2; not retried again)")
    assert third == second  # its error stays; nothing else changes
    assert "again" not in misfits["notes"][1]


def test_a_planner_that_cannot_be_made_in_a_worker_is_an_error_for_it_alone(misfits: dict, tmp_path: Path):
    """Row 9: a constructor that raises in the worker stopped the run after 1 of 12 episodes (every rerun too),
    one that blocks hung it before anything started; the wall-clock limit covers construction now."""
    first = misfits["rows"]["first"]
    assert all(first["reference", e]["outcome"] != "error" for e in (0, 1))
    for name, words in (("BreaksInWorkers", "ImportError"), ("BlocksInWorkers", f"limit of {LIMIT:g} s")):
        for episode in (0, 1):
            reason = first[name, episode]["reason"]
            assert reason.startswith(f"{HARNESS_ERROR} planner 'dummy_planners:{name}' cannot be made in a worker")
            assert words in reason, reason
    assert misfits["rows"]["first wall"] < 60  # the blocking construction timed out once, not once per episode
    # One that blocks in the benchmark process too is refused when named (skipped when it is a default one).
    with pytest.raises(ValueError, match=r"BlocksToBuild' cannot be made here: TimeoutError: .*limit of 1 s"):
        run(tiny(), tmp_path / "other", planners=["dummy_planners:BlocksToBuild"], episode_wall_limit=1.0)


def test_a_workers_process_group_ends_with_it(misfits: dict):
    """Row 10: a planner's child process outlived its worker (killed at the wall-clock limit) under PID 1."""
    assert misfits["rows"]["first"]["SpawnsAndHangs", 0]["reason"].startswith("wall-clock limit")
    child = misfits["child"]
    for _ in range(50):
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(child, 9)
        pytest.fail(f"the planner's child process {child} outlived its worker")


# ------------------------------------------------------------------ checked first (rows 6, 11)
@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('reference,{ name = "reference", label = "rr", turn_gain = 0.5', ["left open", "} missing"]),
        ("reference,[x", ["left open", "] missing"]),
        ("reference}", ["'}' at character 10 closes nothing"]),
        ('reference,{ name = "reference", label = "rr", turn_gain = }', ["is not a TOML inline table"]),
        ("reference,x y", ["'x y' is neither a planner name nor a table"]),
    ],
)
def test_a_planner_list_that_does_not_parse_is_refused_naming_the_text(text: str, words: list[str]):
    """Row 6: the planner after an unclosed brace was dropped without a word, and only `reference` ran."""
    with pytest.raises(ValueError) as info:
        protocols.parse_planners_text(text)
    assert str(info.value).startswith(protocols.SELECTED) and all(w in str(info.value) for w in words), info.value


def test_a_braced_text_inside_a_table_is_not_a_bracket():
    entries = protocols.parse_planners_text('reference,{ name = "reference", label = "a,}b" }')
    assert entries == ["reference", {"name": "reference", "label": "a,}b"}]


def test_outputs_are_checked_before_any_episode_runs(tmp_path: Path, capsys, monkeypatch):
    """Row 11: ``--out file/sub`` and an ``episodes.csv`` that is a folder ended in tracebacks, the last one
    after every episode was stored; a read-only ``--out`` too."""
    (tmp_path / "file").write_text("")
    argv = ["benchmark", "--episodes", "1", "--no-progress", "--out"]
    message = cli_error(capsys, [*argv, str(tmp_path / "file" / "sub")])
    assert (
        "argument --out" in message and "'file'" in message.replace(str(tmp_path) + "/", "") and "is a file" in message
    )
    (tmp_path / "run" / "episodes.csv").mkdir(parents=True)
    message = cli_error(capsys, [*argv, str(tmp_path / "run")])
    assert "argument --out" in message and "episodes.csv' is a folder" in message
    assert not (tmp_path / "run" / "results.sqlite").exists()  # nothing ran
    import hybridnav.options

    monkeypatch.setattr(hybridnav.options, "_writable", lambda folder: False)  # as on a read-only file system
    message = cli_error(capsys, [*argv, str(tmp_path / "new")])
    assert "argument --out" in message and "cannot be written (a read-only file system" in message


# ------------------------------------------------------------------ one-line errors (rows 13, 14)
def test_bad_protocol_files_are_named_errors(tmp_path: Path):
    """Row 13 and 14: 500-deep arrays (RecursionError), a TOML date as a setting (TypeError in the hash), a file
    that is not UTF-8 (no file named) and a setting typo in the file (blamed on --planners)."""
    good = (HERE.parent.parent / "eval" / "protocols" / "quick.toml").read_text()
    deep = tmp_path / "deep.toml"
    deep.write_text(good + "\n[extra]\nx = " + "[" * 500 + "]" * 500 + "\n")
    with pytest.raises(ValueError, match=r"deep\.toml: not valid TOML here: .* nested too deeply"):
        protocols.load(deep)
    dated = tmp_path / "dated.toml"
    dated.write_text(
        good.replace("planners = [", 'planners = [{ name = "reference", label = "r", when = 1979-05-27 }, ', 1)
    )
    with pytest.raises(
        ValueError,
        match=r"dated\.toml: planners\[0\]\.when=datetime\.date\(1979, 5, 27\) is invalid; allowed: .* no dates",
    ):
        protocols.load(dated)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(good.encode() + "\n# caf\xe9\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin\.toml: not UTF-8 text"):
        protocols.load(latin)


def test_a_setting_of_the_protocol_file_is_blamed_on_the_file_and_a_bad_local_is_an_error(tmp_path: Path):
    text = (
        'name = "t"\nbase_seed = 1\ntimeout = 5.0\nplanners = [{ name = "reference", label = "r", trun_gain = 1 }]\n'
        '[[cells]]\nlabel = "a"\nscenario = "random"\ntask = "navigation"\nepisodes = 1\n'
    )
    path = tmp_path / "typo.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        run(protocols.load(path), tmp_path / "run")
    assert str(info.value).startswith(f"{path}: planner 'r'") and "'trun_gain' is unknown" in str(info.value)
    path.write_text(
        text.replace(
            'name = "reference", label = "r", trun_gain = 1', 'name = "ompl+reference", label = "o", local = 5'
        )
    )
    with pytest.raises(ValueError, match=r"planner 'o'.*setting 'local' = 5 is invalid"):  # not skipped with a note
        run(protocols.load(path), tmp_path / "run")


def test_a_damaged_store_metadata_or_trajectory_is_a_named_error(grown: Path, tmp_path: Path):
    """Row 14 and 13: damaged metadata read "Expecting value: line 1 column 1" (with --force too); a damaged
    trajectory raised LZMAError in ``render --from``."""
    import sqlite3

    out = tmp_path / "run"
    shutil.copytree(grown, out)
    key = "reference|a|0"
    with sqlite3.connect(out / "results.sqlite") as conn:
        conn.execute("UPDATE trajectories SET npz = ? WHERE key = ?", (b"HNT1garbage", key))
    with pytest.raises(ValueError, match=r"results\.sqlite: the trajectory of 'reference\|a\|0' is damaged"):
        read_episode(out, key)
    with sqlite3.connect(out / "results.sqlite") as conn:
        conn.execute("UPDATE meta SET value = '{' WHERE key = 'runs'")
    with pytest.raises(StoreError, match=r"results\.sqlite: its metadata 'runs' is damaged.*--force"):
        run(tiny(), out)
    protocol = tiny()
    with Store.create(out, protocol=protocol.to_dict(), protocol_hash=protocol.hash, force=True) as store:
        assert len(store) == 0  # discarded


# ------------------------------------------------------------------ nothing left behind (row 17)
def test_a_copied_protocol_folder_resumes_and_figures_hold_only_this_runs(grown: Path, tmp_path: Path):
    """Row 17: the absolute map path was in the hash (a copied folder could not resume); ``figures/`` kept the
    PNGs of a run discarded with ``--force``."""
    first = tmp_path / "first"
    first.mkdir()
    write_ros_map(first / "room.yaml", np.zeros((100, 100), dtype=bool), 0.1)
    text = (
        'name = "room"\nbase_seed = 1\ntimeout = 5.0\nplanners = ["reference"]\n[[cells]]\nlabel = "a"\n'
        'scenario = "random"\ntask = "navigation"\nepisodes = 1\n'
        'params = { map = "room.yaml", n_pedestrians = 2, min_goal_distance = 3.0 }\n'
    )
    (first / "p.toml").write_text(text)
    shutil.copytree(first, tmp_path / "second")
    one, two = protocols.load(first / "p.toml"), protocols.load(tmp_path / "second" / "p.toml")
    assert one.hash == two.hash and one.cells[0].map != two.cells[0].map
    out = tmp_path / "run"
    Store.create(out, protocol=one.to_dict(), protocol_hash=one.hash).close()
    Store.create(out, protocol=two.to_dict(), protocol_hash=two.hash).close()  # resumed, not refused
    (first / "room.pgm").write_bytes((first / "room.pgm").read_bytes()[:-1] + b"\x00")  # other contents
    assert protocols.load(first / "p.toml").hash != one.hash
    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "stale_planner.png").write_bytes(b"")
    with Store.open(grown) as store:
        made = _write_figures(store.rows(), store, store.meta(), figures)
    assert made and set(figures.glob("*.png")) == {Path(f) for f in made}
