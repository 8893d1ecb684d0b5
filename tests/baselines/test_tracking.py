"""The Kalman multi-pedestrian tracker and its detection model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.tracking import Detections, Tracker, TrackerConfig, detect
from hybridnav.planners import Humans

DT = 0.1  # [s]


def humans(pos: np.ndarray, ids: np.ndarray | None = None) -> Humans:
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    n = len(pos)
    return Humans(
        pos=pos,
        vel=np.full((n, 2), 99.0),  # must never reach the tracker
        radius=np.full(n, 0.32),
        kind=np.zeros(n, dtype=np.int64),
        state=np.zeros(n, dtype=np.int64),
        safety_distance=np.full(n, 1.1),
        id=np.arange(n) if ids is None else np.asarray(ids),
    )


def walk(start, velocity, steps: int) -> np.ndarray:
    """``(steps, 2)`` positions of a straight walker at ``t = 0, dt, ...``."""
    return np.asarray(start, dtype=float) + np.outer(np.arange(steps) * DT, velocity)


# ------------------------------------------------------------------ config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("position_noise", -0.1),
        ("dropout", 1.0),
        ("detection_range", 0.0),
        ("fov_deg", 400.0),
        ("accel_std", 0.0),
        ("confirm_hits", 0),
        ("max_misses", 1.5),
        ("gate", "nearest"),
        ("mahalanobis_gate", -1.0),
        ("measurement_std", math.nan),
    ],
)
def test_config_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"TrackerConfig.{field}="):
        TrackerConfig(**{field: value})


# ------------------------------------------------------------------ detections
def test_detections_have_noise_range_fov_and_no_velocity():
    h = humans([[1.0, 0.0], [-1.0, 0.0], [0.0, 9.0]])
    pose = np.array([0.0, 0.0, 0.0])
    cfg = TrackerConfig(position_noise=0.0, detection_range=8.0, fov_deg=180.0)
    d = detect(h, pose, cfg, np.random.default_rng(0))
    assert list(d.id) == [0]  # behind and out of range are not seen
    np.testing.assert_array_equal(d.pos, [[1.0, 0.0]])
    assert not hasattr(d, "vel")
    noisy = detect(h, pose, TrackerConfig(position_noise=0.05), np.random.default_rng(0))
    assert list(noisy.id) == [0, 1]
    assert 0 < np.abs(noisy.pos - h.pos[:2]).max() < 0.3
    # Same generator state, same detections.
    again = detect(h, pose, TrackerConfig(position_noise=0.05), np.random.default_rng(0))
    np.testing.assert_array_equal(noisy.pos, again.pos)


def test_dropout_rate():
    h = humans(np.column_stack([np.arange(10.0) * 0.5, np.zeros(10)]))
    rng = np.random.default_rng(1)
    cfg = TrackerConfig(dropout=0.3)
    seen = sum(len(detect(h, np.zeros(3), cfg, rng)) for _ in range(200))
    assert seen / 2000 == pytest.approx(0.7, abs=0.04)


# ------------------------------------------------------------------ tracking
def test_velocity_converges_on_a_straight_walker():
    """Velocity error < 0.05 m/s after 3 s with 0.05 m detection noise (mean over 20 seeds)."""
    v = np.array([0.3, -0.15])
    errors: dict[int, list[float]] = {1: [], 30: []}  # frame -> errors (0.1 s, 3 s)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        tracker = Tracker(TrackerConfig(position_noise=0.05), DT, rng)
        for k, p in enumerate(walk([2.0, 3.0], v, 31)):  # t = 0 .. 3 s
            tracker.update(detect(humans(p[None]), np.zeros(3), tracker.config, rng))
            if k in errors:
                (track,) = tracker.confirmed()
                errors[k].append(np.linalg.norm(track.velocity - v))
    assert np.mean(errors[30]) < 0.05
    assert np.mean(errors[1]) > 0.2  # a new track starts at rest: it did converge


def test_tracks_survive_dropouts_and_are_deleted_after_the_timeout():
    cfg = TrackerConfig(position_noise=0.02, dropout=0.3, max_misses=5)
    rng = np.random.default_rng(3)
    tracker = Tracker(cfg, DT, rng)
    path = walk([0.0, 0.0], [0.3, 0.0], 100)
    ids = set()
    for p in path:
        tracker.update(detect(humans(p[None]), np.zeros(3), cfg, rng))
        ids |= {t.id for t in tracker.tracks}
    assert ids == {0}  # one track for the whole walk despite 30 % dropouts
    # The pedestrian disappears: the track coasts for max_misses frames, then goes.
    coast_start = tracker.tracks[0].position
    for k in range(cfg.max_misses):
        tracker.update(Detections.from_positions(np.zeros((0, 2))))
        assert len(tracker.tracks) == 1, f"deleted after {k + 1} misses"
    assert tracker.tracks[0].position[0] > coast_start[0]  # predicted on at constant velocity
    tracker.update(Detections.from_positions(np.zeros((0, 2))))
    assert tracker.tracks == []


def test_confirmation_after_hits():
    tracker = Tracker(TrackerConfig(confirm_hits=3), DT, np.random.default_rng(0))
    for k in range(3):
        tracker.update(Detections.from_positions([[0.03 * k, 0.0]]))
        assert len(tracker.confirmed()) == (1 if k == 2 else 0)
    assert len(tracker.estimates()) == 1


@pytest.mark.parametrize("gate", ["mahalanobis", "euclidean"])
def test_crossing_pedestrians_keep_their_identities(gate):
    """Two walkers cross at right angles, 0.6 s apart (closest 0.21 m), with 0.05 m noise."""
    cfg = TrackerConfig(position_noise=0.05, gate=gate, euclidean_gate=0.5)
    rng = np.random.default_rng(7)
    tracker = Tracker(cfg, DT, rng)
    speed = 0.5
    a = walk([-1.5, 0.0], [speed, 0.0], 90)  # at the origin at t = 3 s
    b = walk([0.0, -1.8], [0.0, speed], 90)  # at the origin at t = 3.6 s
    owner: dict[int, int] = {}
    for pa, pb in zip(a, b, strict=True):
        tracker.update(detect(humans(np.vstack([pa, pb]), ids=np.array([10, 20])), np.zeros(3), cfg, rng))
        for t in tracker.confirmed():
            assert owner.setdefault(t.id, t.detection_id) == t.detection_id, "a track swapped pedestrians"
    assert sorted(owner.values()) == [10, 20]
    assert len(owner) == 2  # no track lost and reborn
    est = tracker.estimates()
    np.testing.assert_allclose(est.vel[np.argsort(est.detection_id)], [[speed, 0.0], [0.0, speed]], atol=0.1)


def test_semantics_ride_along():
    tracker = Tracker(TrackerConfig(), DT, np.random.default_rng(0))
    det = Detections.from_positions([[1.0, 1.0]], radius=0.7, kind=3, state=5, safety_distance=2.5, id=[42])
    tracker.update(det)
    det2 = Detections.from_positions([[1.02, 1.0]], radius=0.7, kind=3, state=2, safety_distance=1.08, id=[42])
    tracker.update(det2)
    est = tracker.estimates()
    assert (est.radius[0], est.kind[0], est.state[0], est.safety_distance[0], est.detection_id[0]) == (
        0.7,
        3,
        2,
        1.08,
        42,
    )


def test_predictions_with_covariance():
    rng = np.random.default_rng(0)
    cfg = TrackerConfig(position_noise=0.05)
    tracker = Tracker(cfg, DT, rng)
    for p in walk([0.0, 0.0], [0.4, 0.0], 40):
        tracker.update(detect(humans(p[None]), np.zeros(3), cfg, rng))
    pred = tracker.predict(15)
    assert pred.mean.shape == (1, 15, 2) and pred.cov.shape == (1, 15, 2, 2)
    np.testing.assert_allclose(pred.times, DT * np.arange(1, 16))
    est = tracker.estimates()
    np.testing.assert_allclose(pred.mean[0], est.pos[0] + np.outer(pred.times, est.vel[0]))
    # The covariance is the filter's own propagation, F P Fᵀ + Q step by step, and it grows.
    kf = tracker.tracks[0].kf
    p = kf.P.copy()
    for k in range(15):
        p = kf.F @ p @ kf.F.T + kf.Q
        np.testing.assert_allclose(pred.cov[0, k], p[:2, :2], rtol=1e-10, atol=1e-14)
    assert np.all(np.diff(pred.cov[0, :, 0, 0]) > 0)
