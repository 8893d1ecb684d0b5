"""Tests for hybridnav.sim.render: frames, drawing, PNG and GIF files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from PIL import Image

from hybridnav import scenarios
from hybridnav.sim import catalog, maps, render
from hybridnav.sim.pedestrians import Pedestrians, PedType, SocialState
from hybridnav.sim.rosmap import write_ros_map
from hybridnav.sim.world import World

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def axes() -> Axes:
    fig = Figure(figsize=(4, 4), dpi=50)
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def episode(n_frames: int, name: str = "crowd", **params: object) -> tuple[maps.Map, list[render.Frame]]:
    """Frames of a small scenario with the robot driving straight."""
    sc = scenarios.make(name, seed=0, n_pedestrians=6, **params)
    world = sc.build_world()
    frames = [render.Frame.from_world(world, goal=sc.goal)]
    for _ in range(n_frames - 1):
        world.step(0.2, 0.3)
        frames.append(render.Frame.from_world(world, goal=sc.goal))
    return sc.map, frames


def test_frame_is_a_copy_of_the_world():
    sc = scenarios.make("random", seed=1, n_pedestrians=4)
    world = sc.build_world()
    frame = render.Frame.from_world(world, goal=sc.goal, vip=2)
    pos = frame.ped_pos.copy()
    world.step(0.2, 0.0)
    np.testing.assert_array_equal(frame.ped_pos, pos)
    assert frame.ped_pos.shape == (4, 2)
    assert frame.robot_pose.shape == (3,)
    np.testing.assert_array_equal(frame.ped_safety, world.peds.safety_distance)
    assert frame.scan is not None and frame.scan.shape == frame.scan_angles.shape == (world.config.lidar.n_beams,)
    assert frame.vip == 2
    assert render.Frame.from_world(world, with_scan=False).scan is None


def test_frame_rejects_a_vip_outside_the_crowd():
    world = scenarios.make("random", seed=0, n_pedestrians=3).build_world()
    with pytest.raises(ValueError, match="vip"):
        render.Frame.from_world(world, vip=3)


def test_draw_frame_of_a_real_world_with_trails_vip_and_subgoal():
    the_map, frames = episode(5, map="station")
    frame = dataclasses.replace(frames[-1], vip=0, subgoal=np.array([5.0, 5.0]))
    ax = axes()
    artists = render.draw_frame(ax, the_map, frame, trails=frames)
    ax.figure.canvas.draw()
    assert artists
    assert ax.get_aspect() == 1.0
    xmin, ymin, xmax, ymax = the_map.bounds
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= xmin and x1 >= xmax and y0 <= ymin and y1 >= ymax
    labels = {t.get_text() for t in ax.texts}
    assert "VIP" in labels
    assert labels >= {render.STATE_LABELS[SocialState(int(s))] for s in frame.ped_state}
    legend = {t.get_text() for t in ax.get_legend().get_texts()}
    assert {PedType(int(k)).name.lower() for k in frame.ped_kind} <= legend


def test_lidar_draws_hit_points_only():
    """In a 20 m room a robot in the middle sees nothing within 8 m except one pedestrian."""
    peds = Pedestrians.create([[12.0, 10.0]], speed=[0.0], kind=[PedType.ADULT], state=[SocialState.WAITING])
    world = World(maps.open_room(20, 20), (10.0, 10.0, 0.0), peds, np.random.default_rng(0))
    frame = render.Frame.from_world(world)
    n_hits = int(np.sum(frame.scan < frame.range_max))
    assert 0 < n_hits < 40
    ax = axes()
    render.draw_frame(ax, world.map, frame)
    points = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert len(points) == 1 and len(points[0].get_offsets()) == n_hits


def test_ros_map_with_occupancy_grid(tmp_path: Path):
    solid = np.zeros((40, 50), dtype=bool)
    solid[[0, -1], :] = solid[:, [0, -1]] = True
    solid[15:25, 20:30] = True
    the_map = catalog.get(write_ros_map(tmp_path / "room.yaml", solid, 0.1))
    world = World(the_map, (1.0, 1.0, 0.0), Pedestrians.empty(), np.random.default_rng(0))
    ax = axes()
    render.draw_frame(ax, the_map, render.Frame.from_world(world))
    assert len(ax.images) == 1
    ax2 = axes()
    render.draw_frame(ax2, the_map, render.Frame.from_world(world), show_grid=False)
    assert len(ax2.images) == 0


def test_save_png_writes_a_png(tmp_path: Path):
    the_map, frames = episode(4)
    path = render.save_png(the_map, frames[-1], tmp_path / "frame.png", trails=frames)
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 1000
    with Image.open(path) as im:
        assert im.size[0] > 100 and im.size[1] > 100


def test_save_png_needs_a_png_suffix(tmp_path: Path):
    the_map, frames = episode(1)
    with pytest.raises(ValueError, match=r"\.png"):
        render.save_png(the_map, frames[0], tmp_path / "frame.jpg")


@pytest.mark.parametrize(("n_frames", "stride", "expected"), [(6, 1, 6), (11, 3, 5), (10, 3, 4)])
def test_save_animation_writes_a_gif_with_every_stride_th_frame_and_the_last(
    tmp_path: Path, n_frames: int, stride: int, expected: int
):
    the_map, frames = episode(n_frames)
    path = render.save_animation(the_map, frames, tmp_path / "ep.gif", fps=5, trail=3, stride=stride)
    with Image.open(path) as im:
        assert im.n_frames == expected
        assert im.info["duration"] == 200  # [ms] at 5 fps


def test_save_animation_frames_match_save_png(tmp_path: Path):
    """The animation draws the static part once; its last frame looks like save_png's (GIF palette aside)."""
    the_map, frames = episode(3)
    render.save_animation(the_map, frames, tmp_path / "ep.gif", trail=0, dpi=80)
    render.save_png(the_map, frames[-1], tmp_path / "last.png", dpi=80)
    with Image.open(tmp_path / "ep.gif") as gif, Image.open(tmp_path / "last.png") as png:
        gif.seek(gif.n_frames - 1)
        a = np.asarray(gif.convert("RGB"), dtype=float)
        b = np.asarray(png.convert("RGB"), dtype=float)
    assert a.shape == b.shape
    # Palette rounding aside, almost no pixel differs (two consecutive steps differ in ~0.4 %).
    assert np.mean(np.abs(a - b).max(axis=-1) > 30) < 1e-3


