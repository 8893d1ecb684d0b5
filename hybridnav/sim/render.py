"""Drawing the world: single frames (PNG) and animations (GIF, MP4) with matplotlib.

A :class:`Frame` is a copy of what is drawn at one step, so an episode can
be recorded cheaply while it runs and drawn afterwards. :func:`draw_frame`
draws one onto any matplotlib ``Axes``; :func:`save_png` and
:func:`save_animation` make their own figures (``matplotlib.figure.Figure``
with an Agg canvas, so no global backend is selected).

This is the only module of :mod:`hybridnav.sim` that imports matplotlib.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from PIL import Image
from tqdm import tqdm

from hybridnav.sim.maps import Map
from hybridnav.sim.pedestrians import PedType, SocialState
from hybridnav.sim.world import World

__all__ = [
    "ANIMATION_FORMATS",
    "STATE_LABELS",
    "TYPE_COLORS",
    "Frame",
    "check_output",
    "draw_frame",
    "draw_map",
    "frames_from_trajectory",
    "save_animation",
    "save_png",
]

TYPE_COLORS = {
    PedType.ADULT: "tab:blue",
    PedType.CHILD: "tab:orange",
    PedType.ELDER: "tab:purple",
    PedType.FORKLIFT: "tab:brown",
    PedType.SERVICEROBOT: "tab:olive",
    PedType.RANDOMROBOT: "tab:cyan",
}
"""Fill colour of each pedestrian type."""

STATE_LABELS = {
    SocialState.WALKING: "walk",
    SocialState.GROUP_WALKING: "group",
    SocialState.TALKING: "talk",
    SocialState.RUNNING: "run",
    SocialState.WAITING: "wait",
    SocialState.DRIVING: "drive",
    SocialState.LISTENING: "listen",
    SocialState.TELLING_STORY: "story",
    SocialState.GROUP_TALKING: "g-talk",
    SocialState.TALKING_AND_WALKING: "talk-walk",
    SocialState.REQUESTING_GUIDE: "req-guide",
    SocialState.FOLLOWING_GUIDE: "follow",
    SocialState.REQUESTING_FOLLOWER: "req-follow",
    SocialState.GUIDE_TO_GOAL: "guide",
    SocialState.CLEARING_GOAL: "clear",
}
"""Short text label of each social state."""

ANIMATION_FORMATS = (".gif", ".mp4")
"""File suffixes :func:`save_animation` writes."""

_ROBOT_COLOR = "tab:red"
_STATIC_COLOR = "0.55"  # grey of solid obstacles
_WIDTH_IN = 6.0  # [in] figure width
_DPI = 80


@dataclass(frozen=True, eq=False)
class Frame:
    """What is drawn at one step (arrays are copies, never views of the world).

    Attributes:
        time: simulated time [s].
        robot_pose: ``(3,)`` robot ``(x, y, theta)`` [m, m, rad].
        robot_radius: [m].
        ped_pos: ``(N, 2)`` pedestrian positions [m].
        ped_radius: ``(N,)`` body radii [m].
        ped_kind: ``(N,)`` :class:`PedType` values.
        ped_state: ``(N,)`` :class:`SocialState` values.
        ped_safety: ``(N,)`` safety distances [m].
        scan: ``(B,)`` lidar ranges [m], or ``None`` (not drawn).
        scan_angles: ``(B,)`` beam angles relative to the heading [rad], or ``None``.
        range_max: lidar range [m]; beams at it hit nothing and are not drawn.
        goal: ``(2,)`` the robot's goal [m], or ``None``.
        subgoal: ``(2,)`` an intermediate goal [m] (a planner's), or ``None``.
        vip: row of the task's VIP pedestrian, or ``None``.
    """

    time: float
    robot_pose: np.ndarray
    robot_radius: float
    ped_pos: np.ndarray
    ped_radius: np.ndarray
    ped_kind: np.ndarray
    ped_state: np.ndarray
    ped_safety: np.ndarray
    scan: np.ndarray | None = None
    scan_angles: np.ndarray | None = None
    range_max: float = math.inf
    goal: np.ndarray | None = None
    subgoal: np.ndarray | None = None
    vip: int | None = None

    @classmethod
    def from_world(
        cls,
        world: World,
        goal: np.ndarray | Sequence[float] | None = None,
        subgoal: np.ndarray | Sequence[float] | None = None,
        vip: int | None = None,
        with_scan: bool = True,
    ) -> Frame:
        """Snapshot of ``world`` now; ``with_scan`` includes the lidar (computes the scan if needed)."""
        p, lidar = world.peds, world.config.lidar
        if vip is not None and not 0 <= vip < len(p):
            raise ValueError(f"Frame.vip must be a pedestrian row in 0..{len(p) - 1}, got {vip}")
        return cls(
            time=float(world.time),
            robot_pose=world.robot.pose,
            robot_radius=float(world.config.robot.radius),
            ped_pos=p.pos.copy(),
            ped_radius=p.radius.copy(),
            ped_kind=p.kind.copy(),
            ped_state=p.state.copy(),
            ped_safety=p.safety_distance.copy(),
            scan=world.scan().copy() if with_scan else None,
            scan_angles=lidar.angles if with_scan else None,
            range_max=float(lidar.range_max),
            goal=None if goal is None else np.array(goal, dtype=float).reshape(2),
            subgoal=None if subgoal is None else np.array(subgoal, dtype=float).reshape(2),
            vip=vip,
        )


def frames_from_trajectory(trajectory: Mapping[str, np.ndarray], robot_radius: float) -> list[Frame]:
    """The frames of a recorded episode (``EpisodeResult.trajectory``, or one read from a results store).

    ``robot_radius`` [m] is not recorded; nor is the lidar, so these frames have no scan. The VIP, when the
    task has one, is the pedestrian at the VIP's recorded start position.
    """
    t, robot, peds = (np.asarray(trajectory[k]) for k in ("t", "robot", "peds"))
    vip = None
    if "vip" in trajectory and peds.shape[1]:
        vip = int(np.argmin(np.hypot(*(peds[0] - np.asarray(trajectory["vip"])[0]).T)))
    goal, subgoal = np.asarray(trajectory["goal"], dtype=float)[:2], trajectory.get("subgoal")
    return [
        Frame(
            time=float(t[k]),
            robot_pose=robot[k].astype(float),
            robot_radius=float(robot_radius),
            ped_pos=peds[k],
            ped_radius=np.asarray(trajectory["ped_radius"]),
            ped_kind=np.asarray(trajectory["ped_kind"]),
            ped_state=np.asarray(trajectory["ped_state"])[k],
            ped_safety=np.asarray(trajectory["ped_safety"])[k],
            goal=goal,
            subgoal=None if subgoal is None else np.asarray(subgoal, dtype=float)[k],
            vip=vip,
        )
        for k in range(len(t))
    ]


# ------------------------------------------------------------------ drawing
def _set_view(ax: Axes, map: Map) -> None:
    """Map bounds with a small margin, equal aspect."""
    xmin, ymin, xmax, ymax = map.bounds
    margin = 0.02 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - margin, xmax + margin)
    ax.set_ylim(ymin - margin, ymax + margin)
    ax.set_aspect("equal")


def draw_map(ax: Axes, map: Map, show_grid: bool = True) -> None:
    """Static part: occupancy grid (ROS maps, if ``show_grid``), solids in grey, walls; equal aspect, map bounds."""
    if show_grid and map.grid is not None:
        g = map.grid
        h, w = g.solid.shape
        extent = (g.origin[0], g.origin[0] + w * g.resolution, g.origin[1], g.origin[1] + h * g.resolution)
        ax.imshow(
            g.solid, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=2.5, interpolation="nearest", zorder=0
        )
    for poly in map.polygons:
        ax.add_patch(Polygon(poly, closed=True, facecolor=_STATIC_COLOR, edgecolor="none", zorder=1))
    if len(map.circles):
        pillars = [Circle((x, y), r) for x, y, r in map.circles]
        ax.add_collection(PatchCollection(pillars, facecolor=_STATIC_COLOR, edgecolor="0.2", linewidth=0.8, zorder=1))
    if len(map.segments):
        ax.add_collection(LineCollection(map.segments.reshape(-1, 2, 2), colors="k", linewidths=1.5, zorder=2))
    _set_view(ax, map)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.tick_params(labelsize=7)


def _legend(ax: Axes, frame: Frame) -> None:
    """Legend of the pedestrian types present, the robot and the goal, below the axes."""
    kinds = sorted({int(k) for k in frame.ped_kind})
    handles = [
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            ms=7,
            mfc=TYPE_COLORS[PedType(k)],
            mec="k",
            mew=0.5,
            label=PedType(k).name.lower(),
        )
        for k in kinds
    ]
    handles.append(Line2D([], [], ls="", marker="o", ms=8, mfc=_ROBOT_COLOR, mec="k", label="robot"))
    if frame.goal is not None:
        handles.append(Line2D([], [], ls="", marker="*", ms=11, mfc="gold", mec="k", label="goal"))
    handles.append(Line2D([], [], ls="--", lw=0.8, color="0.3", label="safety distance"))
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.09),
        ncol=min(len(handles), 4),
        fontsize=7,
        frameon=False,
        handletextpad=0.3,
        columnspacing=1.0,
    )


def _trail_lines(trails: Sequence[Frame], n_peds: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Robot trail ``(K, 2)`` and pedestrian trails ``(N, K, 2)`` (frames with another crowd size are skipped)."""
    robot = np.array([f.robot_pose[:2] for f in trails])
    same = [f.ped_pos for f in trails if len(f.ped_pos) == n_peds]
    peds = np.stack(same, axis=1) if n_peds and len(same) >= 2 else None
    return robot, peds


def _draw_dynamic(ax: Axes, frame: Frame, trails: Sequence[Frame] | None, state_labels: bool) -> list[Artist]:
    """Everything that moves; returns the artists added (so an animation can remove them)."""
    out: list[Artist] = []
    x, y, theta = (float(c) for c in frame.robot_pose)
    colors = [TYPE_COLORS[PedType(int(k))] for k in frame.ped_kind]

    if trails:
        robot_trail, ped_trails = _trail_lines(trails, len(frame.ped_pos))
        if ped_trails is not None:
            out.append(
                ax.add_collection(LineCollection(ped_trails, colors=colors, linewidths=1.0, alpha=0.45, zorder=3))
            )
        if len(robot_trail) >= 2:
            out += ax.plot(robot_trail[:, 0], robot_trail[:, 1], color="darkred", lw=1.5, alpha=0.8, zorder=4.5)

    if frame.scan is not None and frame.scan_angles is not None:
        hit = frame.scan < frame.range_max - 1e-6
        if hit.any():
            a = theta + frame.scan_angles[hit]
            r = frame.scan[hit]
            hx, hy = x + r * np.cos(a), y + r * np.sin(a)
            rays = np.stack([np.column_stack([np.full_like(hx, x), np.full_like(hy, y)]), np.column_stack([hx, hy])], 1)
            out.append(
                ax.add_collection(LineCollection(rays, colors=_ROBOT_COLOR, linewidths=0.3, alpha=0.1, zorder=3.5))
            )
            out.append(ax.scatter(hx, hy, s=1.5, c=_ROBOT_COLOR, linewidths=0, zorder=6))

    if len(frame.ped_pos):
        bodies = [Circle(tuple(p), r) for p, r in zip(frame.ped_pos, frame.ped_radius, strict=True)]
        safety = [Circle(tuple(p), s) for p, s in zip(frame.ped_pos, frame.ped_safety, strict=True)]
        out.append(
            ax.add_collection(
                PatchCollection(safety, facecolor="none", edgecolor=colors, linestyle="--", linewidth=0.6, zorder=4)
            )
        )
        out.append(ax.add_collection(PatchCollection(bodies, facecolor=colors, edgecolor="k", linewidth=0.5, zorder=5)))
        if state_labels:
            for p, r, s in zip(frame.ped_pos, frame.ped_radius, frame.ped_state, strict=True):
                out.append(
                    ax.text(
                        p[0],
                        p[1] + r + 0.1,
                        STATE_LABELS[SocialState(int(s))],
                        fontsize=6,
                        ha="center",
                        va="bottom",
                        zorder=8,
                        clip_on=True,
                    )
                )
        if frame.vip is not None:
            vp, vr = frame.ped_pos[frame.vip], frame.ped_radius[frame.vip]
            out.append(
                ax.add_patch(Circle(tuple(vp), vr + 0.12, fill=False, edgecolor="gold", linewidth=2.0, zorder=6))
            )
            out.append(
                ax.text(vp[0], vp[1] - vr - 0.15, "VIP", fontsize=7, fontweight="bold", ha="center", va="top", zorder=8)
            )

    rr = frame.robot_radius
    out.append(ax.add_patch(Circle((x, y), rr, facecolor=_ROBOT_COLOR, edgecolor="k", linewidth=0.8, zorder=7)))
    out += ax.plot(
        [x, x + 2.0 * rr * math.cos(theta)], [y, y + 2.0 * rr * math.sin(theta)], color="k", lw=1.5, zorder=7
    )

    if frame.goal is not None:
        out += ax.plot(*frame.goal, marker="*", ms=14, mfc="gold", mec="k", mew=0.8, ls="", zorder=7)
    if frame.subgoal is not None:
        out += ax.plot(*frame.subgoal, marker="X", ms=8, mfc="tab:green", mec="k", mew=0.5, ls="", zorder=7)
    return out


def draw_frame(
    ax: Axes,
    map: Map,
    frame: Frame,
    trails: Sequence[Frame] | None = None,
    legend: bool = True,
    state_labels: bool = True,
    show_grid: bool = True,
    title: str | None = None,
) -> list[Artist]:
    """Draw ``map`` and ``frame`` on ``ax``; ``trails`` are earlier frames (oldest first) drawn as paths.

    Walls are black lines, solids grey (a ROS map's occupancy grid too, if
    ``show_grid``); pedestrians are circles coloured by type with a dashed
    safety-distance circle and, if ``state_labels``, their social state as
    text; the robot is a red disc with a heading line, its lidar hits thin
    rays and dots; the goal a star, a subgoal a cross, the VIP ringed in
    gold. The axes' title is ``title`` (default: the map's name) and the time. Returns the artists of the
    moving parts.
    """
    draw_map(ax, map, show_grid=show_grid)
    if legend:
        _legend(ax, frame)
    ax.set_title(_title(title or map.name, frame), fontsize=9)
    return _draw_dynamic(ax, frame, trails, state_labels)


def _title(text: str, frame: Frame) -> str:
    return f"{text}   t = {frame.time:5.1f} s"


# ------------------------------------------------------------------ files
def _figure(map: Map, dpi: int) -> tuple[Figure, Axes]:
    """A figure ``_WIDTH_IN`` wide whose height follows the map's aspect (plus room for the legend)."""
    w, h = map.size
    axes_w = 0.84 * _WIDTH_IN
    axes_h = min(max(axes_w * h / w, 2.0), 7.0)
    bottom, top = 1.05, 0.35  # [in] legend and title
    height = axes_h + bottom + top
    height = 2 * round(height * dpi / 2) / dpi  # even pixel counts (h264)
    fig = Figure(figsize=(_WIDTH_IN, height), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.12, bottom / height, axes_w / _WIDTH_IN, axes_h / height))
    return fig, ax


