"""The MPC baseline: casadi nonlinear model predictive control with Kalman-tracked pedestrians.

Each step, :class:`MPCPlanner` updates its :class:`~baselines.tracking.Tracker`
with noisy detections of the observed humans and solves one nonlinear
program (multiple shooting over ``horizon`` steps of ``dt``, variables and
constraints ordered stage by stage) with ipopt or by one SQP real-time
iteration (``MPCConfig.solver``, see *Solvers* below):

* model: the robot's own :func:`hybridnav.sim.robot.unicycle_step`, evaluated
  with ``casadi.sin``/``cos`` (:func:`casadi_step`): the MPC predicts with the
  same kinematics the world steps with;
* cost: progress to the task's current subgoal (a smoothed distance summed
  over the horizon, plus a terminal term), facing it, turn rate, and changes of the
  command (the first against the last applied command); the subgoal being
  the robot's own position means *wait*, and the cost then holds it still;
* pedestrians: the ``n_pedestrians`` nearest confirmed tracks, predicted
  at constant velocity, as keep-out discs of radius robot radius + body
  radius + ``margin`` (+ ``safety_distance_factor`` × the semantic safety
  distance, + ``sigma_inflation`` standard deviations of the predicted
  position) — soft, with one slack per disc and step, penalised linearly
  and quadratically and less so later in the horizon, so that the problem
  stays solvable when someone walks into the robot (``MPCConfig.slacks``: with ipopt one slack per
  constraint and step; with rti one per kind of constraint — pedestrians, walls, pillars — and step, so
  that the largest violation of each kind is priced and the real-time QP stays small);
* walls: the ``n_walls`` nearest wall segments of the map, each linearised
  at its point nearest to the robot into a half-plane the robot keeps
  ``static_margin`` from; pillars: the ``n_circles`` nearest solid circles
  as keep-out discs (both soft as well);
* bounds: ``v_min..v_max`` and ``±w_max`` of ``EpisodeInfo.robot``; where
  the robot's accelerations are limited (``a_max``, ``alpha_max``), each
  command's change from the one before is bounded by them (the first
  command's over the control period, the robot's own
  :meth:`~hybridnav.sim.robot.RobotConfig.limit`, the others' over the model
  step), in an NLP built with these constraints (the paper's robot has none
  and keeps the NLP without them);
* reach: the walls and pillars within ``static_range``, or within the
  distance the robot drives over the horizon at ``v_max`` (plus its radius
  and ``static_margin``) where that is farther; the tracks within
  ``pedestrian_range``, or within twice that distance (a person walking at
  the robot as fast) where that is farther. The paper's 0.22 m/s robot
  drives 0.9 m over the default 4 s: the settings decide; a robot at
  walking pace drives 4.8 m.

The NLP is built once per planner (every episode-dependent number is a
parameter) and warm-started from the previous solution, shifted by the
time since it was solved, primal and dual (ipopt's ``warm_start_init_point``);
a warm start that has not converged after ``warm_max_iter`` iterations is
restarted cold from the same primal guess.

Solvers (``MPCConfig.solver``):

* ``"ipopt"``: interior point to convergence, as above.
* ``"rti"`` (default): casadi's ``sqpmethod`` with the exact Hessian and hpipm (a
  Riccati-based QP solver that exploits the stage structure; its ``"speed"``
  mode), ``rti_iterations`` full QP steps per control step (default 1, no line
  search) from the shifted previous primal and dual solution; a cold start
  (the first step, or after a brake) iterates up to ``max_iter`` SQP steps.
  Real-time iterations do not converge within a step but track the solution
  over steps; the collision check and the fallback guard each command as
  they do ipopt's. With ``rescue`` (a slack limit in metres, default
  0.01) an iterate that fails, would collide or violates a keep-out distance
  by more than that is solved again by ipopt on the same NLP, from the
  iterate: ipopt's time where the real-time iteration is in doubt, the QP's
  time elsewhere. With ``rescue_reversal`` (a turn rate in rad/s) an
  iterate that reverses the last command's turn is rescued the same way:
  one undamped QP step per control step swings the turn rate back and
  forth around the converged plan where the turn is marginal, and ipopt's
  converged plan (and the next step's warm start from it) does not.

Real-time iterations alone (``rescue=None``) are the weaker MPC; rescued they
succeed as often as ipopt on the same episodes at a fraction of its time,
so they are the default (the paired comparison, and the solvers tried and
left out: ``docs/results.md``). A solve that fails, ends over ``max_solve_time`` (if set), or whose
first step would drive the robot's body into a predicted pedestrian's
(moving out of an overlap is allowed) gives a fallback command instead:
the previous plan shifted on (when it is still clear), else a brake
(``v = 0``). It never raises. Every step's solve time, iterations, status
and fallback land in :attr:`MPCPlanner.stats`.

The default horizon is 20 steps of 0.2 s (4 s, while the world steps at
0.1 s): at 0.22 m/s the robot needs about 4 s to step out of the way of a
pedestrian walking at it, and with a 1.5 s horizon it sees the conflict
only when stopping is all it can do.

>>> from hybridnav import scenarios, run_episode
>>> res = run_episode(scenarios.make("random", seed=1), MPCPlanner(horizon=15))  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from baselines.mpc_config import MPCConfig
from baselines.tracking import Tracker, TrackSet
from hybridnav.interface import Command, EpisodeInfo, Observation
from hybridnav.sim.robot import RobotConfig, unicycle_step, wrap_angle

__all__ = ["MPCPlanner", "Reference", "casadi_step"]

# hpipm's interior-point iterations per QP: a real-time QP that needs more (a hard, barely convex one) costs
# 15-30 ms at 100; its iterate after 20 is still checked for collisions before it drives the robot.
_HPIPM = {"iter_max": 20, "warm_start": 1, "mode": "speed"}
_MAX_ITER = "Maximum_Iterations_Exceeded"  # the return status of ipopt and sqpmethod at their iteration limit
_FAR = 30.0  # [m] offset of the unused pedestrian slots from the robot (their constraints are then inactive)
_EPS2 = 1e-4  # [m²] keeps sqrt smooth at zero distance
_SEED_TAG = 0x4D5043  # "MPC": mixed with the episode seed for the detection noise generator


def casadi_step(dt: float | None = None) -> ca.Function:
    """The robot's motion model as a casadi ``Function`` ``(x[3], u[2], dt) -> x_next[3]``.

    Built by calling :func:`hybridnav.sim.robot.unicycle_step` with casadi's
    ``sin``/``cos``: the one definition of the robot's kinematics. With a
    number ``dt`` [s] the function takes only ``(x, u)``.
    """
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    h = ca.SX.sym("dt") if dt is None else float(dt)
    nxt = ca.vertcat(*unicycle_step(x[0], x[1], x[2], u[0], u[1], h, sin=ca.sin, cos=ca.cos))
    if dt is not None:
        return ca.Function("unicycle_step", [x, u], [nxt], ["x", "u"], ["x_next"])
    return ca.Function("unicycle_step", [x, u, h], [nxt], ["x", "u", "dt"], ["x_next"])


class Reference(NamedTuple):
    """A command the MPC's first ``MPCConfig.reference_steps`` are pulled towards: ``weight`` × the squared error
    of each axis over the robot's limit on it, beside the cost's other terms (the keep-out constraints stay)."""

    command: Command
    weight: float


class _NLP:
    """The MPC's nonlinear program, built once: variables, parameters, solvers and the index maps to pack them.

    The variables are ordered by stage, as structure-exploiting solvers (hpipm) need:
    ``[z_0, u_0, z_1, u_1, ..., z_{N-1}, u_{N-1}, z_N]`` with the state ``z = (x, y, θ, v_prev, w_prev)``
    (the previous command rides along, so that the cost of command changes couples no two stages)
    and the control ``u = (v, w, slacks)``; ``z_0`` is fixed by its bounds to the robot's pose and
    last command. The constraints are ordered the same way: per stage, the dynamics gap
    ``f(z_k, u_k) − z_{k+1}``, then the soft keep-out constraints on the predicted next pose
    ``f(z_k, u_k)`` (equal to ``z_{k+1}`` wherever the dynamics hold, so the problem is the one of
    multiple shooting over states 1..N).
    """

    NX = 5  # [-] state size per stage: pose (3) and the previous command (2)

    def __init__(self, c: MPCConfig, ramp: bool = False):
        n, k, m, nc = c.horizon, c.n_pedestrians, c.n_walls, c.n_circles
        self.ramp = ramp  # whether each stage bounds the change of its command (the robot's acceleration limits)
        self.n_ramp = 2 if ramp else 0  # those constraints per stage: Δv, Δw
        self.n, self.k, self.m, self.nc = n, k, m, nc
        self.n_soft = k + m + nc  # soft constraints per step
        # Each soft constraint's slack: its own, or its kind's (pedestrians, walls, pillars; see SLACKS).
        if c.slack_layout == "each":
            slot = list(range(self.n_soft))
        else:
            kinds = [kind for kind, count in enumerate((k, m, nc)) if count]
            slot = [kinds.index(kind) for kind, count in enumerate((k, m, nc)) for _ in range(count)]
        self.n_slack = max(slot, default=-1) + 1  # slacks per step
        self.nu = 2 + self.n_slack
        self.rti = c.solver == "rti"
        step = casadi_step()
        z = [ca.SX.sym(f"z{i}", self.NX) for i in range(n + 1)]
        u = [ca.SX.sym(f"u{i}", self.nu) for i in range(n)]
        target, h = ca.SX.sym("target", 2), ca.SX.sym("dt")
        w_heading = ca.SX.sym("w_heading")  # faded out near the target: facing a point you stand on is undefined
        ped = ca.SX.sym("ped", 3, k * n)  # per (step, disc): centre x, y and keep-out radius
        wall = ca.SX.sym("wall", 3, m)  # per half-plane: normal x, y and offset (n·p >= offset)
        circle = ca.SX.sym("circle", 3, nc)  # per pillar: centre x, y and keep-out radius
        ref = ca.SX.sym("ref", 4)  # a reference command (v, w) and each axis' weight (0: none; MPCPlanner.reference)

        eps = c.goal_smoothing
        cost = 0
        g = []
        for i in range(n):
            zi, ui, si = z[i], u[i], u[i][2:]
            soft = []
            nxt = step(zi[:3], ui[:2], h)
            g.append(z[i + 1] - ca.vertcat(nxt, ui[:2]))
            for j in range(k):
                col = ped[:, i * k + j]
                d2 = (nxt[0] - col[0]) ** 2 + (nxt[1] - col[1]) ** 2
                # Distance (not squared distance) keeps the slack in metres and the constraint well scaled.
                soft.append(ca.sqrt(d2 + _EPS2) - col[2])
            for j in range(m):
                soft.append(wall[0, j] * nxt[0] + wall[1, j] * nxt[1] - wall[2, j])
            for j in range(nc):
                d2 = (nxt[0] - circle[0, j]) ** 2 + (nxt[1] - circle[1, j]) ** 2
                soft.append(ca.sqrt(d2 + _EPS2) - circle[2, j])
            g.extend(expr + si[slot[j]] for j, expr in enumerate(soft))
            if ramp:  # the command's change from the previous one (z_i carries it), bounded by lbg/ubg
                g.extend([ui[0] - zi[3], ui[1] - zi[4]])
            # Violations soon weigh more than violations late in the horizon.
            weight = c.slack_decay**i
            cost += weight * (c.w_slack * ca.sum1(si) + c.w_slack_sq * ca.sumsqr(si))
            xi = z[i + 1]
            dx, dy = target[0] - xi[0], target[1] - xi[1]
            smooth = ca.sqrt(dx**2 + dy**2 + eps**2)
            dist = smooth - eps
            # 1 - cos(heading error), smoothed: turning to face the target pays before moving does.
            facing = 1 - (dx * ca.cos(xi[2]) + dy * ca.sin(xi[2])) / smooth
            cost += c.w_goal * dist + w_heading * facing + c.w_turn * ui[1] ** 2
            cost += c.w_dv * (ui[0] - zi[3]) ** 2 + c.w_dw * (ui[1] - zi[4]) ** 2
            if i < c.reference_steps:
                cost += ref[2] * (ui[0] - ref[0]) ** 2 + ref[3] * (ui[1] - ref[1]) ** 2
        cost += c.w_terminal * dist
        w = ca.vertcat(*[v for i in range(n) for v in (z[i], u[i])], z[n])
        p = ca.vertcat(target, h, w_heading, ca.vec(ped), ca.vec(wall), ca.vec(circle), ref)
        self.n_w, self.n_p = w.shape[0], p.shape[0]
        self.n_stage = self.NX + self.nu  # variables per stage (z_k, u_k)
        self.n_g_step = self.NX + self.n_soft + self.n_ramp  # constraints per step: dynamics, soft ones, changes
        self.lbg = np.zeros(n * self.n_g_step)
        self.ubg = np.tile(np.r_[np.zeros(self.NX), np.full(self.n_soft, np.inf), np.zeros(self.n_ramp)], n)
        problem = {"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)}
        self.cold, self.warm = _solvers(c, problem)
        # ipopt on the same NLP, for the real-time iterates that MPCConfig.rescue sends back
        self.rescue = (
            ca.nlpsol("mpc_rescue", "ipopt", problem, _ipopt_options(c)) if self.rti and c.rescue is not None else None
        )

    def ramp_bounds(self, first: np.ndarray, later: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)`` with the command changes bounded by ``±first`` ``(2,)`` at stage 0 and ``±later`` after."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        if self.ramp:
            at = np.arange(self.n) * self.n_g_step + self.NX + self.n_soft
            change = np.vstack([first, np.broadcast_to(later, (self.n - 1, 2))])
            for j in range(2):
                lbg[at + j], ubg[at + j] = -change[:, j], change[:, j]
        return lbg, ubg

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(U (N, 2), X (N, 3) states 1..N, slacks (N, slacks per step))`` from a primal vector."""
        n = self.n
        stages = w[: n * self.n_stage].reshape(n, self.n_stage)
        states = np.vstack([stages[1:, : self.NX], w[n * self.n_stage :][None]])
        return stages[:, self.NX : self.NX + 2], states[:, :3], stages[:, self.NX + 2 :]

    def pack(self, z: np.ndarray, u: np.ndarray, slacks: np.ndarray) -> np.ndarray:
        """A primal vector from states ``z (N + 1, 5)``, controls ``u (N, 2)`` and slacks ``(N, slacks per step)``."""
        return np.concatenate([np.hstack([z[:-1], u, slacks]).ravel(), z[-1]])

    def shift(self, v: np.ndarray, g_like: bool, s: int) -> np.ndarray:
        """Shift a primal/``lam_x`` (``g_like=False``) or ``lam_g`` vector by ``s`` steps, repeating the last step."""
        n = self.n
        if s <= 0:
            return v.copy()
        s = min(s, n - 1)
        width = self.n_g_step if g_like else self.n_stage
        b = v[: n * width].reshape(n, width)
        return np.concatenate([b[s:].ravel(), np.repeat(b[-1:], s, axis=0).ravel(), v[n * width :]])


