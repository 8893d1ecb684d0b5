"""Tests for hybridnav.sim.lidar: beam layout, analytic scans, and cast_rays against a brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridnav.sim import maps
from hybridnav.sim.geometry import EMPTY_CIRCLES, EMPTY_SEGMENTS
from hybridnav.sim.lidar import LidarConfig, cast_rays
from hybridnav.sim.pedestrians import Pedestrians
from hybridnav.sim.world import World, WorldConfig

NO_XY = np.zeros((0, 2))
NO_R = np.zeros(0)


def scan(
    pose,
    config: LidarConfig | None = None,
    peds=NO_XY,
    peds_r=NO_R,
    circles=EMPTY_CIRCLES,
    segments=EMPTY_SEGMENTS,
) -> np.ndarray:
    c = config or LidarConfig()
    return cast_rays(
        float(pose[0]),
        float(pose[1]),
        float(pose[2]),
        math.radians(c.angle_min_deg),
        c.increment,
        c.n_beams,
        c.range_max,
        np.ascontiguousarray(np.asarray(peds, dtype=float).reshape(-1, 2)),
        np.ascontiguousarray(np.asarray(peds_r, dtype=float).reshape(-1)),
        np.ascontiguousarray(np.asarray(circles, dtype=float).reshape(-1, 3)),
        np.ascontiguousarray(np.asarray(segments, dtype=float).reshape(-1, 4)),
    )


# ------------------------------------------------------------------ configuration
def test_default_layout_is_360_beams_at_one_degree():
    c = LidarConfig()
    assert c.n_beams == 360 and c.range_max == 8.0
    np.testing.assert_allclose(np.degrees(c.angles), np.arange(360.0), atol=1e-9)


def test_partial_fov_includes_both_ends():
    c = LidarConfig(n_beams=271, fov_deg=270.0, angle_min_deg=-135.0)
    assert c.increment == pytest.approx(math.radians(1.0))
    np.testing.assert_allclose(np.degrees(c.angles), np.arange(-135.0, 136.0), atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_beams": 0}, "n_beams"),
        ({"fov_deg": 0.0}, "fov_deg"),
        ({"fov_deg": 361.0}, "fov_deg"),
        ({"range_max": 0.0}, "range_max"),
        ({"noise_std": -0.1}, "noise_std"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        LidarConfig(**kwargs)


# ------------------------------------------------------------------ analytic scans
def test_nothing_in_range_gives_range_max():
    r = scan((0.0, 0.0, 0.3), peds=[[20.0, 0.0]], peds_r=[0.3], segments=[[-50, 9, 50, 9]])
    np.testing.assert_array_equal(r, np.full(360, 8.0))


@pytest.mark.parametrize("d", [1.0, 2.5, 7.0])
def test_circle_straight_ahead(d):
    r = 0.3
    ranges = scan((0.0, 0.0, 0.0), peds=[[d, 0.0]], peds_r=[r])
    assert ranges[0] == pytest.approx(d - r, abs=1e-12)
    # It subtends ±asin(r/d): beams outside that cone see nothing.
    half = math.degrees(math.asin(r / d))
    hit = np.flatnonzero(ranges < 8.0)
    offsets = np.where(hit > 180, hit - 360, hit)
    assert np.all(np.abs(offsets) <= half)
    assert set(offsets) == set(range(-math.floor(half), math.floor(half) + 1))


def test_rotated_robot_sees_circle_at_beam_270():
    d, r = 3.0, 0.4
    ranges = scan((0.0, 0.0, math.pi / 2), circles=[[d, 0.0, r]])
    assert ranges[270] == pytest.approx(d - r, abs=1e-12)
    assert ranges[0] == 8.0 and ranges[90] == 8.0
    assert np.argmin(ranges) == 270


def test_wall_on_the_left():
    ranges = scan((0.0, 0.0, 0.0), segments=[[-20.0, 2.0, 20.0, 2.0]])
    assert ranges[90] == pytest.approx(2.0, abs=1e-12)
    assert ranges[45] == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)
    assert ranges[135] == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)
    # The beams at k° in (0, 180) read 2 / sin(k) up to the range limit; the right half sees nothing.
    k = np.arange(1, 180)
    np.testing.assert_allclose(
        scan((0.0, 0.0, 0.0), segments=[[-20.0, 2.0, 20.0, 2.0]])[k],
        np.minimum(2.0 / np.sin(np.radians(k)), 8.0),
        atol=1e-9,
    )
    np.testing.assert_array_equal(ranges[180:], 8.0)
    assert ranges[0] == 8.0  # parallel beam


def test_translated_pose():
    # The robot at (5, -3) facing -x, a pillar at (2, -3): straight ahead.
    ranges = scan((5.0, -3.0, math.pi), circles=[[2.0, -3.0, 0.5]])
    assert ranges[0] == pytest.approx(2.5, abs=1e-12)


def test_nearest_obstacle_wins():
    ranges = scan(
        (0.0, 0.0, 0.0), peds=[[4.0, 0.0]], peds_r=[0.3], circles=[[2.0, 0.0, 0.2]], segments=[[6.0, -5.0, 6.0, 5.0]]
    )
    assert ranges[0] == pytest.approx(1.8, abs=1e-12)
    ranges = scan((0.0, 0.0, 0.0), peds=[[4.0, 0.0]], peds_r=[0.3], segments=[[3.0, -5.0, 3.0, 5.0]])
    assert ranges[0] == pytest.approx(3.0, abs=1e-12)


def test_inside_a_circle_every_beam_hits_its_boundary():
    ranges = scan((1.0, 1.0, 0.7), circles=[[1.0, 1.0, 1.5]])
    np.testing.assert_allclose(ranges, 1.5, atol=1e-12)


def test_partial_fov_beam_angles():
    c = LidarConfig(n_beams=271, fov_deg=270.0, angle_min_deg=-135.0)
    ranges = scan((0.0, 0.0, 0.0), c, peds=[[3.0, 0.0]], peds_r=[0.3])
    assert ranges[135] == pytest.approx(2.7, abs=1e-12)  # straight ahead is the middle beam
    # A pillar directly behind is outside the 270° field of view.
    assert np.all(scan((0.0, 0.0, 0.0), c, circles=[[-3.0, 0.0, 0.3]]) == 8.0)
    # One at -135° (right-behind) is on beam 0, one at +135° on the last beam.
    a = math.radians(-135.0)
    ranges = scan((0.0, 0.0, 0.0), c, circles=[[3 * math.cos(a), 3 * math.sin(a), 0.2]])
    assert ranges[0] == pytest.approx(2.8, abs=1e-12)
    ranges = scan((0.0, 0.0, 0.0), c, circles=[[3 * math.cos(-a), 3 * math.sin(-a), 0.2]])
    assert ranges[270] == pytest.approx(2.8, abs=1e-12)


def test_open_room_from_the_centre():
    room = maps.open_room(10.0, 10.0)
    ranges = scan((5.0, 5.0, 0.0), segments=room.segments)
    for k in (0, 90, 180, 270):
        assert ranges[k] == pytest.approx(5.0, abs=1e-12)
    assert ranges[45] == pytest.approx(5.0 * math.sqrt(2.0), abs=1e-12)


# ------------------------------------------------------------------ brute-force reference
def reference(pose, config, peds, peds_r, circles, segments, slack=0.0):
    """Every beam against every obstacle, in numpy.

    ``slack > 0`` counts grazing contacts (tangent beams, segment endpoints, a
    start on a boundary) as hits, ``slack < 0`` as misses: the kernel's answer
    must lie between the two.
    """
    a = pose[2] + math.radians(config.angle_min_deg) + config.increment * np.arange(config.n_beams)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)[:, None, :]  # (B, 1, 2)
    o = np.array(pose[:2], dtype=float)
    best = np.full(config.n_beams, config.range_max)
    all_c = np.vstack([np.column_stack([peds, peds_r]).reshape(-1, 3), np.reshape(circles, (-1, 3))])
    if len(all_c):
        f = (o - all_c[:, :2])[None]  # (1, K, 2)
        b = np.sum(f * d, axis=-1)
        c = np.sum(f * f, axis=-1) - all_c[None, :, 2] ** 2
        disc = b * b - c
        scale = 1.0 + np.sum(f * f, axis=-1)
        s = np.sqrt(np.maximum(disc, 0.0))
        ok = disc >= -slack * scale
        t1, t2 = -b - s, -b + s
        t = np.where(t1 >= -slack, t1, np.where(t2 >= -slack, t2, np.inf))
        t = np.where(ok, np.maximum(t, 0.0), np.inf)
        best = np.minimum(best, t.min(axis=1))
    segs = np.reshape(segments, (-1, 4))
    if len(segs):
        p0 = segs[None, :, :2]
        e = segs[None, :, 2:] - p0
        w = p0 - o
        dx, dy = d[..., 0], d[..., 1]
        denom = dx * e[..., 1] - dy * e[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom
            u = (w[..., 0] * dy - w[..., 1] * dx) / denom
        elen = np.linalg.norm(e, axis=-1)
        ok = (np.abs(denom) > max(0.0, -slack) * elen) & (denom != 0)
        ok &= (t >= -slack) & (u >= -slack) & (u <= 1.0 + slack)
        best = np.minimum(best, np.where(ok, np.maximum(t, 0.0), np.inf).min(axis=1))
    return best


def assert_matches_reference(pose, config, peds=NO_XY, peds_r=NO_R, circles=EMPTY_CIRCLES, segments=EMPTY_SEGMENTS):
    got = scan(pose, config, peds, peds_r, circles, segments)
    lo = reference(pose, config, peds, peds_r, circles, segments, slack=1e-9)
    hi = reference(pose, config, peds, peds_r, circles, segments, slack=-1e-9)
    tol = 1e-7
    bad = np.flatnonzero((got < lo - tol) | (got > hi + tol))
    assert not len(bad), (
        f"beams {bad[:10].tolist()} got {got[bad[:10]].tolist()}, reference in "
        f"[{lo[bad[:10]].tolist()}, {hi[bad[:10]].tolist()}]"
    )


def random_scene(rng: np.random.Generator, config: LidarConfig, pose, near_seam: bool):
    """Pedestrians, pillars and walls around ``pose``; with ``near_seam`` many sit on the beam seam."""
    x, y, th = pose
    n_p, n_c, n_s = rng.integers(0, 12), rng.integers(0, 6), rng.integers(0, 8)
    rmax = config.range_max

    def directions(n):
        ang = rng.uniform(-math.pi, math.pi, n)
        if near_seam:
            # The first beam's direction (where the relative angles wrap), straight
            # behind (where atan2 wraps), and just either side of both.
            seams = np.array([math.radians(config.angle_min_deg), math.pi, -math.pi, 0.0])
            ang = rng.choice(seams, n) + rng.normal(0.0, 0.05, n) * rng.integers(0, 2, n)
        return th + ang

    a = directions(n_p)
    dist = rng.uniform(0.05, rmax + 1.0, n_p)
    peds = np.column_stack([x + dist * np.cos(a), y + dist * np.sin(a)])
    peds_r = rng.uniform(0.1, 0.8, n_p)
    a = directions(n_c)
    dist = rng.uniform(0.05, rmax + 1.0, n_c)
    circles = np.column_stack([x + dist * np.cos(a), y + dist * np.sin(a), rng.uniform(0.05, 1.5, n_c)])
    a = directions(n_s)
    dist = rng.uniform(0.05, rmax + 1.0, n_s)
    mid = np.column_stack([x + dist * np.cos(a), y + dist * np.sin(a)])
    ori = rng.uniform(0, math.pi, n_s)
    half = rng.uniform(0.05, 6.0, n_s)[:, None] * np.column_stack([np.cos(ori), np.sin(ori)])
    segments = np.hstack([mid - half, mid + half])
    return peds, peds_r, circles, segments


CONFIGS = [
    LidarConfig(),
    LidarConfig(n_beams=271, fov_deg=270.0, angle_min_deg=-135.0),
    LidarConfig(n_beams=720, angle_min_deg=-180.0, range_max=3.5),
    LidarConfig(n_beams=97, fov_deg=360.0, angle_min_deg=37.3),
    LidarConfig(n_beams=64, fov_deg=90.0, angle_min_deg=135.0),
    LidarConfig(n_beams=1, fov_deg=10.0, angle_min_deg=180.0),
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: f"{c.n_beams}b{c.fov_deg:g}fov{c.angle_min_deg:g}min")
@pytest.mark.parametrize("near_seam", [False, True])
def test_cast_rays_matches_brute_force(config, near_seam):
    rng = np.random.default_rng(12345)
    for _ in range(150):
        pose = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-2 * math.pi, 2 * math.pi))
        assert_matches_reference(pose, config, *random_scene(rng, config, pose, near_seam))


@settings(max_examples=150, deadline=None)
@given(
    theta=st.floats(-2 * math.pi, 2 * math.pi),
    angle_min=st.floats(-720.0, 720.0),
    fov=st.floats(1.0, 360.0),
    n_beams=st.integers(1, 400),
    seed=st.integers(0, 2**32 - 1),
    near_seam=st.booleans(),
)
def test_cast_rays_matches_brute_force_property(theta, angle_min, fov, n_beams, seed, near_seam):
    config = LidarConfig(n_beams=n_beams, fov_deg=fov, angle_min_deg=angle_min, range_max=6.0)
    rng = np.random.default_rng(seed)
    pose = (rng.uniform(-3, 3), rng.uniform(-3, 3), theta)
    assert_matches_reference(pose, config, *random_scene(rng, config, pose, near_seam))


@pytest.mark.parametrize("angle_min_deg", [0.0, -180.0, 90.0, -1e-9, 179.5])
@pytest.mark.parametrize("theta", [0.0, math.pi, -math.pi, 3.0, -3.1])
def test_obstacles_on_the_seam_are_never_culled(angle_min_deg, theta):
    """Hand-placed cases at the two wraps: a pillar on the first beam's line, one behind, walls across both."""
    config = LidarConfig(angle_min_deg=angle_min_deg)
    first = theta + math.radians(angle_min_deg)
    behind = theta + math.pi
    circles = [
        [3 * math.cos(first), 3 * math.sin(first), 0.5],  # straddles the seam between the last and first beam
        [2 * math.cos(behind), 2 * math.sin(behind), 0.3],  # directly behind
        [6 * math.cos(behind + 0.02), 6 * math.sin(behind + 0.02), 1.0],
    ]
    # A wall crossing the first beam's line, and one crossing the line behind the robot.
    n1 = np.array([-math.sin(first), math.cos(first)])
    c1 = 5 * np.array([math.cos(first), math.sin(first)])
    n2 = np.array([-math.sin(behind), math.cos(behind)])
    c2 = 4 * np.array([math.cos(behind), math.sin(behind)])
    segments = [[*(c1 - 2 * n1), *(c1 + 2 * n1)], [*(c2 - 0.5 * n2), *(c2 + 3 * n2)]]
    for circ, seg in ((circles, segments), (circles[:1], []), ([], segments[:1]), (circles[1:2], segments[1:])):
        assert_matches_reference((0.0, 0.0, theta), config, circles=circ, segments=seg)
    ranges = scan((0.0, 0.0, theta), config, circles=circles[:1])
    k_last = config.n_beams - 1
    assert ranges[0] == pytest.approx(2.5, abs=1e-9)
    assert ranges[1] < 8.0 and ranges[k_last] < 8.0