def _ffmpeg() -> str | None:
    """Path of the ffmpeg executable (matplotlib's ``animation.ffmpeg_path`` setting), or ``None``."""
    return shutil.which(matplotlib.rcParams["animation.ffmpeg_path"])


def check_output(path: str | Path) -> str:
    """The format (``"gif"``, ``"mp4"`` or ``"png"``) of an output path, checked before any work is done.

    Raises ``ValueError`` for another suffix and ``RuntimeError`` for ``.mp4``
    when ffmpeg is not installed.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in (*ANIMATION_FORMATS, ".png"):
        raise ValueError(
            f"output {str(path)!r}: unknown file type {suffix or '(no suffix)'!r}; "
            f"allowed: {', '.join((*ANIMATION_FORMATS, '.png'))}"
        )
    if suffix == ".mp4" and _ffmpeg() is None:
        raise RuntimeError(
            f"output {str(path)!r}: writing .mp4 needs ffmpeg, which was not found on PATH; "
            "install ffmpeg or save as .gif instead"
        )
    return suffix[1:]


def save_png(
    map: Map, frame: Frame, path: str | Path, trails: Sequence[Frame] | None = None, dpi: int = 100, **draw_kwargs
) -> Path:
    """Draw one frame (see :func:`draw_frame`, which takes ``draw_kwargs``) into a PNG file; returns its path."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"save_png: path {str(path)!r} must end in .png")
    fig, ax = _figure(map, dpi)
    draw_frame(ax, map, frame, trails, **draw_kwargs)
    fig.savefig(path, dpi=dpi)
    return path


