"""Benchmark figures from the results store (paper Fig. 3 and Fig. 4); nothing here runs the world.

:func:`make_figures` takes the stored episode rows, a ``trajectory(key)``
callable and the run's metadata and writes PNGs:

* ``traj_<cell>.png`` (Fig. 3, upper row): per fixed (qualitative) cell, the
  trajectories of all planners in one axes over the map, dots every 1 s, a
  cross where a robot collided; the pedestrians' paths (with their start and
  end times [s]) are those of the first planner's episode (they react to
  the robot, so each planner's differ). The title names the episode (index
  and seed).
* ``outcomes.png`` (Fig. 3a): one panel per cell, the outcome shares of each
  planner that cell ran (no empty slots for the others).
* ``efficiency.png`` (Fig. 3b, c): heat-map tables (planner × cell) of the
  distance travelled and the time to goal, means over the successful episodes
  with their count; one colour scale per metric, its colour bar naming the
  metric and that lower is better.
* ``vip_<cell>.png`` (Fig. 4): per guiding/following cell, one example
  episode per planner (the lowest episode index all planners ran, so the
  same scenario): robot and VIP paths, their distance over time (4 m reach;
  guiding's 3.1 m keep distance, following's 4.5 m band) and their speeds
  over time (|Δposition| / Δt), the task start marked; the title names the
  episode, one legend below the panels names the planners and their outcomes.

Figures are ``matplotlib.figure.Figure`` objects with an Agg canvas: no
global backend is selected.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from eval.metrics import VIP_BAND, task_phase
from eval.stats import group_rows, summarize
from hybridnav import scenarios
from hybridnav.sim.render import draw_map
from hybridnav.tasks import TaskConfig

__all__ = ["OUTCOME_COLORS", "make_figures", "planner_colors"]

log = logging.getLogger(__name__)

Row = Mapping[str, Any]
TrajectoryFn = Callable[[str], Mapping[str, np.ndarray]]

OUTCOME_COLORS = {
    "success": "tab:green",
    "collision": "tab:red",
    "timeout": "tab:orange",
    "vip_lost": "tab:purple",
    "error": "0.4",
}
_PLOTTED_OUTCOMES = ("success", "collision", "timeout", "vip_lost")
_MARK_EVERY = 1.0  # [s] time marks along the robot's path (the paper: every 100 ms)
_DPI = 110
_CONFIG = TaskConfig()
_EFFICIENCY = (("path_length", "distance travelled [m]"), ("time_to_goal", "time to goal [s]"))
"""The efficiency figure's metrics (means over successes) and their labels; lower is better for both."""


def planner_colors(planners: Sequence[str]) -> dict[str, str]:
    """A fixed colour per planner (tab10, in the given order)."""
    return {p: f"C{i % 10}" for i, p in enumerate(planners)}


def make_figures(
    rows: Sequence[Row], trajectory: TrajectoryFn, meta: Mapping[str, Any], out_dir: str | Path
) -> list[Path]:
    """Write every figure the rows allow into ``out_dir``; returns the PNG paths written.

    A figure whose data is absent (no fixed cell, no VIP cell, no successful
    episode, a trajectory that cannot be read) is skipped, not an error.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    protocol = meta.get("protocol") if isinstance(meta.get("protocol"), Mapping) else {}
    order = {str(c.get("label")): i for i, c in enumerate(protocol.get("cells", []))}
    rows = sorted(rows, key=lambda r: order.get(str(r.get("cell")), len(order)))  # cells in the protocol's order
    colors = planner_colors(list(dict.fromkeys(r["planner"] for r in rows)))
    title = str(meta.get("protocol", {}).get("name", "")) if isinstance(meta.get("protocol"), Mapping) else ""
    paths: list[Path] = []
    fixed = [r for r in rows if r.get("fixed")]
    for cell, group in group_rows(fixed, ("cell",)).items():
        paths += _save(_trajectories_figure(cell[0], group, trajectory, colors), out / f"traj_{_slug(cell[0])}.png")
    quantitative = [r for r in rows if not r.get("fixed")] or rows
    paths += _save(_outcomes_figure(quantitative, title), out / "outcomes.png")
    paths += _save(_efficiency_figure(quantitative, title), out / "efficiency.png")
    vip_rows = [r for r in rows if r.get("task") in ("guiding", "following")]
    for cell, group in group_rows(vip_rows, ("cell",)).items():
        paths += _save(_vip_figure(cell[0], group, trajectory, colors), out / f"vip_{_slug(cell[0])}.png")
    return paths


# ------------------------------------------------------------------ helpers
def _slug(text: Any) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_") or "cell"


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure | None, path: Path) -> list[Path]:
    if fig is None:
        return []
    fig.savefig(path)
    return [path]


def _load(trajectory: TrajectoryFn, key: str) -> Mapping[str, np.ndarray] | None:
    """The stored trajectory of ``key``, ``None`` (logged) when it cannot be read."""
    try:
        traj = trajectory(key)
    except Exception as err:  # a missing trajectory skips one curve, not the report
        log.warning("no trajectory for %s: %s: %s", key, type(err).__name__, err)
        return None
    return traj if traj is not None and len(traj.get("t", ())) else None


def _examples(group: Sequence[Row]) -> dict[str, Row]:
    """One row per planner: the lowest episode index every planner ran (same scenario), else each one's first."""
    by_planner = group_rows(group, ("planner",))
    episodes = [{r.get("episode") for r in g} for g in by_planner.values()]
    shared = sorted(set.intersection(*episodes), key=_episode_order) if episodes else []
    out = {}
    for (planner,), g in by_planner.items():
        pick = [r for r in g if shared and r.get("episode") == shared[0]]
        out[planner] = (pick or sorted(g, key=lambda r: _episode_order(r.get("episode"))))[0]
    return out


