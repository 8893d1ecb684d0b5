"""Figures and report.md from a small synthetic store: rows and trajectories of real short episodes."""

from __future__ import annotations

import math
import time

import pytest

from eval.metrics import episode_metrics
from eval.plots import make_figures
from eval.report import paper_cells, paper_comparison, write_report
from hybridnav import run_episode, scenarios
from hybridnav.planners import Command, make_planner

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class Still:
    """A trivial planner: stands."""

    def reset(self, info) -> None:
        pass

    def act(self, obs) -> Command:
        return Command(0.0, 0.0)


# (cell, scenario, task, fixed, scenario params, episodes, max_time [s])
CELLS = [
    ("random-fixed", "random", "navigation", True, {"start": (3.0, 3.0, 0.0), "goal": (6.0, 3.0)}, 1, 25.0),
    ("random-nav", "random", "navigation", False, {"start": (3.0, 3.0, 0.0), "goal": (5.0, 3.0)}, 2, 15.0),
    ("guiding", "random", "guiding", False, {}, 1, 55.0),
    ("following", "random", "following", False, {}, 1, 55.0),
]
SEED = {"guiding": 1, "following": 1}  # seeds whose VIP the reference planner reaches in time


@pytest.fixture(scope="module")
def store():
    """``(rows, trajectory, meta)`` as the results store hands them to plots and report."""
    rows, trajectories = [], {}
    for cell, scenario, task, fixed, params, episodes, max_time in CELLS:
        for episode in range(episodes):
            seed = SEED.get(cell, episode)
            for name, planner in (("reference", make_planner("reference")), ("still", Still())):
                sc = scenarios.make(scenario, seed=seed, n_pedestrians=5, task=task, fixed=fixed, **params)
                t0 = time.perf_counter()
                res = run_episode(sc, planner, max_time=max_time)
                c = sc.params.world
                m = episode_metrics(
                    res.trajectory, task=task, dt=c.dt, robot_radius=c.robot.radius, start=sc.start, outcome=res.outcome
                )
                key = f"{name}/{cell}/{episode}"
                rows.append(
                    {"key": key, "planner": name, "cell": cell, "scenario": scenario, "task": task, "map": "open"}
                    | {"fixed": fixed, "episode": episode, "seed": seed, "outcome": res.outcome, "reason": res.reason}
                    | {"time": res.time, "steps": res.steps, "path_length": res.path_length}
                    | {"wall_s": time.perf_counter() - t0}
                    | m
                )
                trajectories[key] = res.trajectory | {"start": sc.start.copy()}
    meta = {
        "protocol": {"name": "unit", "episodes": 2},
        "protocol_hash": "abc123",
        "code_version": "0.0.test",
        "machine": {"cpu": "test", "cores": 2},
        "created": "2024-01-01T00:00:00",
    }
    return rows, trajectories.__getitem__, meta


def test_store_has_what_the_figures_need(store):
    rows, trajectory, _ = store
    outcomes = {(r["planner"], r["cell"]): r["outcome"] for r in rows}
    assert outcomes[("reference", "random-nav")] == "success"
    assert not math.isnan(next(r for r in rows if r["cell"] == "guiding")["vip_reach_time"])
    assert "vip" in trajectory("reference/guiding/0")


def test_figures_are_non_empty_pngs(store, tmp_path):
    rows, trajectory, meta = store
    paths = make_figures(rows, trajectory, meta, tmp_path)
    names = sorted(p.name for p in paths)
    assert names == sorted(
        ["traj_random-fixed.png", "outcomes.png", "efficiency.png", "vip_guiding.png", "vip_following.png"]
    )
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5000, p


def test_figures_skip_absent_data(store, tmp_path):
    rows, trajectory, meta = store
    nav = [r for r in rows if r["task"] == "navigation" and not r["fixed"] and r["outcome"] != "success"]
    paths = make_figures(nav, trajectory, meta, tmp_path)
    assert [p.name for p in paths] == ["outcomes.png"]  # no fixed cell, no success, no VIP cell
    assert make_figures([], trajectory, meta, tmp_path / "empty") == []

    def missing(key):
        raise KeyError(key)

    assert "traj_random-fixed.png" not in [p.name for p in make_figures(rows, missing, meta, tmp_path / "m")]


def test_report_has_tables_tests_paper_numbers_and_links(store, tmp_path):
    rows, trajectory, meta = store
    figures = make_figures(rows, trajectory, meta, tmp_path / "figures")
    path = write_report(rows, meta, figures, tmp_path)
    text = path.read_text()
    assert path.name == "report.md"
    assert text.startswith("# hybridnav benchmark: unit")
    for expected in ("abc123", "0.0.test", "cores: 2", "2024-01-01", "hybridnav benchmark --protocol unit"):
        assert expected in text
    for task in ("navigation", "guiding", "following"):
        assert f"## Task: {task}" in text
    assert "| cell | planner | n | success | collision | timeout | vip_lost |" in text
    assert "| random-fixed (fixed) | reference | 1 |" in text
    assert "vip_band_share" in text and "spl" in text
    assert "Fisher exact" in text and "p (Holm)" in text
    for p in figures:
        assert f"](figures/{p.name})" in text
    assert write_report(rows, meta, figures, tmp_path).read_text() == text  # deterministic (seeded bootstrap)