def save_animation(
    map: Map,
    frames: Sequence[Frame],
    path: str | Path,
    fps: float = 10.0,
    trail: int = 30,
    stride: int = 1,
    dpi: int = _DPI,
    progress: bool = False,
    **draw_kwargs,
) -> Path:
    """Write ``frames`` as a GIF (Pillow, one shared 256-colour palette) or an H.264 MP4 (ffmpeg), by ``path``'s suffix.

    Draws every ``stride``-th frame and the last one, each with a trail of
    the ``trail`` frames (steps) before it, at ``fps`` drawn frames per
    second; ``progress`` shows a tqdm bar. ``draw_kwargs`` go to
    :func:`draw_frame` (``state_labels``, ``show_grid``, ``legend``, ``title``).
    Returns the path.

    Raises:
        ValueError: unknown suffix, no frames, or a bad ``fps``/``trail``/``stride``.
        RuntimeError: ``.mp4`` without ffmpeg, or ffmpeg failed.
    """
    path = Path(path)
    fmt = check_output(path)
    if fmt == "png":
        raise ValueError(
            f"save_animation: path {str(path)!r}: use save_png for .png; allowed: {list(ANIMATION_FORMATS)}"
        )
    if not frames:
        raise ValueError("save_animation: frames must not be empty")
    if not fps > 0:
        raise ValueError(f"save_animation: fps must be > 0, got {fps}")
    if trail < 0:
        raise ValueError(f"save_animation: trail must be >= 0 frames, got {trail}")
    if stride < 1:
        raise ValueError(f"save_animation: stride must be >= 1, got {stride}")
    legend = draw_kwargs.pop("legend", True)
    show_grid = draw_kwargs.pop("show_grid", True)
    state_labels = draw_kwargs.pop("state_labels", True)
    title = draw_kwargs.pop("title", None) or map.name
    if draw_kwargs:
        raise TypeError(f"save_animation: unexpected keyword arguments {sorted(draw_kwargs)}")

    fig, ax = _figure(map, dpi)
    draw_map(ax, map, show_grid=show_grid)
    if legend:
        _legend(ax, frames[0])
    indices = list(range(0, len(frames), stride))
    if indices[-1] != len(frames) - 1:
        indices.append(len(frames) - 1)
    images = _blit(fig, ax, frames, indices, trail, state_labels, title)
    images = tqdm(images, total=len(indices), desc="render", unit="frame", disable=not progress)
    if fmt == "gif":
        _write_gif(path, images, fps)
    else:
        _write_mp4(path, images, fps)
    return path