def _episode_order(episode: Any) -> tuple[int, float, str]:
    """Episodes sort numerically, anything else after them by its text."""
    try:
        return 0, float(episode), ""
    except (TypeError, ValueError):
        return 1, 0.0, str(episode)


def _episode_names(rows: Sequence[Row]) -> tuple[str, list[str]]:
    """How a figure of one episode per planner names them: ``(title, suffixes)``. One episode shared by all
    (the same scenario) goes into the title, ``"episode 0, seed 123"``, and the suffixes are empty; else each
    planner's goes into its legend entry (``", episode 3"``) and the title says so."""
    episodes = [(r.get("episode"), r.get("seed")) for r in rows]
    if len(set(episodes)) == 1:
        return f"episode {episodes[0][0]}, seed {episodes[0][1]}", ["" for _ in rows]
    return "each planner's first episode", [f", episode {e}, seed {seed}" for e, seed in episodes]


def _draw_map(ax: Axes, row: Row) -> None:
    """The map of a stored episode (a generated floor is rebuilt from the episode's seed)."""
    try:
        draw_map(ax, scenarios.scenario_map(row.get("map", "open"), int(row.get("seed") or 0)), show_grid=True)
    except Exception as err:  # a map that cannot be loaded leaves the paths on a blank axes
        log.warning("map %r not drawn: %s", row.get("map"), err)
        ax.set_aspect("equal")


