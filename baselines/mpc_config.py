"""The MPC baseline's settings: :class:`MPCConfig` and the choices of its fields (:mod:`baselines.mpc` runs it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from baselines.tracking import TrackerConfig
from hybridnav.settings import checked_init

__all__ = ["PERCEPTIONS", "SOLVERS", "MPCConfig"]

PERCEPTIONS = ("tracker", "truth")
"""Where the MPC's pedestrians come from: the Kalman tracker on noisy detections, or the true state (ablation)."""

SOLVERS = ("ipopt", "rti")
"""How the MPC's NLP is solved: ipopt (interior point, sparse) or ``"rti"`` (SQP real-time iterations: one QP per
step with hpipm, warm-started from the shifted previous solution)."""


@checked_init
@dataclass(frozen=True)
class MPCConfig:
    """Settings of :class:`MPCPlanner`; validated at construction (errors name the field).

    Attributes:
        horizon: [steps] prediction horizon N (``horizon × dt`` seconds).
        dt: [s] step of the prediction model; ``None``: the episode's control period. The
            default 20 × 0.2 s = 4 s: the 0.22 m/s robot needs about 4 s to step aside from a
            pedestrian walking at it (a 1.5 s horizon sees the conflict too late and can only stop).
        n_pedestrians: [-] pedestrian discs in the NLP (the nearest tracks; fixed so it is built once).
        n_walls: [-] wall half-planes in the NLP (the nearest wall segments).
        n_circles: [-] pillar discs in the NLP (the nearest solid circles of the map).
        pedestrian_range: [m] tracks farther than this from the robot are left out.
        static_range: [m] walls and pillars farther than this are left out.
        margin: [m] added to robot radius + body radius of every pedestrian disc.
        safety_distance_factor: [-] share of a track's semantic safety distance added to its disc (0: off).
        sigma_inflation: [-] standard deviations of the predicted position added to a disc's radius.
        max_inflation: [m] cap of that addition.
        static_margin: [m] clearance kept from walls and pillars beyond the robot radius.
        w_goal: [1/m] weight of the smoothed distance to the subgoal at each step.
        w_terminal: [1/m] extra weight of that distance at the last step.
        goal_smoothing: [m] ε of the smoothed distance sqrt(d² + ε²) − ε.
        w_heading: [-] weight of 1 − cos(heading error to the subgoal) at each step (its smoothed form).
        heading_fade: [m] closer to the subgoal than this, ``w_heading`` fades linearly to 0 (0 when waiting).
        w_turn: [s²/rad²] weight of w² per step.
        w_dv: [s²/m²] weight of (Δv)² between consecutive commands.
        w_dw: [s²/rad²] weight of (Δw)² between consecutive commands.
        w_slack: [1/m] linear weight of the slacks (violations of the keep-out distances, in metres).
        w_slack_sq: [1/m²] quadratic weight of the slacks.
        slack_decay: [-] the slack weights at step k are scaled by ``slack_decay**k``, in (0, 1].
        wait_tolerance: [m] a subgoal this close to the robot means wait (hold position).
        max_iter: [-] iteration limit of a cold solve: ipopt's iterations (roughly 1.5–3 ms each on a
            2-core machine; a warm-started solve takes 1–3, a hard cold one 10–30), or SQP steps with
            ``solver="rti"``.
        max_solve_time: [s] wall-clock budget of one solve (ipopt's ``max_wall_time``); a solve over
            it is not used. ``None`` (default): no budget, so that episodes do not depend on the
            machine's load and replay bit for bit; set it for real-time use.
        tol: [-] ipopt's convergence tolerance.
        mu_init: [-] ipopt's initial barrier parameter on warm-started solves (``"monotone"`` only).
        mu_strategy: ipopt's barrier update, ``"adaptive"`` or ``"monotone"``.
        warm_max_iter: [-] iterations of a warm-started ipopt solve (rti: one QP); if it has not converged, the
            solve restarts cold from the same primal guess (within ``max_iter`` more iterations).
            Warm starts converge in 1–3 iterations, but in hard cases (a close pass between
            people) they need 40–70 where a cold start needs 15–25.
        warm_start_duals: warm-start ipopt's multipliers as well as the primal point.
        fallback: ``"shift"`` (the previous plan shifted on, if still clear, else brake) or ``"brake"``.
        solver: how the NLP is solved, one of :data:`SOLVERS` (costs and outcomes in the module docstring).
        perception: ``"tracker"`` (Kalman tracker on noisy detections) or ``"truth"`` (true
            positions and velocities; an ablation), see :data:`PERCEPTIONS`.
        tracker: the tracker's and detection model's settings (a dict is accepted).
    """

    horizon: int = 20
    dt: float | None = 0.2
    n_pedestrians: int = 8
    n_walls: int = 4
    n_circles: int = 3
    pedestrian_range: float = 6.0
    static_range: float = 3.0
    margin: float = 0.1
    safety_distance_factor: float = 0.0
    sigma_inflation: float = 0.0
    max_inflation: float = 0.3
    static_margin: float = 0.05
    w_goal: float = 1.0
    w_terminal: float = 2.0
    goal_smoothing: float = 0.1
    w_heading: float = 0.5
    heading_fade: float = 0.5
    w_turn: float = 0.02
    w_dv: float = 2.0
    w_dw: float = 0.3
    w_slack: float = 200.0
    w_slack_sq: float = 2000.0
    slack_decay: float = 0.9
    wait_tolerance: float = 0.05
    max_iter: int = 30
    max_solve_time: float | None = None
    tol: float = 1e-4
    mu_init: float = 1e-3
    mu_strategy: str = "adaptive"
    warm_max_iter: int = 8
    warm_start_duals: bool = True
    fallback: str = "shift"
    solver: str = "ipopt"
    perception: str = "tracker"
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        if isinstance(self.tracker, dict):
            object.__setattr__(self, "tracker", TrackerConfig(**self.tracker))

        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"MPCConfig.{name}={getattr(self, name)!r} is invalid; allowed: {allowed}")

        counts = {"horizon": 2, "n_pedestrians": 1, "n_walls": 0, "n_circles": 0, "max_iter": 1, "warm_max_iter": 1}
        for f in fields(self):
            name, value = f.name, getattr(self, f.name)
            if name in counts:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < counts[name]:
                    raise bad(name, f"an integer >= {counts[name]}")
            elif name in ("fallback", "perception", "mu_strategy", "solver"):
                allowed = {
                    "fallback": ("shift", "brake"),
                    "perception": PERCEPTIONS,
                    "solver": SOLVERS,
                }.get(name, ("adaptive", "monotone"))
                if value not in allowed:
                    raise bad(name, f"one of {list(allowed)}")
            elif name == "warm_start_duals":
                if not isinstance(value, bool):
                    raise bad(name, "True or False")
            elif name == "tracker":
                if not isinstance(value, TrackerConfig):
                    raise bad(name, "a TrackerConfig or a dict of its fields")
            elif name in ("dt", "max_solve_time") and value is None:
                continue
            elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise bad(name, "a finite number")
        positive = (
            "dt",
            "heading_fade",
            "pedestrian_range",
            "static_range",
            "goal_smoothing",
            "max_solve_time",
            "tol",
            "mu_init",
        )
        for name in positive:
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise bad(name, "a number > 0")
        for name in (
            "margin",
            "safety_distance_factor",
            "sigma_inflation",
            "max_inflation",
            "static_margin",
            "w_goal",
            "w_terminal",
            "w_heading",
            "w_turn",
            "w_dv",
            "w_dw",
            "w_slack",
            "w_slack_sq",
            "wait_tolerance",
        ):
            if not getattr(self, name) >= 0:
                raise bad(name, "a number >= 0")
        if not 0 < self.slack_decay <= 1:
            raise bad("slack_decay", "a factor in (0, 1]")
        if not self.w_slack + self.w_slack_sq > 0:
            raise bad("w_slack", "a number >= 0 with w_slack + w_slack_sq > 0 (the slacks must cost something)")