def test_robot_on_a_wall_and_in_a_pillar():
    config = LidarConfig(n_beams=90, angle_min_deg=-45.0)
    assert_matches_reference((0.0, 0.0, 0.3), config, segments=[[-1.0, 0.0, 1.0, 0.0]])
    assert_matches_reference((0.0, 0.0, 0.3), config, circles=[[0.1, 0.0, 0.5]], segments=[[-1.0, 0.5, 1.0, 0.5]])
    ranges = scan((0.0, 0.0, 0.3), config, segments=[[-1.0, 0.0, 1.0, 0.0]])
    assert np.all(ranges[ranges < 8.0] < 1e-12)  # on the wall: every beam that crosses it reads 0


# ------------------------------------------------------------------ through the world
def world_with_lidar(lidar: LidarConfig, seed: int = 0) -> World:
    room = maps.open_room(8.0, 6.0)
    peds = Pedestrians.create([[5.0, 3.0], [2.0, 1.5]], [0.3, 0.3], [0, 1], [4, 4])
    return World(room, (3.0, 3.0, 0.2), peds, np.random.default_rng(seed), WorldConfig(lidar=lidar))


def test_world_scan_is_cast_rays():
    w = world_with_lidar(LidarConfig())
    expected = scan(w.robot.pose, LidarConfig(), w.peds.pos, w.peds.radius, w.map.circles, w.map.segments)
    np.testing.assert_array_equal(w.scan(), expected)
    assert w.scan() is w.scan()  # computed once per step