def test_unknown_suffix_is_a_clear_error(tmp_path: Path):
    the_map, frames = episode(2)
    with pytest.raises(ValueError, match=r"unknown file type '\.avi'; allowed: \.gif, \.mp4, \.png"):
        render.save_animation(the_map, frames, tmp_path / "ep.avi")
    with pytest.raises(ValueError, match="save_png"):
        render.save_animation(the_map, frames, tmp_path / "ep.png")
    assert not (tmp_path / "ep.avi").exists()


def test_mp4_without_ffmpeg_suggests_gif(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(render, "_ffmpeg", lambda: None)
    the_map, frames = episode(2)
    with pytest.raises(RuntimeError, match=r"ffmpeg.*\.gif"):
        render.save_animation(the_map, frames, tmp_path / "ep.mp4")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"fps": 0}, "fps"), ({"trail": -1}, "trail"), ({"stride": 0}, "stride"), ({"colour": "x"}, "colour")],
)
def test_save_animation_rejects_bad_arguments(tmp_path: Path, kwargs: dict, match: str):
    the_map, frames = episode(2)
    with pytest.raises((ValueError, TypeError), match=match):
        render.save_animation(the_map, frames, tmp_path / "ep.gif", **kwargs)
    with pytest.raises(ValueError, match="empty"):
        render.save_animation(the_map, [], tmp_path / "ep.gif")


@pytest.mark.skipif(render._ffmpeg() is None, reason="ffmpeg is not installed")
def test_save_animation_writes_an_mp4(tmp_path: Path):
    the_map, frames = episode(4)
    path = render.save_animation(the_map, frames, tmp_path / "ep.mp4", trail=2)
    assert path.stat().st_size > 1000