_QUIET = {"print_time": False, "error_on_fail": False}


def _ipopt_options(c: MPCConfig) -> dict[str, Any]:
    """ipopt's options of a cold solve."""
    base = _QUIET | {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": c.max_iter,
        "ipopt.tol": c.tol,
        "ipopt.acceptable_tol": 10 * c.tol,
        "ipopt.mu_strategy": c.mu_strategy,
    }
    if c.max_solve_time is not None:
        base["ipopt.max_wall_time"] = c.max_solve_time
    return base


def _solvers(c: MPCConfig, problem: dict[str, Any]) -> tuple[ca.Function, ca.Function]:
    """The cold-start and warm-start solvers of ``problem`` for ``c.solver`` (see :data:`SOLVERS`)."""
    if c.solver == "ipopt":
        base = _ipopt_options(c)
        warm = base | {
            "ipopt.max_iter": c.warm_max_iter,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.mu_init": c.mu_init,
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_bound_frac": 1e-6,
            "ipopt.warm_start_slack_bound_push": 1e-6,
            "ipopt.warm_start_slack_bound_frac": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
        }
        return ca.nlpsol("mpc_cold", "ipopt", problem, base), ca.nlpsol("mpc_warm", "ipopt", problem, warm)
    base = _QUIET | {
        "qpsol": "hpipm",
        "qpsol_options": {"hpipm": _HPIPM, "error_on_fail": False},
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "max_iter": c.max_iter,
        "tol_pr": c.tol,
        "tol_du": c.tol,
    }
    warm = base | {"max_iter": c.rti_iterations, "max_iter_ls": 0}  # full QP steps: real-time iterations
    return ca.nlpsol("mpc_cold", "sqpmethod", problem, base), ca.nlpsol("mpc_warm", "sqpmethod", problem, warm)