def _speed(xy: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Speed [m/s] at each row from the positions (0 at row 0)."""
    dt = np.diff(t)
    v = np.hypot(*np.diff(xy, axis=0).T) / np.where(dt > 0, dt, np.nan)
    return np.concatenate([[0.0], v])


def _panels(n: int, width: float, height: float) -> tuple[Figure, list[Axes]]:
    """A figure of ``n`` panels in rows of at most three, each ``width`` × ``height`` inches; no empty panel shown."""
    cols = min(3, max(n, 1))
    rows = math.ceil(n / cols)
    fig = _figure(width * cols + 1.5, height * rows + 0.5)
    grid = fig.subplots(rows, cols, squeeze=False)
    axes = [ax for row in grid for ax in row]
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


# ------------------------------------------------------------------ Fig. 3
def _trajectories_figure(cell: Any, group: Sequence[Row], trajectory: TrajectoryFn, colors: dict) -> Figure | None:
    """All planners' trajectories of one fixed cell over its map; pedestrians from the first planner's episode."""
    examples = {p: (r, _load(trajectory, r["key"])) for p, r in _examples(group).items()}
    examples = {p: (r, t) for p, (r, t) in examples.items() if t is not None}
    if not examples:
        return None
    fig = _figure(7.0, 6.2)
    ax = fig.add_subplot()
    first_row = next(iter(examples.values()))[0]
    _draw_map(ax, first_row)
    peds_traj = next(iter(examples.values()))[1]
    peds, t0 = np.asarray(peds_traj["peds"]), np.asarray(peds_traj["t"])
    for i in range(peds.shape[1]):
        path = peds[:, i]
        ax.plot(*path.T, color="0.45", lw=0.6, zorder=3)
        ax.annotate(f"{t0[0]:.0f}", path[0], fontsize=5, color="0.3", zorder=4)
        ax.annotate(f"{t0[-1]:.0f}", path[-1], fontsize=5, color="0.3", zorder=4)
        ax.plot(*path[-1], "o", ms=2, color="0.45", zorder=3)
    episode, suffixes = _episode_names([row for row, _ in examples.values()])
    for (planner, (row, traj)), suffix in zip(examples.items(), suffixes, strict=True):
        xy, t = np.asarray(traj["robot"])[:, :2], np.asarray(traj["t"])
        c = colors[planner]
        label = f"{planner} ({row.get('outcome')}, {t[-1] - t[0]:.1f} s{suffix})"
        ax.plot(*xy.T, color=c, lw=1.4, zorder=5, label=label)
        marks = np.flatnonzero(np.diff(np.floor((t - t[0]) / _MARK_EVERY + 1e-9), prepend=-1) > 0)
        ax.plot(*xy[marks].T, "o", ms=2.2, color=c, zorder=6)
        if row.get("outcome") == "collision":
            ax.plot(*xy[-1], "x", ms=8, mew=2, color=c, zorder=7)
    start = np.asarray(peds_traj.get("start", np.asarray(peds_traj["robot"])[0]))[:2]
    goal = np.asarray(peds_traj["goal"])[:2]
    ax.plot(*start, "s", ms=8, color="k", mfc="w", zorder=8, label="start")
    ax.plot(*goal, "*", ms=13, color="gold", mec="k", zorder=8, label="goal")
    ax.set_title(
        f"{cell}, {episode}: trajectories\n(dots every {_MARK_EVERY:g} s; pedestrians: start/end time [s], "
        "those of the first planner's episode)",
        fontsize=9,
    )
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return fig


def _outcomes_figure(rows: Sequence[Row], title: str) -> Figure | None:
    """One panel per cell: a stacked bar of outcome shares for each planner the cell ran, n beside it."""
    if not rows:
        return None
    summary = summarize(rows, by=("cell", "planner"), metrics=())
    cells = list(dict.fromkeys(s["cell"] for s in summary))
    most = max(sum(s["cell"] == c for s in summary) for c in cells)
    fig, axes = _panels(len(cells), 3.6, 0.45 + 0.32 * most)
    for ax, cell in zip(axes, cells, strict=True):
        mine = [s for s in summary if s["cell"] == cell]
        y = np.arange(len(mine))[::-1]
        left = np.zeros(len(mine))
        for o in _PLOTTED_OUTCOMES:
            rates = np.array([s[f"{o}_rate"] for s in mine])
            ax.barh(y, rates, left=left, color=OUTCOME_COLORS[o], height=0.7)
            left += rates
        ax.set_yticks(y, [f"{s['planner']} (n={s['n']})" for s in mine], fontsize=8)
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.6, len(mine) - 0.4)
        ax.set_title(str(cell), fontsize=10)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_xlabel("share of episodes", fontsize=8)
    handles = [Patch(color=OUTCOME_COLORS[o], label=o) for o in _PLOTTED_OUTCOMES]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    fig.suptitle(f"{title} outcomes per cell and planner".strip(), fontsize=11)
    return fig


def _efficiency_figure(rows: Sequence[Row], title: str) -> Figure | None:
    """Heat-map tables (planner × cell) of distance travelled and time to goal, means over the successes.

    Each square shows the mean and the number of successful episodes; a planner a cell did not run, or
    that never succeeded there, is a blank square marked "–".
    """
    successes = [r for r in rows if r.get("outcome") == "success"]
    if not successes:
        return None
    summary = {
        (s["planner"], s["cell"]): s
        for s in summarize(successes, by=("planner", "cell"), metrics=("path_length", "time_to_goal"))
    }
    cells = list(dict.fromkeys(r["cell"] for r in rows))
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    fig = _figure(3.5 + 1.0 * len(cells), 2 * (1.1 + 0.4 * len(planners)) + 0.4)
    cmap = colormaps["viridis_r"].with_extremes(bad="0.92")
    for ax, (metric, label) in zip(fig.subplots(2, 1), _EFFICIENCY, strict=True):
        values = np.array([[summary.get((p, c), {}).get(metric, np.nan) for c in cells] for p in planners])
        finite = values[np.isfinite(values)]
        norm = Normalize(finite.min(), finite.max()) if finite.size else Normalize(0.0, 1.0)
        image = ax.imshow(np.ma.masked_invalid(values), cmap=cmap, norm=norm, aspect="auto")
        for i, p in enumerate(planners):
            for j, c in enumerate(cells):
                v = values[i, j]
                n = summary.get((p, c), {}).get("n", 0)
                text = "–" if not np.isfinite(v) else f"{v:.1f} (n={n})"
                ax.text(j, i, text, ha="center", va="center", fontsize=7, color="w" if norm(v) > 0.5 else "k")
        ax.set_xticks(range(len(cells)), [str(c) for c in cells], fontsize=8)
        ax.set_yticks(range(len(planners)), planners, fontsize=8)
        ax.set_title(f"{label}, lower is better", fontsize=9)
        bar = fig.colorbar(image, ax=ax, shrink=0.9, pad=0.01)
        bar.set_label(f"{label}\nlower is better", fontsize=8)
        bar.ax.tick_params(labelsize=7)
    fig.suptitle(
        f"{title} successful episodes: mean per planner and cell (n successes), one colour scale per metric".strip(),
        fontsize=10,
    )
    return fig


# ------------------------------------------------------------------ Fig. 4
def _vip_figure(cell: Any, group: Sequence[Row], trajectory: TrajectoryFn, colors: dict) -> Figure | None:
    """One example episode per planner: robot and VIP paths, distance and speeds over time, task start marked.

    The title names the episode; the planners (colour, outcome) are one legend below the panels, the line
    styles and thresholds small legends in their panels.
    """
    examples = {p: (r, _load(trajectory, r["key"])) for p, r in _examples(group).items()}
    examples = {p: (r, t) for p, (r, t) in examples.items() if t is not None and "vip" in t}
    if not examples:
        return None
    fig = _figure(13.0, 4.6)
    ax_path, ax_dist, ax_speed = fig.subplots(1, 3, width_ratios=(1.1, 1, 1))
    _draw_map(ax_path, next(iter(examples.values()))[0])
    episode, suffixes = _episode_names([row for row, _ in examples.values()])
    planner_handles = []
    for (planner, (row, traj)), suffix in zip(examples.items(), suffixes, strict=True):
        c = colors[planner]
        t = np.asarray(traj["t"])
        xy, vip = np.asarray(traj["robot"])[:, :2], np.asarray(traj["vip"])
        phase = task_phase(traj)
        ax_path.plot(*xy.T, color=c, lw=1.3)
        ax_path.plot(*vip.T, color=c, lw=1.0, ls="--")
        ax_path.plot(*vip[0], "o", color=c, mec="k", ms=5)
        ax_path.plot(*np.asarray(traj["goal"])[:2], "*", ms=12, color="gold", mec="k")
        ax_dist.plot(t, np.hypot(*(vip - xy).T), color=c, lw=1.1)
        ax_speed.plot(t, _speed(xy, t), color=c, lw=1.0)
        ax_speed.plot(t, _speed(vip, t), color=c, lw=0.8, ls="--")
        if phase is not None:
            for ax in (ax_dist, ax_speed):
                ax.axvline(t[phase.start], color=c, lw=0.8, ls=":")
            ax_path.plot(*xy[phase.start], "D", color=c, mec="k", ms=5)
        planner_handles.append(Line2D([], [], color=c, lw=2, label=f"{planner} ({row.get('outcome')}{suffix})"))
    task = next(iter(examples.values()))[0].get("task")
    if task == "guiding":
        ax_dist.axhline(_CONFIG.keep_distance, color="0.3", lw=0.8, ls="-.", label=f"{_CONFIG.keep_distance:g} m keep")
    ax_dist.axhline(_CONFIG.start_distance, color="k", lw=0.8, ls="--", label=f"{_CONFIG.start_distance:g} m reach")
    hi = VIP_BAND.get(task, (0.0, _CONFIG.start_distance))[1]
    if hi != _CONFIG.start_distance:
        ax_dist.axhline(hi, color="0.3", lw=0.8, ls=":", label=f"{hi:g} m band")
    ax_path.set_title("paths: robot (solid), VIP (dashed, ● start), ◆ task start, ★ goal", fontsize=8)
    ax_dist.set(xlabel="t [s]", ylabel="robot–VIP distance [m]")
    ax_speed.set(xlabel="t [s]", ylabel="speed [m/s]")
    ax_dist.set_title("distance over time (dotted: task start)", fontsize=8)
    ax_speed.set_title("speeds over time (dotted: task start)", fontsize=8)
    for ax in (ax_dist, ax_speed):
        ax.xaxis.label.set_fontsize(8)
        ax.yaxis.label.set_fontsize(8)
        ax.tick_params(labelsize=7)
        ax.set_ylim(bottom=0)
    ax_dist.legend(fontsize=6, loc="upper right")
    styles = [Line2D([], [], color="k", lw=1.0, label="robot"), Line2D([], [], color="k", lw=0.8, ls="--", label="VIP")]
    ax_speed.legend(handles=styles, fontsize=6, loc="upper right")
    fig.legend(handles=planner_handles, loc="outside lower center", ncols=min(len(planner_handles), 5), fontsize=7)
    named = str(cell) if str(cell) == task else f"{cell} ({task})"
    fig.suptitle(f"{named}, {episode}: one episode per planner", fontsize=10)
    return fig
