"""Tests for eval.store: the resumable SQLite results store, its refusals and its exports."""

from __future__ import annotations

import csv
import math
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from eval.metrics import episode_metrics
from eval.store import FILENAME, FIXED_POINT_STEP, Store, StoreError, decode_trajectory, encode_trajectory
from hybridnav import run_episode, scenarios
from hybridnav.planners import make_planner

PROTOCOL = {"name": "t", "cells": []}


def row(i: int, **extra) -> dict:
    base = {
        "key": f"reference|a|{i}",
        "planner": "reference",
        "cell": "a",
        "scenario": "random",
        "task": "navigation",
        "map": "open",
        "fixed": False,
        "episode": i,
        "seed": 4_000_000_000 + i,  # uint32 seeds beyond int32
        "outcome": "success",
        "reason": "robot reached the goal",
        "time": 12.5 + i,
        "steps": 125 + i,
        "path_length": 18.25,
        "wall_s": 0.5,
    }
    return base | extra


def trajectory(n: int = 5) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(n)
    return {"t": np.arange(n) * 0.1, "robot": rng.normal(size=(n, 3)), "flag": np.zeros(n, dtype=np.int64)}


def make(tmp_path: Path, protocol_hash: str = "h1", version: str = "v1", **kw) -> Store:
    return Store.create(tmp_path, protocol=PROTOCOL, protocol_hash=protocol_hash, version=version, **kw)


def filled(tmp_path: Path, n: int = 3) -> None:
    with make(tmp_path) as store:
        for i in range(n):
            store.add(row(i, success=1.0, spl=0.9), encode_trajectory(trajectory(i + 2)))


def test_rows_trajectories_and_meta_round_trip(tmp_path: Path):
    with make(tmp_path) as store:
        store.add(row(0, success=1.0, spl=0.75, vip_distance_mean=math.nan), encode_trajectory(trajectory()))
        store.add(
            row(1, outcome="error", reason="wall-clock limit", time=math.nan, steps=None, path_length=math.nan), None
        )
        assert store.done_keys() == {"reference|a|0", "reference|a|1"} and len(store) == 2
        rows = store.rows()
    with Store.open(tmp_path) as store:
        again = store.rows()
        t = store.trajectory("reference|a|0")
        with pytest.raises(KeyError, match=re.escape("reference|a|1")):
            store.trajectory("reference|a|1")
        meta = store.meta()
    assert [r["key"] for r in again] == [r["key"] for r in rows]
    first, second = again
    assert first["fixed"] is False and first["seed"] == 4_000_000_000 and first["spl"] == 0.75
    assert math.isnan(first["vip_distance_mean"])
    assert second["steps"] is None and math.isnan(second["time"]) and math.isnan(second["spl"])
    assert list(first)[:15] == list(row(0))  # base columns first, then metrics
    for k, v in trajectory().items():
        np.testing.assert_allclose(t[k], v, rtol=0, atol=1e-6)
        assert t[k].dtype == v.dtype
    assert meta["protocol"] == PROTOCOL and meta["protocol_hash"] == "h1" and meta["code_version"] == "v1"
    assert meta["machine"]["cpus"] >= 1 and meta["created"]


def crowd_episode(task: str = "guiding") -> tuple[scenarios.Scenario, dict[str, np.ndarray]]:
    """A recorded episode of 20 pedestrians (VIP task: every kind of array), with ``start`` as the store keeps it."""
    sc = scenarios.make("crowd", seed=3, n_pedestrians=20, task=task)
    res = run_episode(sc, make_planner("reference"), max_time=30)
    return sc, {**res.trajectory, "start": sc.start}


