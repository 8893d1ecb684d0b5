"""Tests for ``hybridnav benchmark``: the whole pipeline (run → store → CSV/Parquet → figures → report.md)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from eval import protocol as protocols
from eval.store import FILENAME, Store
from hybridnav import cli


def run_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err


def check_outputs(out: Path, n: int) -> list[dict]:
    with Store.open(out) as store:
        rows = store.rows()
        assert len(rows) == n and store.meta()["protocol"]["name"] == "quick"
    with (out / "episodes.csv").open() as f:
        assert [r["key"] for r in csv.DictReader(f)] == [r["key"] for r in rows]
    assert (out / "episodes.parquet").stat().st_size > 0
    figures = sorted((out / "figures").glob("*.png"))
    assert figures and all(f.stat().st_size > 1000 and f.read_bytes().startswith(b"\x89PNG") for f in figures)
    report = (out / "report.md").read_text()
    assert "quick" in report and all(f.name in report for f in figures)
    return rows


def test_benchmark_quick_reference(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "run"
    argv = ["benchmark", "--protocol", "quick", "--episodes", "2", "--out", str(out), "--planners", "reference"]
    assert cli.main([*argv, "--no-progress"]) == 0
    printed = capsys.readouterr().out
    expected = [s.key for s in protocols.expand(protocols.load("quick"), episodes=2, planners=["reference"])]
    rows = check_outputs(out, len(expected))
    assert sorted(r["key"] for r in rows) == sorted(expected)
    assert {r["cell"] for r in rows} == {c.label for c in protocols.load("quick").cells}
    for path in (out / FILENAME, out / "episodes.csv", out / "report.md", out / "report-pairwise.md"):
        assert str(path) in printed
    ending = printed.split(f"{out / 'report-pairwise.md'}\n")[1].splitlines()  # the summary comes last
    assert ending[0].startswith("summary: success [%]")
    cells = [c.label for c in protocols.load("quick").cells if not c.fixed]
    assert [line.split()[0] for line in ending[2 : 2 + len(cells)]] == cells
    assert all("– (reference alone)" in line for line in ending[2 : 2 + len(cells)])
    # The same command again: nothing left to run, the outputs are rewritten from the store.
    assert cli.main([*argv, "--no-progress"]) == 0
    assert f"{len(expected)} stored before, 0 run now" in capsys.readouterr().out
    check_outputs(out, len(expected))


def test_benchmark_from_a_later_episode_extends_the_store(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "run"
    argv = ["benchmark", "--protocol", "quick", "--out", str(out), "--planners", "reference", "--no-progress"]
    assert cli.main([*argv, "--episodes", "1"]) == 0
    assert cli.main([*argv, "--episodes", "1", "--first-episode", "1"]) == 0
    capsys.readouterr()
    quick = protocols.load("quick")
    expected = [s.key for s in protocols.expand(quick, episodes=2, planners=["reference"])]
    assert sorted(r["key"] for r in check_outputs(out, len(expected))) == sorted(expected)
    # The report's command reruns both runs' episodes: from 0, two per cell.
    report = (out / "report.md").read_text()
    assert "--planners reference --episodes 2" in report and "--first-episode" not in report
    # From beyond every cell: nothing to run, said so, and the store keeps what it has.
    err = run_error(capsys, [*argv, "--first-episode", "100000"])
    assert "argument --first-episode: first_episode=100000 selects nothing" in err and "allowed: 0.." in err
    assert len(check_outputs(out, len(expected))) == len(expected)
    # Started at 1 alone, the command says so.
    later = tmp_path / "later"
    assert cli.main([*argv[:4], str(later), *argv[5:], "--episodes", "1", "--first-episode", "1"]) == 0
    assert "--first-episode 1 --episodes 1" in (later / "report.md").read_text()


@pytest.mark.slow
def test_benchmark_quick_mpc(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "run"
    argv = ["benchmark", "--episodes", "1", "--out", str(out), "--planners", "mpc,ompl+mpc", "--no-progress"]
    assert cli.main(argv) == 0
    quick = protocols.load("quick")
    expected = [(c.label, p) for c in quick.cells for p in quick.cell_planners(c) if p in ("mpc", "ompl+mpc")]
    rows = check_outputs(out, len(expected))  # the MPC in every cell, under OMPL on the station and indoor floors
    assert sorted((r["cell"], r["planner"]) for r in rows) == sorted(expected)


def test_benchmark_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    err = run_error(capsys, ["benchmark", "--protocol", "quik", "--out", str(tmp_path / "a")])
    assert "argument --protocol" in err and "'quick'" in err
    err = run_error(capsys, ["benchmark", "--planners", "refrence", "--out", str(tmp_path / "b")])
    assert "argument --planners" in err and "'refrence'" in err and "'reference'" in err
    err = run_error(capsys, ["benchmark", "--address", "auto", "--out", str(tmp_path / "c")])
    assert "argument --address: needs --backend ray" in err
    err = run_error(capsys, ["benchmark", "--episodes", "0"])
    assert "argument --episodes" in err
    assert not any((tmp_path / d).exists() for d in "abc")


def test_benchmark_refuses_another_protocols_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "run"
    Store.create(out, protocol={"name": "paper"}, protocol_hash="other").close()
    err = run_error(capsys, ["benchmark", "--planners", "reference", "--episodes", "1", "--out", str(out)])
    assert "argument --out" in err and "--force" in err and "new --out folder" in err