def test_noise_changes_ranges_within_limits():
    clean = world_with_lidar(LidarConfig()).scan()
    noisy_world = world_with_lidar(LidarConfig(noise_std=0.5, range_max=4.0))
    noisy = noisy_world.scan()
    assert np.all((noisy >= 0.0) & (noisy <= 4.0))
    assert np.all(np.isfinite(noisy))
    close = np.minimum(clean, 4.0)
    assert np.count_nonzero(noisy != close) > 300
    assert abs(np.mean(noisy - close)) < 0.2  # unbiased where not clipped
    # Noise is drawn from the world's generator: one seed, one scan.
    np.testing.assert_array_equal(world_with_lidar(LidarConfig(noise_std=0.5, range_max=4.0)).scan(), noisy)
    assert not np.array_equal(world_with_lidar(LidarConfig(noise_std=0.5, range_max=4.0), seed=1).scan(), noisy)


def test_noise_near_a_wall_clips_at_zero():
    room = maps.open_room(8.0, 6.0)
    w = World(
        room,
        (0.31, 3.0, math.pi),
        Pedestrians.empty(),
        np.random.default_rng(0),
        WorldConfig(lidar=LidarConfig(noise_std=1.0)),
    )
    ranges = w.scan()
    assert ranges.min() == 0.0 and ranges.max() <= 8.0
