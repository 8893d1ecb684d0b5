"""The MPC baseline's settings: :class:`MPCConfig` and the choices of its fields (:mod:`baselines.mpc` runs it)."""

from __future__ import annotations

from dataclasses import dataclass

from baselines.tracking import TrackerConfig
from hybridnav.settings import Rule, boolean, checked_init, config, integer, number, one_of, optional, setting

__all__ = ["FALLBACKS", "MU_STRATEGIES", "PERCEPTIONS", "SLACKS", "SOLVERS", "MPCConfig"]

PERCEPTIONS = ("tracker", "truth")
"""Where the MPC's pedestrians come from: the Kalman tracker on noisy detections, or the true state (ablation)."""

SOLVERS = ("ipopt", "rti")
"""How the MPC's NLP is solved: ipopt (interior point, sparse) or ``"rti"`` (SQP real-time iterations: one QP per
step with hpipm, warm-started from the shifted previous solution)."""

SLACKS = ("each", "kind")
"""How the keep-out constraints are softened: one slack per constraint and step (``"each"``: every violation is
priced), or one per kind of constraint (pedestrians, walls, pillars) and step (``"kind"``: the largest violation of
each kind is priced; a real-time QP with 3 instead of ``n_pedestrians + n_walls + n_circles`` slack controls per
stage, about half the time per QP)."""

FALLBACKS = ("shift", "brake")
"""What the MPC does when a solve fails: the previous plan shifted on (if still clear, else brake), or brake."""

MU_STRATEGIES = ("adaptive", "monotone")
"""ipopt's barrier updates."""


def _weight(default: float, unit: str | None, doc: str) -> float:
    """A cost weight: a finite number >= 0."""
    return setting(default, unit=unit, check=number(ge=0), doc=doc)


