"""The Kalman multi-pedestrian tracker and its detection model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from baselines.tracking import Detections, Tracker, TrackerConfig, detect
from hybridnav import scenarios
from hybridnav.episode import Episode
from hybridnav.planners import Humans, make_planner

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
                (vel,) = tracker.estimates().vel
                errors[k].append(np.linalg.norm(vel - v))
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
        ids |= set(tracker.tracks.id.tolist())
    assert ids == {0}  # one track for the whole walk despite 30 % dropouts
    # The pedestrian disappears: the track coasts for max_misses frames, then goes.
    coast_start = tracker.tracks.pos[0]
    for k in range(cfg.max_misses):
        tracker.update(Detections.from_positions(np.zeros((0, 2))))
        assert len(tracker.tracks) == 1, f"deleted after {k + 1} misses"
        assert tracker.tracks.misses[0] == k + 1
    assert tracker.tracks.pos[0, 0] > coast_start[0]  # predicted on at constant velocity
    tracker.update(Detections.from_positions(np.zeros((0, 2))))
    assert len(tracker.tracks) == 0


def test_confirmation_after_hits():
    tracker = Tracker(TrackerConfig(confirm_hits=3), DT, np.random.default_rng(0))
    for k in range(3):
        tracker.update(Detections.from_positions([[0.03 * k, 0.0]]))
        assert len(tracker.estimates()) == (1 if k == 2 else 0)
    assert len(tracker.tracks) == 1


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
        est = tracker.estimates()
        for track_id, detection_id in zip(est.id.tolist(), est.detection_id.tolist(), strict=True):
            assert owner.setdefault(track_id, detection_id) == detection_id, "a track swapped pedestrians"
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
    p = est.cov[0]
    for k in range(15):
        p = tracker.F @ p @ tracker.F.T + tracker.Q
        np.testing.assert_allclose(pred.cov[0, k], p[:2, :2], rtol=1e-10, atol=1e-14)
    assert np.all(np.diff(pred.cov[0, :, 0, 0]) > 0)


# ------------------------------------------------------------------ against one filterpy KalmanFilter per track
class PerTrackTracker:
    """The reference: the tracker as it was before it was batched (baselines/tracking.py at 0d4d345).

    One filterpy ``KalmanFilter`` per track, predicted and updated one by one, with the same
    association, birth and deletion. Its rows are in the batched tracker's order.
    """

    def __init__(self, config: TrackerConfig, dt: float):
        self.config = config
        c = config
        self._F = np.array([[1.0, 0, dt, 0], [0, 1.0, 0, dt], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
        self._H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        self._Q = Q_discrete_white_noise(dim=2, dt=dt, var=c.accel_std**2, block_size=2, order_by_dim=False)
        self._R = np.eye(2) * c.filter_std**2
        self._P0 = np.diag([c.filter_std**2, c.filter_std**2, c.initial_velocity_std**2, c.initial_velocity_std**2])
        self.tracks: list[dict] = []  # {"id", "kf", "hits", "misses", "detection_id"}
        self._next_id = 0

    def update(self, det: Detections) -> None:
        for t in self.tracks:
            t["kf"].predict()
        matches, unmatched = self._associate(det)
        for ti, di in matches:
            t = self.tracks[ti]
            t["kf"].update(det.pos[di].reshape(2, 1))
            t["hits"] += 1
            t["misses"] = 0
            t["detection_id"] = int(det.id[di])
        matched = {ti for ti, _ in matches}
        for ti, t in enumerate(self.tracks):
            if ti not in matched:
                t["misses"] += 1
        self.tracks = [t for t in self.tracks if t["misses"] <= self.config.max_misses]
        for di in unmatched:
            kf = KalmanFilter(dim_x=4, dim_z=2)
            kf.x = np.array([[det.pos[di, 0]], [det.pos[di, 1]], [0.0], [0.0]])
            kf.F, kf.H, kf.Q, kf.R, kf.P = (
                self._F.copy(),
                self._H.copy(),
                self._Q.copy(),
                self._R.copy(),
                self._P0.copy(),
            )
            kf.inv = _inv2
            self.tracks.append({"id": self._next_id, "kf": kf, "hits": 1, "misses": 0, "detection_id": int(det.id[di])})
            self._next_id += 1

    def _associate(self, det: Detections) -> tuple[list[tuple[int, int]], list[int]]:
        n_t, n_d = len(self.tracks), len(det)
        if n_t == 0 or n_d == 0:
            return [], list(range(n_d))
        x = np.array([t["kf"].x[:2, 0] for t in self.tracks])
        diff = det.pos[None, :, :] - x[:, None, :]
        if self.config.gate == "mahalanobis":
            s = np.array([t["kf"].P[:2, :2] for t in self.tracks]) + self._R
            a, b, d = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
            cost = (
                d[:, None] * diff[..., 0] ** 2
                - 2 * b[:, None] * diff[..., 0] * diff[..., 1]
                + a[:, None] * diff[..., 1] ** 2
            ) / (a * d - b * b)[:, None]
            limit = self.config.mahalanobis_gate
        else:
            cost = np.hypot(diff[..., 0], diff[..., 1])
            limit = self.config.euclidean_gate
        cost = np.where(cost <= limit, cost, 1e9)
        rows, cols = linear_sum_assignment(cost)
        matches = [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if cost[r, c] < 1e9]
        taken = {c for _, c in matches}
        return matches, [j for j in range(n_d) if j not in taken]


def _inv2(s: np.ndarray) -> np.ndarray:
    a, b, c, d = s[0, 0], s[0, 1], s[1, 0], s[1, 1]
    return np.array([[d, -b], [-c, a]]) / (a * d - b * c)


def recorded_detections(scenario: str, seed: int, people: int, frames: int, config: TrackerConfig) -> list[Detections]:
    """The detections an MPC's tracker gets over ``frames`` steps of an episode, the robot driven by the reference."""
    episode = Episode(scenarios.make(scenario, seed, n_pedestrians=people))
    planner = make_planner("reference")
    planner.reset(episode.info)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(frames):
        obs = episode.observe()
        out.append(detect(obs.humans, obs.robot_pose, config, rng))
        cmd = planner.act(obs)
        episode.step(float(cmd.v), float(cmd.w))
        if episode.done:
            break
    return out


