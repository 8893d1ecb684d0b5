"""Tests for eval.store: the resumable SQLite results store, its refusals and its exports."""

from __future__ import annotations

import csv
import math
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from eval.store import FILENAME, Store, StoreError, decode_trajectory, encode_trajectory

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
        np.testing.assert_array_equal(t[k], v)
        assert t[k].dtype == v.dtype
    assert meta["protocol"] == PROTOCOL and meta["protocol_hash"] == "h1" and meta["code_version"] == "v1"
    assert meta["machine"]["cpus"] >= 1 and meta["created"]


def test_encode_decode_is_exact():
    t = trajectory(7)
    back = decode_trajectory(encode_trajectory(t))
    assert back.keys() == t.keys() and all(np.array_equal(back[k], t[k]) for k in t)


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