@checked_init(
    rules=[
        Rule(
            "w_slack",
            "w_slack + w_slack_sq > 0 (the slacks must cost something)",
            lambda c: c.w_slack + c.w_slack_sq > 0,
        ),
    ],
)
@dataclass(frozen=True)
class MPCConfig:
    """Settings of :class:`MPCPlanner`; validated at construction (errors name the field)."""

    horizon: int = setting(20, unit="steps", check=integer(ge=2), doc="prediction horizon N (``horizon × dt`` seconds)")
    dt: float | None = setting(
        0.2,
        unit="s",
        check=optional(number(gt=0)),
        doc="step of the prediction model; ``None``: the episode's control period. The default 20 × 0.2 s = 4 s: the "
        "0.22 m/s robot needs about 4 s to step aside from a pedestrian walking at it (a 1.5 s horizon sees the "
        "conflict too late and can only stop)",
    )
    n_pedestrians: int = setting(
        8, check=integer(ge=1), doc="pedestrian discs in the NLP (the nearest tracks; fixed so it is built once)"
    )
    n_walls: int = setting(4, check=integer(ge=0), doc="wall half-planes in the NLP (the nearest wall segments)")
    n_circles: int = setting(
        3, check=integer(ge=0), doc="pillar discs in the NLP (the nearest solid circles of the map)"
    )
    pedestrian_range: float = setting(
        6.0,
        unit="m",
        check=number(gt=0),
        doc="tracks farther than this from the robot, or than twice what it drives over the horizon at ``v_max`` (a "
        "person walking at it as fast) where that is more, are left out",
    )
    static_range: float = setting(
        3.0,
        unit="m",
        check=number(gt=0),
        doc="walls and pillars farther than this, or than what the robot drives over the horizon at ``v_max`` (plus "
        "its radius and ``static_margin``) where that is more, are left out",
    )
    margin: float = _weight(0.1, "m", "added to robot radius + body radius of every pedestrian disc")
    safety_distance_factor: float = _weight(
        0.0, None, "share of a track's semantic safety distance added to its disc (0: off)"
    )
    sigma_inflation: float = _weight(
        0.0, None, "standard deviations of the predicted position added to a disc's radius"
    )
    max_inflation: float = _weight(0.3, "m", "cap of that addition")
    static_margin: float = _weight(0.05, "m", "clearance kept from walls and pillars beyond the robot radius")
    w_goal: float = _weight(1.0, "1/m", "weight of the smoothed distance to the subgoal at each step")
    w_terminal: float = _weight(2.0, "1/m", "extra weight of that distance at the last step")
    goal_smoothing: float = setting(
        0.1, unit="m", check=number(gt=0), doc="ε of the smoothed distance sqrt(d² + ε²) − ε"
    )
    w_heading: float = _weight(
        0.5, None, "weight of 1 − cos(heading error to the subgoal) at each step (its smoothed form)"
    )
    heading_fade: float = setting(
        0.5,
        unit="m",
        check=number(gt=0),
        doc="closer to the subgoal than this, ``w_heading`` fades linearly to 0 (0 when waiting)",
    )
    w_turn: float = _weight(0.02, "s²/rad²", "weight of w² per step")
    w_dv: float = _weight(2.0, "s²/m²", "weight of (Δv)² between consecutive commands")
    w_dw: float = _weight(0.3, "s²/rad²", "weight of (Δw)² between consecutive commands")
    w_slack: float = _weight(200.0, "1/m", "linear weight of the slacks (violations of the keep-out distances, in m)")
    w_slack_sq: float = _weight(2000.0, "1/m²", "quadratic weight of the slacks")
    slack_decay: float = setting(
        0.9, check=number(gt=0, le=1), doc="the slack weights at step k are scaled by ``slack_decay**k``"
    )
    wait_tolerance: float = _weight(0.05, "m", "a subgoal this close to the robot means wait (hold position)")
    reference_steps: int = setting(
        5,
        unit="steps",
        check=integer(ge=1),
        doc="the first steps of the horizon whose commands a reference command pulls (:attr:`MPCPlanner.reference`, "
        "set by a planner that proposes commands: ``baselines.hybrid``)",
    )
    max_iter: int = setting(
        30,
        check=integer(ge=1),
        doc="iteration limit of a cold solve: ipopt's iterations (roughly 1.5–3 ms each on a 2-core machine; a "
        'warm-started solve takes 1–3, a hard cold one 10–30), or SQP steps with ``solver="rti"``',
    )
    max_solve_time: float | None = setting(
        None,
        unit="s",
        check=optional(number(gt=0)),
        doc="wall-clock budget of one solve (ipopt's ``max_wall_time``); a solve over it is not used. ``None`` "
        "(default): no budget, so that episodes do not depend on the machine's load and replay bit for bit; set it "
        "for real-time use",
    )
    tol: float = setting(1e-4, check=number(gt=0), doc="ipopt's convergence tolerance")
    mu_init: float = setting(
        1e-3,
        check=number(gt=0),
        doc='ipopt\'s initial barrier parameter on warm-started solves (``"monotone"`` only)',
    )
    mu_strategy: str = setting("adaptive", check=one_of(MU_STRATEGIES), doc="ipopt's barrier update")
    warm_max_iter: int = setting(
        8,
        check=integer(ge=1),
        doc="iterations of a warm-started ipopt solve (rti: ``rti_iterations``); if it has not converged, the solve "
        "restarts cold from the same primal guess (within ``max_iter`` more iterations). Warm starts converge in 1–3 "
        "iterations, but in hard cases (a close pass between people) they need 40–70 where a cold start needs 15–25",
    )
    warm_start_duals: bool = setting(
        True, check=boolean(), doc="warm-start ipopt's multipliers as well as the primal point"
    )
    fallback: str = setting(
        "shift",
        check=one_of(FALLBACKS),
        doc='``"shift"`` (the previous plan shifted on, if still clear, else brake) or ``"brake"``',
    )
    solver: str = setting(
        "rti", check=one_of(SOLVERS), doc="how the NLP is solved (costs and outcomes: :mod:`baselines.mpc`)"
    )
    rti_iterations: int = setting(
        1,
        check=integer(ge=1),
        doc='SQP steps (one QP each) of a warm-started control step with ``solver="rti"`` (1: the real-time '
        "iteration); a cold start takes up to ``max_iter``",
    )
    rescue: float | None = setting(
        0.01,
        unit="m",
        check=optional(number(ge=0)),
        doc='with ``solver="rti"``: a real-time iterate that fails, would collide, or violates a keep-out distance by '
        "more than this (its largest slack) is solved again by ipopt on the same NLP, from that iterate, and "
        "ipopt's solution drives where it passes the checks. ``None``: never (the real-time iterate or a fallback). "
        'With ``solver="ipopt"`` it has no effect (ipopt solves every step)',
    )
    rescue_reversal: float | None = setting(
        None,
        unit="rad/s",
        check=optional(number(ge=0, inf=True)),
        doc='with ``solver="rti"`` and ``rescue`` set: a real-time iterate whose first turn rate reverses the last '
        "command's, both at least this in size, is solved again by ipopt as ``rescue`` solves one in doubt (one "
        "undamped QP step per control step swings the turn rate around the converged plan where the turn is "
        "marginal). ``None`` or ``inf`` (a protocol's spelling: TOML has no None): never",
    )
    slacks: str | None = setting(
        None,
        check=optional(one_of(SLACKS)),
        doc='how the keep-out constraints are softened (see :data:`SLACKS`); ``None``: ``"each"`` with ipopt, '
        '``"kind"`` with rti',
    )
    perception: str = setting(
        "tracker",
        check=one_of(PERCEPTIONS),
        doc='``"tracker"`` (Kalman tracker on noisy detections) or ``"truth"`` (true positions and velocities; an '
        "ablation)",
    )
    tracker: TrackerConfig = setting(
        default_factory=TrackerConfig,
        check=config(TrackerConfig),
        doc="the tracker's and detection model's settings",
    )

    @property
    def slack_layout(self) -> str:
        """The slack layout in use: :attr:`slacks`, or the solver's default (``"each"`` ipopt, ``"kind"`` rti)."""
        if self.slacks is not None:
            return self.slacks
        return "kind" if self.solver == "rti" else "each"
