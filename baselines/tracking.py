"""Multi-pedestrian tracking: noisy detections and a constant-velocity Kalman tracker (filterpy).

The MPC baseline does not see the world's true pedestrian velocities. It
sees *detections*: the positions of the pedestrians in
:attr:`Observation.humans <hybridnav.interface.Observation>`, with Gaussian
noise, random dropouts and a limited range and field of view
(:func:`detect`). A :class:`Tracker` turns these into tracks: a Kalman
filter per pedestrian with the constant-velocity state ``(x, y, vx, vy)``,
all of them run together by filterpy's ``predict`` and ``update`` on stacked
arrays, Hungarian association (``scipy.optimize.linear_sum_assignment``)
behind a Mahalanobis or Euclidean gate, track birth (at once or after a
number of hits) and deletion after a number of missed frames. The semantic
fields of a detection (radius, type, social state, safety distance) ride
along with the track it is associated with; so does the world's id of the
detected agent (``detection_id``), which the tracker never uses for
association: it is there to check the tracker's identities.

>>> tracker = Tracker(TrackerConfig(position_noise=0.05), dt=0.1, rng=np.random.default_rng(0))
>>> tracker.step(obs)                     # doctest: +SKIP
>>> pred = tracker.predict(horizon=15)    # doctest: +SKIP  # pred.mean (T, 15, 2), pred.cov (T, 15, 2, 2)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update
from scipy.optimize import linear_sum_assignment

from hybridnav.interface import Humans
from hybridnav.settings import checked_init, integer, number, one_of, optional, setting

__all__ = ["GATES", "Detections", "Prediction", "TrackSet", "Tracker", "TrackerConfig", "detect"]

GATES = ("mahalanobis", "euclidean")
"""Association gates: squared Mahalanobis distance of the innovation, or centre distance [m]."""

_NO_MATCH = 1e9  # cost of a gated-out pair in the assignment problem
UPDATE_CHUNK = 16
"""Tracks per filterpy update call: a block-diagonal update of M tracks costs O(M³), so a crowd's tracks are updated
in chunks of this many, which keeps the cost linear in M (``benchmarks/planner_speed.py`` times both)."""

_SEMANTICS = (  # a track's field, the detection's field it takes, its type
    ("radius", "radius", float),
    ("kind", "kind", np.int64),
    ("state", "state", np.int64),
    ("safety_distance", "safety_distance", float),
    ("detection_id", "id", np.int64),
)


@checked_init
@dataclass(frozen=True)
class TrackerConfig:
    """Detection model and tracker settings; validated at construction."""

    position_noise: float = setting(
        0.05, unit="m", check=number(ge=0), doc="standard deviation of the Gaussian noise on each detected coordinate"
    )
    dropout: float = setting(
        0.0, check=number(ge=0, lt=1), doc="probability that a pedestrian in view is not detected in a frame"
    )
    detection_range: float = setting(
        8.0, unit="m", check=number(gt=0, inf=True), doc="pedestrians farther from the robot's centre are not detected"
    )
    fov_deg: float = setting(
        360.0, unit="deg", check=number(gt=0, le=360), doc="field of view centred on the robot's heading"
    )
    measurement_std: float | None = setting(
        None,
        unit="m",
        check=optional(number(gt=0)),
        doc="the noise the filter assumes; ``None``: ``position_noise`` (at least 1 mm, so that noise-free "
        "detections keep the filter well conditioned)",
    )
    accel_std: float = setting(
        0.25,
        unit="m/s²",
        check=number(gt=0),
        doc="standard deviation of the white-noise acceleration of the constant-velocity model "
        "(``Q_discrete_white_noise(var=accel_std**2)``)",
    )
    initial_velocity_std: float = setting(
        0.5, unit="m/s", check=number(gt=0), doc="velocity uncertainty of a new track (it starts at rest)"
    )
    confirm_hits: int = setting(
        1, unit="frames", check=integer(ge=1), doc="detections a track needs before it is confirmed (1: at birth)"
    )
    max_misses: int = setting(
        5, unit="frames", check=integer(ge=0), doc="a track missed in more consecutive frames than this is deleted"
    )
    gate: str = setting("mahalanobis", check=one_of(GATES), doc="the association gate (see :data:`GATES`)")
    mahalanobis_gate: float = setting(
        13.8,
        check=number(gt=0),
        doc="largest squared Mahalanobis distance of an association (chi² with 2 degrees of freedom: 13.8 is "
        "the 99.9 % quantile)",
    )
    euclidean_gate: float = setting(1.0, unit="m", check=number(gt=0), doc="largest centre distance of an association")

    @property
    def filter_std(self) -> float:
        """[m] the measurement standard deviation the filter uses."""
        return self.measurement_std if self.measurement_std is not None else max(self.position_noise, 1e-3)


@dataclass(frozen=True, eq=False)
class Detections:
    """One frame of detections, one row each (world frame).

    ``id`` is the world's id of the detected agent: ground truth for
    evaluation, never used for association.
    """

    pos: np.ndarray  # (M, 2) [m]
    radius: np.ndarray  # (M,) [m]
    kind: np.ndarray  # (M,) PedType values
    state: np.ndarray  # (M,) SocialState values
    safety_distance: np.ndarray  # (M,) [m]
    id: np.ndarray  # (M,)

    def __len__(self) -> int:
        return len(self.pos)

    @classmethod
    def from_positions(
        cls,
        pos: np.ndarray,
        radius: float | np.ndarray = 0.32,
        kind: int | np.ndarray = 0,
        state: int | np.ndarray = 0,
        safety_distance: float | np.ndarray = 1.1,
        id: np.ndarray | None = None,
    ) -> Detections:
        """Detections at ``pos`` ``(M, 2)`` [m] with the given (broadcast) semantic fields."""
        pos = np.asarray(pos, dtype=float).reshape(-1, 2)
        m = len(pos)
        return cls(
            pos=pos,
            radius=np.broadcast_to(np.asarray(radius, dtype=float), (m,)).copy(),
            kind=np.broadcast_to(np.asarray(kind, dtype=np.int64), (m,)).copy(),
            state=np.broadcast_to(np.asarray(state, dtype=np.int64), (m,)).copy(),
            safety_distance=np.broadcast_to(np.asarray(safety_distance, dtype=float), (m,)).copy(),
            id=np.arange(m) if id is None else np.asarray(id).reshape(m),
        )


def detect(humans: Humans, robot_pose: np.ndarray, config: TrackerConfig, rng: np.random.Generator) -> Detections:
    """Noisy detections of the ``humans`` the robot at ``robot_pose`` ``(x, y, theta)`` can see.

    A human is in view within ``detection_range`` of the robot and inside the
    field of view; each in view is missed with probability ``dropout``; the
    positions of the rest get Gaussian noise of ``position_noise`` per
    coordinate. Velocities are not detected.
    """
    x, y, theta = (float(c) for c in robot_pose[:3])
    rel = humans.pos - np.array([x, y])
    visible = np.hypot(rel[:, 0], rel[:, 1]) <= config.detection_range
    if config.fov_deg < 360:
        bearing = np.arctan2(rel[:, 1], rel[:, 0]) - theta
        bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
        visible &= np.abs(bearing) <= math.radians(config.fov_deg) / 2
    # Draw for every human, not only the visible ones, so that the generator's
    # stream does not depend on who happens to be in view.
    n = len(humans)
    missed = rng.random(n) < config.dropout if config.dropout > 0 else np.zeros(n, dtype=bool)
    noise = rng.normal(0.0, config.position_noise, size=(n, 2)) if config.position_noise > 0 else np.zeros((n, 2))
    keep = visible & ~missed
    return Detections(
        pos=humans.pos[keep] + noise[keep],
        radius=np.asarray(humans.radius)[keep],
        kind=np.asarray(humans.kind)[keep],
        state=np.asarray(humans.state)[keep],
        safety_distance=np.asarray(humans.safety_distance)[keep],
        id=np.asarray(humans.id)[keep],
    )


@dataclass(frozen=True, eq=False)
class TrackSet:
    """Tracks as arrays, one row each."""

    pos: np.ndarray  # (T, 2) [m]
    vel: np.ndarray  # (T, 2) [m/s]
    cov: np.ndarray  # (T, 4, 4) state covariance
    radius: np.ndarray  # (T,) [m]
    kind: np.ndarray  # (T,)
    state: np.ndarray  # (T,)
    safety_distance: np.ndarray  # (T,) [m]
    id: np.ndarray  # (T,) track ids
    detection_id: np.ndarray  # (T,) world ids of the last associated detections
    misses: np.ndarray  # (T,) consecutive missed frames

    def __len__(self) -> int:
        return len(self.pos)


@dataclass(frozen=True, eq=False)
class Prediction:
    """Constant-velocity predictions of tracks at ``times`` [s] from now.

    ``mean`` ``(T, H, 2)`` [m] and ``cov`` ``(T, H, 2, 2)`` [m²] of the
    position of each of ``T`` tracks at each of ``H`` times; ``tracks``
    holds the tracks' other fields (row-aligned).
    """

    times: np.ndarray  # (H,) [s]
    mean: np.ndarray
    cov: np.ndarray
    tracks: TrackSet


class Tracker:
    """Constant-velocity multi-pedestrian tracker: filterpy's ``predict`` and ``update`` over all tracks at once.

    The tracks are the rows of arrays: their states ``(x, y, vx, vy)``
    [m, m/s], covariances, ids, hit and miss counts and the semantics of
    their last detections. A frame predicts every track with one
    ``filterpy.kalman.predict`` on the stacked states and covariances and
    updates the associated tracks with one ``filterpy.kalman.update`` over
    their block-diagonal state: the numbers of one filterpy ``KalmanFilter``
    per track (to rounding), in two calls per frame.

    Args:
        config: detection model and tracker settings.
        dt: [s] frame period (the time between two :meth:`update` calls).
        rng: generator of the detection noise (:meth:`detect`, :meth:`step`).

    Attributes:
        F, H, Q, R: the filter's transition, measurement, process noise and measurement noise matrices.
    """

    def __init__(self, config: TrackerConfig | None = None, dt: float = 0.1, rng: np.random.Generator | None = None):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"Tracker dt={dt!r} is invalid; allowed: a frame period > 0 s")
        self.config = config or TrackerConfig()
        self.dt = float(dt)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        c = self.config
        self.F = np.array([[1.0, 0, dt, 0], [0, 1.0, 0, dt], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
        self.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        self.Q = Q_discrete_white_noise(dim=2, dt=dt, var=c.accel_std**2, block_size=2, order_by_dim=False)
        self.R = np.eye(2) * c.filter_std**2
        self._P0 = np.diag([c.filter_std**2, c.filter_std**2, c.initial_velocity_std**2, c.initial_velocity_std**2])
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # tracks updated -> block-diagonal (H, R)
        self._q_cache: dict[tuple[float, int], np.ndarray] = {}
        self.reset()

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Forget every track (and take a new generator, if given)."""
        self._rows: dict[str, np.ndarray] = {
            "x": np.zeros((0, 4)),  # states (x, y, vx, vy)
            "P": np.zeros((0, 4, 4)),  # their covariances
            "id": np.zeros(0, dtype=np.int64),
            "hits": np.zeros(0, dtype=np.int64),
            "misses": np.zeros(0, dtype=np.int64),
            **{field: np.zeros(0, dtype=dtype) for field, _, dtype in _SEMANTICS},
        }
        self._next_id = 0
        self.frames = 0
        if rng is not None:
            self.rng = rng

    # ------------------------------------------------------------------ frames
    def detect(self, humans: Humans, robot_pose: np.ndarray) -> Detections:
        """Noisy detections with this tracker's settings and generator (see :func:`detect`)."""
        return detect(humans, robot_pose, self.config, self.rng)

    def step(self, obs) -> None:
        """Detect the humans of ``obs`` (an :class:`~hybridnav.interface.Observation`) and update with them."""
        self.update(self.detect(obs.humans, obs.robot_pose))

    def update(self, detections: Detections) -> None:
        """One frame: predict every track by ``dt``, associate, update, give birth, delete."""
        self.frames += 1
        r = self._rows
        if len(r["x"]):
            # np.dot contracts F with each covariance's rows: dot(F, P) of P (T, 4, 4) is (4, T, 4), and so is
            # filterpy's F P Fᵀ + Q with Q as (4, 1, 4); the states go as the (4, T) matrix of their columns.
            x, p = kf_predict(r["x"].T, r["P"], self.F, self.Q[:, None, :])
            r["x"], r["P"] = np.ascontiguousarray(x.T), np.ascontiguousarray(p.transpose(1, 0, 2))
        rows, cols = self._associate(detections)
        if len(rows):
            self._correct(rows, detections.pos[cols])
        r["hits"][rows] += 1
        hit = np.zeros(len(r["x"]), dtype=bool)
        hit[rows] = True
        r["misses"] = np.where(hit, 0, r["misses"] + 1)
        for field, source, _ in _SEMANTICS:
            r[field][rows] = getattr(detections, source)[cols]
        keep = r["misses"] <= self.config.max_misses
        born = np.ones(len(detections), dtype=bool)
        born[cols] = False
        b = int(born.sum())
        if b == 0 and keep.all():
            return
        x0 = np.zeros((b, 4))
        x0[:, :2] = detections.pos[born]
        new = {
            "x": x0,
            "P": np.broadcast_to(self._P0, (b, 4, 4)),
            "id": self._next_id + np.arange(b, dtype=np.int64),
            "hits": np.ones(b, dtype=np.int64),
            "misses": np.zeros(b, dtype=np.int64),
            **{field: getattr(detections, source)[born] for field, source, _ in _SEMANTICS},
        }
        self._rows = {k: np.concatenate([v[keep], new[k].astype(v.dtype)]) for k, v in r.items()}
        self._next_id += b

    def _correct(self, rows: np.ndarray, z: np.ndarray) -> None:
        """Update tracks ``rows`` with detections ``z`` ``(M, 2)``: one call per :data:`UPDATE_CHUNK` tracks over
        their block-diagonal state (its cost grows with the cube of the tracks in it: chunks keep it linear in M)."""
        r = self._rows
        for start in range(0, len(rows), UPDATE_CHUNK):
            chunk = rows[start : start + UPDATE_CHUNK]
            m = len(chunk)
            if m not in self._blocks:
                self._blocks[m] = (np.kron(np.eye(m), self.H), np.kron(np.eye(m), self.R))
            h, big_r = self._blocks[m]
            zc = z[start : start + m].reshape(2 * m, 1)
            x, p = kf_update(r["x"][chunk].reshape(4 * m, 1), _block_diagonal(r["P"][chunk]), zc, big_r, h)
            r["x"][chunk] = x.reshape(m, 4)
            i = np.arange(m)
            r["P"][chunk] = p.reshape(m, 4, m, 4)[i, :, i, :]

    def _associate(self, det: Detections) -> tuple[np.ndarray, np.ndarray]:
        """Hungarian assignment of detections to tracks behind the gate: the matched track rows and detections."""
        x, P = self._rows["x"], self._rows["P"]
        n_t, n_d = len(x), len(det)
        if n_t == 0 or n_d == 0:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        diff = det.pos[None, :, :] - x[:, None, :2]  # (T, D, 2)
        if self.config.gate == "mahalanobis":
            s = P[:, :2, :2] + self.R  # (T, 2, 2) innovation covariance
            a, b, d = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
            det_s = a * d - b * b
            # d² = yᵀ S⁻¹ y with the closed-form 2 × 2 inverse.
            cost = (
                d[:, None] * diff[..., 0] ** 2
                - 2 * b[:, None] * diff[..., 0] * diff[..., 1]
                + a[:, None] * diff[..., 1] ** 2
            ) / det_s[:, None]
            limit = self.config.mahalanobis_gate
        else:
            cost = np.hypot(diff[..., 0], diff[..., 1])
            limit = self.config.euclidean_gate
        cost = np.where(cost <= limit, cost, _NO_MATCH)
        rows, cols = linear_sum_assignment(cost)
        ok = cost[rows, cols] < _NO_MATCH
        return rows[ok], cols[ok]

    # ------------------------------------------------------------------ outputs
    @property
    def tracks(self) -> TrackSet:
        """Every track, confirmed or not, as arrays (rows in the order of birth)."""
        return self._track_set(np.ones(len(self._rows["x"]), dtype=bool))

    def estimates(self) -> TrackSet:
        """The confirmed tracks (those with ``confirm_hits`` detections) as arrays."""
        return self._track_set(self._rows["hits"] >= self.config.confirm_hits)

    def _track_set(self, rows: np.ndarray) -> TrackSet:
        r = self._rows
        x = r["x"][rows]
        return TrackSet(
            pos=x[:, :2].copy(),
            vel=x[:, 2:].copy(),
            cov=r["P"][rows],
            id=r["id"][rows],
            misses=r["misses"][rows],
            **{field: r[field][rows] for field, _, _ in _SEMANTICS},
        )

    def predict(self, horizon: int, dt: float | None = None, tracks: TrackSet | None = None) -> Prediction:
        """Constant-velocity predictions of the confirmed tracks ``k · dt`` ahead, ``k = 1..horizon``.

        Means and position covariances (propagated with the filter's ``F``
        and ``Q`` for steps of ``dt``; default: the frame period). Pass
        ``tracks`` (from :meth:`estimates`) to predict a subset.
        """
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"Tracker.predict horizon={horizon!r} is invalid; allowed: an integer >= 1")
        dt = self.dt if dt is None else float(dt)
        ts = self.estimates() if tracks is None else tracks
        times = dt * np.arange(1, horizon + 1)
        mean = ts.pos[:, None, :] + ts.vel[:, None, :] * times[None, :, None]
        # Constant velocity: F^k = [[I, t I], [0, I]] with t = k dt, so the position block of
        # F^k P F^kᵀ is Ppp + t (Ppv + Pvp) + t² Pvv, plus the position block of Σ_j F^j Q F^jᵀ.
        p = ts.cov
        ppp, cross, pvv = p[:, :2, :2], p[:, :2, 2:] + p[:, 2:, :2], p[:, 2:, 2:]
        t = times[None, :, None, None]
        cov = ppp[:, None] + t * cross[:, None] + t**2 * pvv[:, None] + self._process_cov(dt, horizon)[None]
        return Prediction(times, mean, cov, ts)

    def _process_cov(self, dt: float, horizon: int) -> np.ndarray:
        """``(horizon, 2, 2)`` position block of the accumulated process noise after k = 1..horizon steps of ``dt``."""
        key = (dt, horizon)
        if key not in self._q_cache:
            f = np.array([[1.0, 0, dt, 0], [0, 1.0, 0, dt], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
            q = Q_discrete_white_noise(dim=2, dt=dt, var=self.config.accel_std**2, block_size=2, order_by_dim=False)
            acc, out = np.zeros((4, 4)), np.empty((horizon, 2, 2))
            for k in range(horizon):
                acc = f @ acc @ f.T + q
                out[k] = acc[:2, :2]
            self._q_cache[key] = out
        return self._q_cache[key]


def _block_diagonal(blocks: np.ndarray) -> np.ndarray:
    """The ``(M k, M k)`` block-diagonal matrix of ``blocks`` ``(M, k, k)``."""
    m, k, _ = blocks.shape
    out = np.zeros((m, k, m, k))
    i = np.arange(m)
    out[i, :, i, :] = blocks
    return out.reshape(m * k, m * k)