def _blit(
    fig: Figure,
    ax: Axes,
    frames: Sequence[Frame],
    indices: Sequence[int],
    trail: int,
    state_labels: bool,
    title_text: str,
) -> Iterator[np.ndarray]:
    """RGB images ``(H, W, 3)`` of ``frames[indices]`` drawn over ``fig``'s static content.

    The static part (map, axes, legend) is drawn once and restored for every
    frame, over which only what moves is drawn: three to four times faster
    than drawing the whole figure each time.
    """
    canvas = fig.canvas
    title = ax.set_title("", fontsize=9)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for i in indices:
        frame = frames[i]
        canvas.restore_region(background)
        history = frames[max(0, i - trail) : i + 1] if trail else None
        artists = _draw_dynamic(ax, frame, history, state_labels)
        title.set_text(_title(title_text, frame))
        artists.append(title)
        for a in sorted(artists, key=lambda a: a.get_zorder()):
            ax.draw_artist(a)
        yield np.asarray(canvas.buffer_rgba())[..., :3].copy()
        for a in artists[:-1]:
            a.remove()


def _palette(first: np.ndarray) -> Image.Image:
    """A 256-colour GIF palette: every colour the drawing uses exactly, the rest fitted to the first image."""
    colors = [*TYPE_COLORS.values(), _ROBOT_COLOR, "darkred", "gold", "tab:green", "w", "k", _STATIC_COLOR, "0.2"]
    exact = (255 * np.array([to_rgb(c) for c in colors])).round().astype(np.uint8)
    # The colours half- and quarter-blended into white (alpha, anti-aliasing) weigh in the fit.
    blends = (255 - (255 - exact.astype(float))[None] * np.array([0.5, 0.25])[:, None, None]).astype(np.uint8)
    sample = np.concatenate([first.reshape(-1, 3), np.repeat(blends.reshape(-1, 3), 200, axis=0)])
    fitted = Image.fromarray(sample[None]).quantize(256 - len(exact), method=Image.Quantize.MEDIANCUT)
    fit = np.array(fitted.getpalette(), dtype=int).reshape(-1, 3)[: 256 - len(exact)]
    # Pillow maps colours through a coarse colour cube: fitted entries next to an
    # exact colour would take its pixels (white drawn as 252), so drop them.
    near = np.abs(fit[:, None] - exact[None].astype(int)).max(axis=-1).min(axis=1) < 8
    palette = Image.new("P", (1, 1))
    palette.putpalette(np.concatenate([exact, fit[~near]]).astype(np.uint8).reshape(-1).tolist())
    return palette