@dataclass
class _Plan:
    """A solved plan: controls ``(N, 2)``, the solver's primal/dual vectors, and the time [s] since it was solved."""

    u: np.ndarray
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    elapsed: float = 0.0

    def index(self, dt: float) -> int:
        """The plan step (of ``dt`` [s]) the robot is in now."""
        return int(self.elapsed / dt + 1e-9)


class MPCPlanner:
    """Nonlinear MPC with tracked pedestrians as soft keep-out discs (see the module docstring).

    Args:
        config: the settings; or give them as keyword arguments
            (``MPCPlanner(horizon=20, tracker={"dropout": 0.1})``), which is
            how :func:`~hybridnav.planners.make_planner` calls it.

    Attributes:
        stats: one dict per :meth:`act` call of the current episode:
            ``step``, ``time`` [s] (the whole call), ``solve_time`` [s] (the solver's call, wall
            clock), ``solve_cpu_time`` [s] (the same, process CPU time),
            ``tracker_time`` [s], ``iterations`` (both attempts), ``restarted`` (the warm
            start failed and a cold solve followed), ``rescued`` (ipopt's solution drove in place of a real-time
            iterate in doubt, ``MPCConfig.rescue``), ``reversed`` (the iterate reversed the turn rate,
            ``MPCConfig.rescue_reversal``), ``status`` (the solver's return
            status, ``"exception: ..."`` or ``"non-finite input"``), ``fallback`` (bool), ``reason``
            (``""``, ``"solver"``, ``"budget"``, ``"collision"``),
            ``slack_max`` and ``n_tracks``.
        tracker: the pedestrian tracker.
        reference: a command the next :meth:`act`'s first ``reference_steps`` are pulled towards, and how hard
            (:class:`Reference`), set by a planner that proposes commands (``baselines.hybrid``); ``None``: no pull.
    """

    def __init__(self, config: MPCConfig | None = None, **settings: Any):
        if config is not None and settings:
            config = dataclasses.replace(config, **settings)
        self.config = config if config is not None else MPCConfig(**settings)
        self._nlp = _NLP(self.config)
        self._nlps = {False: self._nlp}  # built by whether the command changes are bounded (reset picks)
        self._lbg, self._ubg = self._nlp.lbg, self._nlp.ubg
        self._static_range = self.config.static_range
        self._pedestrian_range = self.config.pedestrian_range
        self.stats: list[dict[str, Any]] = []
        self.reference: Reference | None = None
        self.tracker = Tracker(self.config.tracker)
        self._info: EpisodeInfo | None = None
        self._limits = RobotConfig()
        self._lbx = self._ubx = np.zeros(0)  # the variable bounds but z_0's (the episode's limits): reset()
        self._dt = 0.1
        self._control_dt = 0.1
        self._plan: _Plan | None = None
        self._pillars = np.zeros((0, 3))
        self._segments = np.zeros((0, 4))

    # ------------------------------------------------------------------ episode
    def reset(self, info: EpisodeInfo) -> None:
        """Take the episode's robot limits, time step and map; seed the detection noise from ``info.seed``."""
        c = self.config
        self._info = info
        self._limits = lim = info.robot
        ramp = lim.accelerates
        if ramp not in self._nlps:
            self._nlps[ramp] = _NLP(c, ramp)
        self._nlp = self._nlps[ramp]
        self._lbx, self._ubx = self._limit_bounds()
        self._dt = c.dt if c.dt is not None else info.dt
        self._control_dt = info.dt
        accelerations = np.array([lim.a_max, lim.alpha_max])
        self._lbg, self._ubg = self._nlp.ramp_bounds(accelerations * info.dt, accelerations * self._dt)
        reach = lim.v_max * self._dt * self._nlp.n  # [m] the farthest the robot drives over the horizon
        self._static_range = max(c.static_range, reach + lim.radius + c.static_margin)
        self._pedestrian_range = max(c.pedestrian_range, 2.0 * reach)
        self.tracker = Tracker(c.tracker, info.dt, np.random.default_rng([int(info.seed), _SEED_TAG]))
        self._plan = None
        self.stats = []
        self._segments = np.asarray(info.map.segments, dtype=float).reshape(-1, 4)
        self._pillars = np.asarray(info.map.circles, dtype=float).reshape(-1, 3)

    def _referenced(self) -> np.ndarray:
        """The NLP's reference parameters: :attr:`reference`'s command and each axis' weight (its weight over the
        robot's limit on the axis, squared); zero weights while there is none."""
        if self.reference is None:
            return np.zeros(4)
        command, weight, lim = self.reference.command, self.reference.weight, self._limits
        return np.array([command.v, command.w, weight / max(lim.v_max, 1e-3) ** 2, weight / max(lim.w_max, 1e-3) ** 2])

    @property
    def fallback_count(self) -> int:
        """Fallback commands given in the current episode."""
        return sum(1 for s in self.stats if s["fallback"])

    def act(self, obs: Observation) -> Command:
        """One MPC step: track, solve, check, and return the first command (or a fallback)."""
        c, nlp = self.config, self._nlp
        if self._info is None:
            raise RuntimeError("MPCPlanner.act called before reset(info)")
        t_start = time.perf_counter()
        tracks = self._perceive(obs)
        tracker_time = time.perf_counter() - t_start
        x0 = np.array(obs.robot_pose, dtype=float)
        x0[2] = float(wrap_angle(x0[2]))
        discs, bodies = self._discs(x0, tracks, obs.robot_radius)
        walls, circles = self._walls(x0, obs.robot_radius), self._circles(x0, obs.robot_radius)
        sub = np.asarray(obs.subgoal, dtype=float)
        target = x0[:2].copy() if math.dist(sub, x0[:2]) <= c.wait_tolerance else sub
        u_prev = np.asarray(obs.robot_velocity, dtype=float)
        w_heading = c.w_heading * min(1.0, math.dist(target, x0[:2]) / c.heading_fade)
        p = np.concatenate(
            [target, [self._dt, w_heading], discs.ravel("F"), walls.ravel("F"), circles.ravel("F"), self._referenced()]
        )
        lbx, ubx = self._bounds(x0, u_prev)
        args = {"p": p, "lbx": lbx, "ubx": ubx, "lbg": self._lbg, "ubg": self._ubg}
        plan = self._plan
        if plan is not None:
            plan.elapsed += self._control_dt
            age = plan.index(self._dt)
            u0, _, s0 = nlp.split(nlp.shift(plan.w, False, age))
            args["x0"] = self._initial(x0, u_prev, u0, s0)
            if c.warm_start_duals:
                args["lam_x0"] = nlp.shift(plan.lam_x, False, age)
                args["lam_g0"] = nlp.shift(plan.lam_g, True, age)
        else:
            args["x0"] = self._initial(x0, u_prev, self._heuristic(x0, target, u_prev), np.zeros((nlp.n, nlp.n_slack)))
        t_solve, cpu_solve = time.perf_counter(), time.process_time()
        restarted = False
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(args["x0"]))):
            # A non-finite pose, subgoal or track is a failed solve: no solver is asked (some hang on one).
            sol, status, iterations, ok = None, "non-finite input", 0, False
        else:
            sol, status, iterations, ok = _solve(nlp.warm if plan is not None else nlp.cold, args, nlp.rti)
        if plan is not None and not ok and not status.startswith(("Maximum_WallTime", "non-finite")):
            # A warm start that does not converge fast is usually a hard case; there a cold start
            # (default barrier and pushes) from the same primal guess converges in fewer iterations.
            restarted = True
            args = {key: value for key, value in args.items() if key not in ("lam_x0", "lam_g0")}
            sol, status, more, ok = _solve(nlp.cold, args, nlp.rti)
            iterations += more
        reason, w, slack_max = self._judge(sol, ok, time.perf_counter() - t_solve, x0, discs, bodies)
        rescued, reversed_turn = False, not reason and self._reverses(w, u_prev)
        if nlp.rescue is not None and reason != "budget" and (reason or slack_max > c.rescue or reversed_turn):
            # A real-time iterate in doubt: ipopt on the same NLP, from that iterate (or the guess it started from).
            guess = {"x0": w if w is not None else args["x0"]}
            again = {key: value for key, value in args.items() if key not in ("lam_x0", "lam_g0")} | guess
            sol2, status2, more, ok2 = _solve(nlp.rescue, again, False)
            iterations += more
            judged = self._judge(sol2, ok2, time.perf_counter() - t_solve, x0, discs, bodies)
            if not judged[0]:
                (reason, w, slack_max), sol, status, rescued = judged, sol2, status2, True
        solve_time, solve_cpu = time.perf_counter() - t_solve, time.process_time() - cpu_solve
        if reason:
            command = self._fallback(x0, discs, bodies, reason)
        else:
            u_plan = nlp.split(w)[0]
            self._plan = _Plan(u_plan, w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
            command = u_plan[0]
        v = float(np.clip(command[0], self._limits.v_min, self._limits.v_max))
        wz = float(np.clip(command[1], -self._limits.w_max, self._limits.w_max))
        if self._limits.accelerates:  # a brake, a shifted plan or a solution at the solver's tolerance
            v, wz, _ = self._limits.limit(v, wz, float(u_prev[0]), float(u_prev[1]), self._control_dt)
        self.stats.append(
            {
                "step": obs.step,
                "time": time.perf_counter() - t_start,
                "solve_time": solve_time,
                "solve_cpu_time": solve_cpu,
                "tracker_time": tracker_time,
                "iterations": iterations,
                "restarted": restarted,
                "rescued": rescued,
                "reversed": reversed_turn,
                "status": status,
                "fallback": bool(reason),
                "reason": reason,
                "slack_max": slack_max,
                "n_tracks": len(tracks),
            }
        )
        return Command(v, wz)

    def observe(self, obs: Observation) -> None:
        """A step another planner drives (``baselines.gate``): the tracker takes the step's detections as in
        :meth:`act`, nothing is solved, and the plan is dropped, so that the next :meth:`act` starts cold."""
        if self._info is None:
            raise RuntimeError("MPCPlanner.observe called before reset(info)")
        self._perceive(obs)
        self._plan = None

    # ------------------------------------------------------------------ pieces
    def _judge(
        self, sol: Any, ok: bool, solve_time: float, x0: np.ndarray, discs: np.ndarray, bodies: np.ndarray
    ) -> tuple[str, np.ndarray | None, float]:
        """``(reason, w, slack_max)`` of a solve: why its plan may not drive (``""``: it may; ``"solver"``,
        ``"budget"``, ``"collision"``), its primal vector where finite, its largest slack [m] (NaN without a plan)."""
        w = np.asarray(sol["x"]).ravel() if sol is not None and ok else None
        if w is None or not np.all(np.isfinite(w)):
            return "solver", None, math.nan
        budget = self.config.max_solve_time
        if budget is not None and solve_time > budget:
            return "budget", w, math.nan
        u_plan, _, slacks = self._nlp.split(w)
        slack_max = float(slacks.max()) if len(slacks) else 0.0
        return ("collision" if self._collides(x0, u_plan[0], discs, bodies) else ""), w, slack_max

    def _reverses(self, w: np.ndarray | None, u_prev: np.ndarray) -> bool:
        """Whether plan ``w``'s first turn rate reverses the last command's, both at least ``rescue_reversal``."""
        least = self.config.rescue_reversal
        if least is None or w is None:
            return False
        turn, last = float(self._nlp.split(w)[0][0, 1]), float(u_prev[1])
        return min(abs(turn), abs(last)) >= least and turn * last < 0

    def _perceive(self, obs: Observation) -> TrackSet:
        if self.config.perception == "truth":
            h = obs.humans
            n = len(h)
            return TrackSet(
                pos=np.asarray(h.pos, dtype=float),
                vel=np.asarray(h.vel, dtype=float),
                cov=np.zeros((n, 4, 4)),
                radius=np.asarray(h.radius, dtype=float),
                kind=np.asarray(h.kind),
                state=np.asarray(h.state),
                safety_distance=np.asarray(h.safety_distance, dtype=float),
                id=np.asarray(h.id),
                detection_id=np.asarray(h.id),
                misses=np.zeros(n, dtype=np.int64),
            )
        self.tracker.step(obs)
        return self.tracker.estimates()

    def _discs(self, x0: np.ndarray, tracks: TrackSet, robot_radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Pedestrian disc parameters ``(3, N·K)`` (per step, per slot: centre x, y, keep-out radius).

        Also the slots' body radii ``(K,)``, robot + pedestrian (0: unused slot).
        """
        c, n, k = self.config, self._nlp.n, self._nlp.k
        bodies = np.zeros(k)
        out = np.empty((n, k, 3))
        out[:, :, 0] = x0[0] + _FAR
        out[:, :, 1] = x0[1]
        out[:, :, 2] = 0.0
        if len(tracks):
            d = np.hypot(tracks.pos[:, 0] - x0[0], tracks.pos[:, 1] - x0[1])
            near = np.flatnonzero(d <= self._pedestrian_range)
            near = near[np.argsort(d[near], kind="stable")][:k]
            if len(near):
                sub = _subset(tracks, near)
                times = self._dt * np.arange(1, n + 1)
                mean = sub.pos[:, None, :] + sub.vel[:, None, :] * times[None, :, None]
                radius = robot_radius + sub.radius + c.margin + c.safety_distance_factor * sub.safety_distance
                radius = np.repeat(radius[:, None], n, axis=1)
                if c.sigma_inflation > 0 and self.config.perception == "tracker":
                    cov = self.tracker.predict(n, self._dt, sub).cov
                    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(cov)[..., -1], 0.0))
                    radius = radius + np.minimum(c.sigma_inflation * sigma, c.max_inflation)
                out[:, : len(near), :2] = mean.transpose(1, 0, 2)
                out[:, : len(near), 2] = radius.T
                bodies[: len(near)] = robot_radius + sub.radius
        return out.reshape(n * k, 3).T, bodies

    def _walls(self, x0: np.ndarray, robot_radius: float) -> np.ndarray:
        """``(3, M)`` half-planes ``n · p >= offset`` of the nearest wall segments, linearised at ``x0``.

        Each segment's point nearest to the robot gives the normal (towards
        the robot); the robot's centre keeps ``robot_radius + static_margin``
        from the line through that point, normal to it. Unused rows hold
        ``x >= x0 - 100 m``.
        """
        c, m = self.config, self._nlp.m
        out = np.empty((m, 3))
        out[:] = (1.0, 0.0, x0[0] - 100.0)
        seg = self._segments
        if m == 0 or len(seg) == 0:
            return out.T
        p = x0[:2]
        a, ab = seg[:, :2], seg[:, 2:] - seg[:, :2]
        length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / length2, 0.0, 1.0)
        q = a + t[:, None] * ab
        gap = np.hypot(p[0] - q[:, 0], p[1] - q[:, 1])
        keep = np.flatnonzero(gap <= self._static_range)
        keep = keep[np.argsort(gap[keep], kind="stable")][:m]
        for row, i in enumerate(keep):
            if gap[i] > 1e-6:
                nrm = (p - q[i]) / gap[i]
            else:  # on the wall: either side of the segment will do
                nrm = np.array([-ab[i, 1], ab[i, 0]]) / math.sqrt(length2[i])
            out[row] = (nrm[0], nrm[1], float(nrm @ q[i]) + robot_radius + c.static_margin)
        return out.T

    def _circles(self, x0: np.ndarray, robot_radius: float) -> np.ndarray:
        """``(3, C)`` keep-out discs (centre, radius + robot radius + ``static_margin``) of the nearest pillars."""
        c, nc = self.config, self._nlp.nc
        out = np.empty((nc, 3))
        out[:] = (x0[0] + _FAR, x0[1], 0.0)
        circ = self._pillars
        if nc == 0 or len(circ) == 0:
            return out.T
        gap = np.hypot(circ[:, 0] - x0[0], circ[:, 1] - x0[1]) - circ[:, 2]
        keep = np.flatnonzero(gap <= self._static_range)
        keep = keep[np.argsort(gap[keep], kind="stable")][:nc]
        out[: len(keep), :2] = circ[keep, :2]
        out[: len(keep), 2] = circ[keep, 2] + robot_radius + c.static_margin
        return out.T

    def _limit_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds from the robot's ``v``, ``w`` limits, every state free (``z_0`` is :meth:`_bounds`')."""
        nlp, lim = self._nlp, self._limits
        free = np.full((nlp.n + 1, nlp.NX), np.inf)
        ones = np.ones((nlp.n, 1))
        lbx = nlp.pack(-free, ones * [lim.v_min, -lim.w_max], np.zeros((nlp.n, nlp.n_slack)))
        ubx = nlp.pack(free, ones * [lim.v_max, lim.w_max], np.full((nlp.n, nlp.n_slack), np.inf))
        return lbx, ubx

    def _bounds(self, x0: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: ``z_0`` fixed to the pose ``x0`` and the last command ``u_prev``; ``v``, ``w`` limits."""
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[: self._nlp.NX] = ubx[: self._nlp.NX] = np.r_[x0, u_prev]  # z_0 leads the primal vector
        return lbx, ubx

    def _rollout(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """States 1..N ``(N, 3)`` from ``x0`` under controls ``u`` ``(N, 2)`` (the world's kinematics)."""
        xs = np.empty((len(u), 3))
        x, y, th = x0
        for i, (v, w) in enumerate(u):
            x, y, th = unicycle_step(x, y, th, v, w, self._dt)
            xs[i] = x, y, th
        return xs

    def _initial(self, x0: np.ndarray, u_prev: np.ndarray, u: np.ndarray, slacks: np.ndarray) -> np.ndarray:
        """A primal guess: the controls ``u (N, 2)`` clipped to the limits, the states rolled out from ``x0``."""
        lim = self._limits
        u = np.column_stack([np.clip(u[:, 0], lim.v_min, lim.v_max), np.clip(u[:, 1], -lim.w_max, lim.w_max)])
        z = np.vstack([np.r_[x0, u_prev], np.hstack([self._rollout(x0, u), u])])
        return self._nlp.pack(z, u, np.maximum(slacks, 0.0))

    def _heuristic(self, x0: np.ndarray, target: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """A cold-start guess: turn towards the target, drive when facing it (changing speed as the robot can,
        from the last command ``u_prev``)."""
        lim, n = self._limits, self._nlp.n
        u = np.zeros((n, 2))
        x, y, th = x0
        v_prev, w_prev = float(u_prev[0]), float(u_prev[1])
        for i in range(n):
            dx, dy = target[0] - x, target[1] - y
            if math.hypot(dx, dy) < 1e-3:
                break
            err = float(wrap_angle(math.atan2(dy, dx) - th))
            w = float(np.clip(2.0 * err, -lim.w_max, lim.w_max))
            v = lim.v_max * max(0.0, math.cos(err)) * min(1.0, math.hypot(dx, dy) / (lim.v_max * self._dt))
            if lim.accelerates:
                v, w, _ = lim.limit(v, w, v_prev, w_prev, self._control_dt if i == 0 else self._dt)
                v_prev, w_prev = v, w
            u[i] = v, w
            x, y, th = unicycle_step(x, y, th, v, w, self._dt)
        return u

    def _collides(self, x0: np.ndarray, u: np.ndarray, discs: np.ndarray, bodies: np.ndarray) -> bool:
        """Whether the command ``u`` drives the robot's body into a predicted pedestrian's body.

        True when, after one step, the robot overlaps the pedestrian's
        predicted body and is nearer to it than it would be without moving
        (moving out of an overlap is an escape, not a collision).
        """
        x1 = unicycle_step(x0[0], x0[1], x0[2], float(u[0]), float(u[1]), self._dt)
        k = self._nlp.k
        cx, cy = discs[0, :k], discs[1, :k]  # step 1, every slot
        d1 = np.hypot(cx - x1[0], cy - x1[1])
        d0 = np.hypot(cx - x0[0], cy - x0[1])
        return bool(np.any((bodies > 0) & (d1 < bodies) & (d1 < d0)))

    def _fallback(self, x0: np.ndarray, discs: np.ndarray, bodies: np.ndarray, reason: str) -> np.ndarray:
        """The previous plan shifted on when it is still clear (``fallback="shift"``), else a brake."""
        plan = self._plan
        if (
            plan is not None
            and self.config.fallback == "shift"
            and reason != "collision"
            and plan.index(self._dt) < self._nlp.n
            and not self._collides(x0, plan.u[plan.index(self._dt)], discs, bodies)
        ):
            return plan.u[plan.index(self._dt)]
        self._plan = None  # the next solve starts cold
        return np.zeros(2)


def _solve(solver: ca.Function, args: dict[str, Any], rti: bool) -> tuple[Any, str, int, bool]:
    """Call a solver; returns ``(solution or None, status, iterations, success)``, never raises.

    With ``rti`` (SQP real-time iterations) the iterate after the last allowed iteration is a success:
    the scheme takes a fixed number of QP steps rather than converging within each control step.
    """
    try:
        sol = solver(**args)
        st = solver.stats()
        status = str(st["return_status"])
        return sol, status, int(st["iter_count"]), bool(st["success"]) or (rti and status == _MAX_ITER)
    except Exception as err:  # casadi raises on evaluation errors; a failure is a fallback, never a crash
        return None, f"exception: {type(err).__name__}", 0, False


def _subset(t: TrackSet, idx: np.ndarray) -> TrackSet:
    return TrackSet(**{f.name: getattr(t, f.name)[idx] for f in fields(t)})
