"""Figures of docs/crowd.md: a situation the semantic observation resolves and a plain one cannot; indoor floors.

    .venv/bin/python docs/figures/crowd_figures.py   # writes semantic_encounter.png and indoor_floors.png here

Two walkers start on the same collision course with a robot that waits in
their way; one walks (``WALKING``), one talks while it walks
(``TALKING_AND_WALKING``). Until the first one notices the robot their
positions and velocities are identical, so an observation of positions and
velocities alone (the ``raw`` agent's) cannot tell them apart; the social
state in the semantic observation does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from hybridnav import scenarios
from hybridnav.sim import maps
from hybridnav.sim.awareness import AwarenessConfig
from hybridnav.sim.pedestrians import Pedestrians, PedType, SocialState
from hybridnav.sim.render import draw_map
from hybridnav.sim.world import World, WorldConfig

OUT = Path(__file__).with_name("semantic_encounter.png")
FLOORS = Path(__file__).with_name("indoor_floors.png")
ROOM = maps.open_room(20.0, 10.0)
ROBOT = (10.0, 5.0, np.pi)
OFFSET = 0.15  # [m] the walker's course passes this far beside the robot's centre


def encounter(state: SocialState) -> tuple[np.ndarray, float | None, float]:
    """Track of the walker, when it noticed the robot [s], and its least surface gap to the robot [m]."""
    peds = Pedestrians.create([[2.0, 5.0 + OFFSET]], [0.3], [PedType.ADULT], [state], goal=[[18.0, 5.0 + OFFSET]])
    config = WorldConfig(awareness=AwarenessConfig(delay_spread=0.0))
    w = World(ROOM, ROBOT, peds, np.random.default_rng(0), config)
    track, noticed, gap = [], None, np.inf
    for _ in range(450):
        w.step(0.0, 0.0)
        track.append(w.peds.pos[0].copy())
        if noticed is None and w.awareness.noticed[0]:
            noticed = w.time
        gap = min(gap, w.clearances()[0])
        if w.collision is not None:
            break
    return np.array(track), noticed, gap


def main() -> None:
    fig = Figure(figsize=(9.0, 3.6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.add_patch(Circle(ROBOT[:2], 0.3, color="tab:red", zorder=3, label="robot (waiting)"))
    for state, colour in ((SocialState.WALKING, "tab:blue"), (SocialState.TALKING_AND_WALKING, "tab:orange")):
        track, noticed, gap = encounter(state)
        label = state.name.lower().replace("_", " ")
        note = f"noticed at t = {noticed:.1f} s" if noticed is not None else "never noticed"
        outcome = "walks into the robot" if gap < 0 else f"passes {gap:.2f} m clear"
        ax.plot(track[:, 0], track[:, 1], color=colour, lw=2, label=f"{label}: {note}, {outcome}")
        if noticed is not None:
            k = round(noticed / 0.1) - 1
            ax.plot(*track[k], "o", color=colour, ms=7, mfc="white", zorder=4)
    ax.annotate(
        "identical positions and velocities\nuntil the walker notices the robot",
        (5.0, 5.35),
        (2.2, 7.6),
        arrowprops={"arrowstyle": "->"},
        fontsize=8,
    )
    ax.set_xlim(1.5, 13.0)
    ax.set_ylim(3.0, 9.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Aware crowd: the same collision course, two social states (o: the moment it notices)", fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(OUT, dpi=120)
    print(f"wrote {OUT}")
    floors()


def floors() -> None:
    """The floors of the first eight seeds of an ``indoor`` scenario, with its start (o) and goal (*)."""
    fig = Figure(figsize=(12.0, 6.4), constrained_layout=True)
    FigureCanvasAgg(fig)
    for k, ax in enumerate(fig.subplots(2, 4).ravel()):
        sc = scenarios.make("crowd", seed=k, n_pedestrians=15, map="indoor")
        draw_map(ax, sc.map, show_grid=False)
        ax.plot(*sc.start[:2], "o", color="tab:red")
        ax.plot(*sc.goal, "*", color="tab:green", ms=12)
        ax.set_title(f"seed {k}: {sc.map.name}", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.set_xlabel("")
        ax.set_ylabel("")
    fig.savefig(FLOORS, dpi=90)
    print(f"wrote {FLOORS}")


if __name__ == "__main__":
    main()