def _write_gif(path: Path, images: Iterable[np.ndarray], fps: float) -> None:
    """Looping GIF of RGB images, every frame mapped to one shared palette (fast, no flicker)."""
    frames: list[Image.Image] = []
    palette: Image.Image | None = None
    for rgb in images:
        if palette is None:
            palette = _palette(rgb)
        frames.append(Image.fromarray(rgb).quantize(palette=palette, dither=Image.Dither.NONE))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)


def _write_mp4(path: Path, images: Iterable[np.ndarray], fps: float) -> None:
    """H.264 MP4 of RGB images, piped to ffmpeg as raw video."""
    ffmpeg = _ffmpeg()
    if ffmpeg is None:  # checked before drawing; here only if ffmpeg vanished since
        raise RuntimeError(f"output {str(path)!r}: writing .mp4 needs ffmpeg; save as .gif instead")
    proc: subprocess.Popen[bytes] | None = None
    try:
        for rgb in images:
            if proc is None:
                h, w = rgb.shape[:2]
                # yuv420p (what players expect) needs even sizes: pad by a pixel if odd.
                cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
                cmd += ["-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "pipe:0"]
                cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "h264", "-pix_fmt", "yuv420p", str(path)]
                proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            assert proc.stdin is not None
            proc.stdin.write(np.ascontiguousarray(rgb).tobytes())
    except BrokenPipeError:
        pass  # ffmpeg stopped early: its message follows
    finally:
        if proc is not None:
            _, err = proc.communicate()
            if proc.returncode != 0:
                raise RuntimeError(f"ffmpeg failed writing {str(path)!r}: {err.decode(errors='replace').strip()}")