def test_paper_comparison_takes_only_the_papers_cells(tmp_path):
    """Issue 12, item 3: the station and indoor cells and other crowds are not compared with the open room's numbers."""
    cells = [
        {"label": "c", "scenario": "random", "task": "navigation", "params": {"n_pedestrians": 20, "speed": 0.3}},
        {"label": "r", "scenario": "running", "task": "navigation", "params": {}},  # the defaults are the paper's
        {"label": "g", "scenario": "random", "task": "guiding", "params": {}},
        {"label": "station", "scenario": "crowd", "task": "navigation", "params": {"map": "station"}},
        {"label": "indoor", "scenario": "crowd", "task": "navigation", "params": {"map": "indoor"}},
        {"label": "dense", "scenario": "crowd", "task": "navigation", "params": {"n_pedestrians": 40}},
        {"label": "slow", "scenario": "running", "task": "navigation", "params": {"speed": 0.5}},
        {"label": "fx", "scenario": "random", "task": "navigation", "fixed": True, "params": {}},
    ]
    rows = [
        {"planner": "sdrl-complete", "cell": "c", "scenario": "random", "task": "navigation", "fixed": False}
        | {"outcome": "success" if i < 19 else "collision"}
        for i in range(20)
    ]
    rows += [
        {"planner": "sdrl-raw", "cell": "r", "scenario": "running", "task": "navigation", "fixed": False}
        | {"outcome": "success" if i < 2 else "timeout"}
        for i in range(20)
    ]
    rows += [{"planner": "mpc", "cell": "c", "scenario": "random", "task": "navigation", "fixed": False}]
    rows += [{"planner": "sdrl-raw", "cell": "g", "scenario": "random", "task": "guiding", "fixed": False}]
    for label in ("station", "indoor", "dense", "slow"):
        scenario = next(c["scenario"] for c in cells if c["label"] == label)
        row = {"planner": "sdrl-complete", "cell": label, "scenario": scenario, "task": "navigation", "fixed": False}
        rows += [row | {"outcome": "success"}]
    assert paper_cells(cells) == {"c", "r"}
    out = {(c["planner"], c["scenario"]): c for c in paper_comparison(rows, cells)}
    assert set(out) == {("sdrl-complete", "random"), ("sdrl-raw", "running")}
    assert out[("sdrl-complete", "random")]["paper"] == "> 90 %" and out[("sdrl-complete", "random")]["agrees"]
    assert out[("sdrl-raw", "running")]["rate"] == pytest.approx(0.1) and not out[("sdrl-raw", "running")]["agrees"]
    text_rows = write_report(rows, {"protocol": {"name": "p", "cells": cells}}, [], tmp_path).read_text()
    assert "| sdrl-raw | running | r | = 47 % |" in text_rows and "**no**" in text_rows
    assert "| station |" not in text_rows.split("Paper's navigation success")[1].split("## Figures")[0]


def test_report_without_rows(tmp_path):
    text = write_report([], {}, [], tmp_path).read_text()
    assert "No episodes" in text and "No figures." in text


def test_report_shows_who_moved_into_whom_at_collisions(tmp_path):
    from eval.report import write_report

    base = {"task": "navigation", "scenario": "random", "map": "open", "fixed": False, "planner": "p", "cell": "c"}
    rows = [
        {**base, "key": "p|c|0", "episode": 0, "outcome": "collision", "collision_by_robot": 1.0},
        {**base, "key": "p|c|1", "episode": 1, "outcome": "collision", "collision_by_robot": 0.0},
        {
            **base,
            "key": "p|c|2",
            "episode": 2,
            "outcome": "collision",
            "collision_by_robot": 0.0,
            "collision_into_standing": 1.0,
        },
        {**base, "key": "p|c|3", "episode": 3, "outcome": "success", "collision_by_robot": float("nan")},
    ]
    text = write_report(rows, {"protocol": {"name": "t"}}, [], tmp_path).read_text()
    header = "| cell | planner | collisions | robot drove in | agent walked in | into a standing robot | unknown |"
    assert header in text
    assert "| c | p | 3 | 1 | 2 | 1 | 0 |" in text


def test_figures_name_their_episode_scale_and_direction(store):
    """Issue 33: colour bars with the metric and its direction, one scale per metric, the episode named, a legend
    that fits."""
    from eval import plots

    base = {"task": "navigation", "fixed": False, "outcome": "success"}
    means = {("a", "near"): (10.0, 20.0), ("b", "near"): (12.0, 24.0), ("a", "far"): (50.0, 90.0)}
    rows = [base | {"planner": p, "cell": c, "path_length": d, "time_to_goal": t} for (p, c), (d, t) in means.items()]
    rows += [base | {"planner": "b", "cell": "far", "outcome": "timeout"}]
    fig = plots._efficiency_figure(rows, "unit")
    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert [ax.get_ylabel() for ax in bars] == [
        "distance travelled [m]\nlower is better",
        "time to goal [s]\nlower is better",
    ]
    for ax, bar, (lo, hi) in zip(fig.axes[:2], bars, ((10.0, 50.0), (20.0, 90.0)), strict=True):
        (image,) = ax.get_images()  # one scale over every cell of the metric
        assert (image.norm.vmin, image.norm.vmax) == (lo, hi) and image.colorbar.ax is bar

    rows, trajectory, _ = store
    colors = plots.planner_colors(["reference", "still"])
    guiding = [r for r in rows if r["cell"] == "guiding"]
    vip = plots._vip_figure("guiding", guiding, trajectory, colors)
    assert vip.get_suptitle() == "guiding, episode 0, seed 1: one episode per planner"
    (planners,) = vip.legends
    outcomes = {r["planner"]: r["outcome"] for r in guiding}
    assert [t.get_text() for t in planners.get_texts()] == [f"{p} ({o})" for p, o in outcomes.items()]
    assert max(len(ax.get_legend().get_texts()) for ax in vip.axes if ax.get_legend()) <= 3

    fixed = [r for r in rows if r["cell"] == "random-fixed"]
    traj = plots._trajectories_figure("random-fixed", fixed, trajectory, colors)
    assert traj.axes[0].get_title().startswith("random-fixed, episode 0, seed 0: trajectories")