def test_a_trajectory_reads_back_within_1e6():
    """Floats within 1e-6 absolute (half the 2^-20 grid) at any magnitude; shapes, dtypes, ints, bools exact."""
    _, t = crowd_episode()
    t["far"] = t["peds"] + 5000.0  # a 5 km map: float32 would be 2.4e-4 off here
    t["gaps"] = np.where(np.arange(len(t["t"])) % 7 == 0, np.nan, t["t"])  # non-finite: stored raw
    blob = encode_trajectory(t)
    back = decode_trajectory(blob)
    assert back.keys() == t.keys()
    for k, v in t.items():
        assert back[k].shape == v.shape and back[k].dtype == v.dtype, k
        if v.dtype.kind == "f" and k != "gaps":
            err = np.abs(back[k] - v).max(initial=0.0)
            assert err <= FIXED_POINT_STEP / 2 + 1e-12 and err < 1e-6, (k, err)
        else:
            np.testing.assert_array_equal(back[k], v, err_msg=k)
    assert np.abs(back["peds"] - t["peds"]).max() > 0  # lossy indeed: the bound above is what holds
    assert len(blob) < len(t["peds"].tobytes()) / 4  # smaller than the pedestrians in float32, uncompressed


@pytest.mark.parametrize("task", ["navigation", "guiding"])
def test_metrics_of_a_read_back_trajectory_match(task):
    sc, t = crowd_episode(task)
    back = decode_trajectory(encode_trajectory(t))
    world = sc.params.world
    kw = {"task": task, "dt": world.dt, "robot_radius": world.robot.radius, "start": sc.start}
    want, got = episode_metrics(t, **kw), episode_metrics(back, **kw)
    assert got.keys() == want.keys()
    for k in want:
        np.testing.assert_allclose(got[k], want[k], rtol=1e-6, atol=1e-5, equal_nan=True, err_msg=k)


def test_first_format_trajectories_are_read_and_foreign_bytes_refused():
    """A store of the first format (compressed float64 .npz per trajectory) reads as it was written."""
    import io

    t = trajectory(7)
    buf = io.BytesIO()
    np.savez_compressed(buf, **t)
    back = decode_trajectory(buf.getvalue())
    assert back.keys() == t.keys() and all(np.array_equal(back[k], t[k]) for k in t)
    with pytest.raises(ValueError, match="neither this code's format"):
        decode_trajectory(b"\x00\x01garbage")


def test_size_counts_the_trajectories(tmp_path: Path):
    blobs = [encode_trajectory(trajectory(i + 2)) for i in range(3)]
    with make(tmp_path) as store:
        for i, blob in enumerate(blobs):
            store.add(row(i), blob)
        store.add(row(3), None)
        size, sizes = store.size(), store.trajectory_sizes()
    assert size["trajectories"] == 3 and size["trajectory_bytes"] == sum(map(len, blobs))
    assert sizes == {row(i)["key"]: len(blob) for i, blob in enumerate(blobs)}  # the episode without one: absent
    assert size["file_bytes"] >= (tmp_path / FILENAME).stat().st_size > 0


def test_a_duplicate_episode_is_refused(tmp_path: Path):
    with make(tmp_path) as store:
        store.add(row(0), None)
        with pytest.raises(sqlite3.IntegrityError):
            store.add(row(0), None)
        assert len(store) == 1


def test_reopening_resumes_and_keeps_the_rows(tmp_path: Path):
    filled(tmp_path, 3)
    with make(tmp_path) as store:
        assert store.done_keys() == {f"reference|a|{i}" for i in range(3)}
        store.add(row(3), None)
    with Store.open(tmp_path / FILENAME) as store:
        assert [r["episode"] for r in store.rows()] == [0, 1, 2, 3]


@pytest.mark.parametrize(("kw", "what"), [({"protocol_hash": "h2"}, "hash 'h1'"), ({"version": "v2"}, "'v1'")])
def test_a_store_of_another_protocol_or_code_is_refused(tmp_path: Path, kw, what):
    filled(tmp_path)
    with pytest.raises(StoreError) as info:
        make(tmp_path, **kw)
    message = str(info.value)
    assert what in message and "--force" in message and "new --out folder" in message, message
    with make(tmp_path, **kw, force=True) as store:  # --force discards the old results
        assert len(store) == 0 and store.meta()["protocol_hash"] == kw.get("protocol_hash", "h1")