@pytest.mark.parametrize(
    ("scenario", "seed", "people", "config"),
    [
        ("crowd", 1, 40, TrackerConfig(dropout=0.2)),  # up to 33 tracks
        ("running", 3, 30, TrackerConfig(position_noise=0.1, dropout=0.1, fov_deg=180.0, gate="euclidean")),
    ],
)
def test_batched_filter_equals_one_filterpy_filter_per_track(scenario, seed, people, config):
    """States and covariances of every track equal to 1e-9 at every frame of detections recorded in an episode."""
    frames = recorded_detections(scenario, seed, people, 200, config)
    assert len(frames) == 200
    batched, reference = Tracker(config, DT), PerTrackTracker(config, DT)
    births = deaths = coasting = 0
    for k, det in enumerate(frames):
        before = set(batched.tracks.id.tolist())
        batched.update(det)
        reference.update(det)
        got, want = batched.tracks, reference.tracks
        assert got.id.tolist() == [t["id"] for t in want], f"frame {k}: the tracks differ"
        assert got.misses.tolist() == [t["misses"] for t in want], f"frame {k}"
        assert got.detection_id.tolist() == [t["detection_id"] for t in want], f"frame {k}"
        if want:
            np.testing.assert_allclose(got.pos, [t["kf"].x[:2, 0] for t in want], rtol=0, atol=1e-9)
            np.testing.assert_allclose(got.vel, [t["kf"].x[2:, 0] for t in want], rtol=0, atol=1e-9)
            np.testing.assert_allclose(got.cov, [t["kf"].P for t in want], rtol=0, atol=1e-9)
        after = set(got.id.tolist())
        births += len(after - before) if k else 0
        deaths += len(before - after)
        coasting += int((got.misses > 0).sum())
    # The recording exercises what it should: tracks born after the start, deleted, and coasting through misses.
    assert births > 0 and deaths > 0 and coasting > 0, (births, deaths, coasting)