def test_a_new_commit_of_the_same_sources_resumes_and_other_sources_are_refused(tmp_path: Path):
    """The git commit is provenance: a commit of documentation alone keeps the store; a sources change does not."""
    first = "hybridnav 0.1.0 (git cc85362ffe18, sources 158da92b440e)"
    with make(tmp_path, version=first) as store:
        store.add(row(0), None)
    for same in ("hybridnav 0.1.0 (git e689eeef8590, sources 158da92b440e)", "hybridnav 0.1.0 (sources 158da92b440e)"):
        with make(tmp_path, version=same) as store:
            assert store.done_keys() == {"reference|a|0"} and store.meta()["code_version"] == first
    for other in (
        "hybridnav 0.1.0 (git cc85362ffe18+dirty, sources 000000000000)",
        "hybridnav 0.2.0 (git cc85362ffe18, sources 158da92b440e)",
    ):
        with pytest.raises(StoreError, match=re.escape(repr(first))):
            make(tmp_path, version=other)


def test_a_foreign_sqlite_file_is_refused(tmp_path: Path):
    conn = sqlite3.connect(tmp_path / FILENAME)
    conn.execute("CREATE TABLE songs (title TEXT)")
    conn.commit()
    conn.close()
    for opener in (lambda: make(tmp_path), lambda: Store.open(tmp_path)):
        with pytest.raises(StoreError, match=r"another program.*songs.*not a hybridnav results store"):
            opener()
    with pytest.raises(StoreError, match="another program"):
        make(tmp_path, force=True)  # --force does not delete a file that is not ours


def test_a_file_that_is_not_sqlite_is_refused(tmp_path: Path):
    (tmp_path / FILENAME).write_text("episode,outcome\n0,success\n" * 100)
    for opener in (lambda: make(tmp_path), lambda: Store.open(tmp_path)):
        with pytest.raises(StoreError, match="not a hybridnav results store"):
            opener()


def test_a_corrupt_store_is_refused(tmp_path: Path):
    filled(tmp_path, 20)
    path = tmp_path / FILENAME
    data = bytearray(path.read_bytes())
    assert len(data) > 4 * 4096
    data[4096 : len(data) - 4096] = b"\xa5" * (len(data) - 2 * 4096)  # every page but the first and last
    path.write_bytes(bytes(data))
    for opener in (lambda: make(tmp_path), lambda: Store.open(tmp_path)):
        with pytest.raises(StoreError, match=r"corrupt|damaged"):
            opener()
    path.write_bytes(b"\x00" * 100 + bytes(data[100:]))  # the header gone
    with pytest.raises(StoreError, match=r"not a hybridnav results store|corrupt"):
        make(tmp_path)


def test_one_writer_at_a_time(tmp_path: Path):
    with make(tmp_path):
        with pytest.raises(StoreError, match="another process is running a benchmark"):
            make(tmp_path)
        with Store.open(tmp_path) as reader:  # reading is fine
            assert len(reader) == 0
    make(tmp_path).close()  # the lock went with the first store


def test_no_store_there(tmp_path: Path):
    with pytest.raises(StoreError, match="no results store"):
        Store.open(tmp_path)
    (tmp_path / "f").write_text("x")
    with pytest.raises(StoreError, match="is a file"):
        make(tmp_path / "f")


def test_exports(tmp_path: Path):
    with make(tmp_path) as store:
        store.add(row(0, spl=0.5), None)
        store.add(row(1, spl=math.nan, steps=None, time=math.nan), None)
        rows = store.rows()
        csv_path = store.export_csv(tmp_path / "episodes.csv")
        pq_path = store.export_parquet(tmp_path / "episodes.parquet")
    with csv_path.open() as f:
        back = list(csv.DictReader(f))
    assert [r["key"] for r in back] == [r["key"] for r in rows]
    assert back[0]["seed"] == "4000000000" and float(back[0]["spl"]) == 0.5 and back[1]["spl"] == ""
    assert float(back[0]["time"]) == rows[0]["time"]
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(pq_path)
    assert table.column_names == list(rows[0])
    assert table.column("seed").to_pylist() == [4_000_000_000, 4_000_000_001]
    assert table.column("fixed").to_pylist() == [False, False]
    assert table.column("steps").to_pylist() == [125, None]
