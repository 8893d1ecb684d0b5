"""The casadi MPC baseline: its model, its closed-loop behaviour, its limits and its fallback."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from baselines.mpc import MPCPlanner, casadi_step
from baselines.mpc_config import SOLVERS, MPCConfig
from baselines.tracking import TrackerConfig
from eval.metrics import turn_flips
from hybridnav import run_episode, scenarios
from hybridnav.agents.train import VALIDATION_SEED_OFFSET, held_out
from hybridnav.episode import Episode
from hybridnav.planners import Command, Humans, make_planner
from hybridnav.sim.pedestrians import PedType, SocialForceConfig, SocialState
from hybridnav.sim.robot import ROBOT_PROFILES, Robot, RobotConfig, unicycle_step, wrap_angle
from hybridnav.sim.world import WorldConfig
from hybridnav.tasks import OUTCOMES, TASKS


@pytest.fixture(
    scope="module",
    params=[{"solver": s} for s in SOLVERS] + [{"solver": "rti", "slacks": "each"}],
    ids=[*SOLVERS, "rti-each"],
)
def planner(request: pytest.FixtureRequest) -> MPCPlanner:
    """One planner per solver (and rti with ipopt's slack layout) for the closed-loop tests (the NLP is built once;
    reset() starts each episode afresh)."""
    return MPCPlanner(**request.param)


def gaps(traj: dict[str, np.ndarray], robot_radius: float = 0.3) -> np.ndarray:
    """``(T, N)`` surface distances [m] between the robot and each pedestrian."""
    d = np.linalg.norm(traj["peds"] - traj["robot"][:, None, :2], axis=-1)
    return d - traj["ped_radius"][None] - robot_radius


# ------------------------------------------------------------------ model
def test_casadi_model_is_the_robots_kinematics():
    """The MPC's casadi model gives the same next state as unicycle_step and Robot.step (1e-9)."""
    rng = np.random.default_rng(0)
    f = casadi_step()
    limits = RobotConfig(v_min=-0.5, v_max=1.0, w_max=3.0)
    for _ in range(200):
        x = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-math.pi, math.pi)])
        u = np.array([rng.uniform(-0.5, 1.0), rng.uniform(-3.0, 3.0)])
        dt = float(rng.uniform(0.01, 0.5))
        got = np.asarray(f(x, u, dt)).ravel()
        want = np.array(unicycle_step(*x, *u, dt))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        robot = Robot(limits, tuple(x))
        assert not robot.step(*u, dt)  # inside the limits: not clipped
        np.testing.assert_allclose(got[:2], robot.position, rtol=0, atol=1e-9)
        assert abs(float(wrap_angle(got[2] - robot.theta))) < 1e-9
    fixed = casadi_step(0.1)
    np.testing.assert_allclose(
        np.asarray(fixed([1, 2, 0.3], [0.2, 0.5])).ravel(), unicycle_step(1, 2, 0.3, 0.2, 0.5, 0.1)
    )
    assert isinstance(fixed, ca.Function)


# ------------------------------------------------------------------ config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("horizon", 1),
        ("dt", 0.0),
        ("n_pedestrians", 0),
        ("margin", -0.1),
        ("max_solve_time", 0.0),
        ("fallback", "panic"),
        ("perception", "oracle"),
        ("slack_decay", 1.5),
        ("w_goal", math.nan),
        ("warm_start_duals", "yes"),
        ("tracker", 3),
        ("solver", "snopt"),
        ("slacks", "some"),
        ("rti_iterations", 0),
    ],
)
def test_config_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"MPCConfig.{field}="):
        MPCConfig(**{field: value})


def test_settings_as_keywords_and_registry():
    p = make_planner("mpc", horizon=8, dt=0.1, tracker={"dropout": 0.2})
    assert isinstance(p, MPCPlanner)
    assert p.config.horizon == 8 and p.config.tracker == TrackerConfig(dropout=0.2)
    with pytest.raises(ValueError, match=r"MPCConfig.n_walls="):
        MPCPlanner(n_walls=-1)


@pytest.mark.parametrize(
    ("settings", "layout", "slacks"),
    [
        ({"solver": "ipopt"}, "each", 8 + 4 + 3),  # one per pedestrian disc, wall and pillar
        ({}, "kind", 3),  # rti: one per kind, the real-time QP's stages stay small
        ({"solver": "rti", "slacks": "each"}, "each", 8 + 4 + 3),
        ({"solver": "ipopt", "slacks": "kind", "n_walls": 0}, "kind", 2),  # no walls: no wall slack
    ],
)
def test_slack_layouts(settings, layout, slacks):
    c = MPCConfig(**settings)
    assert c.slack_layout == layout
    nlp = MPCPlanner(c)._nlp
    assert nlp.n_slack == slacks and nlp.nu == 2 + slacks
    assert nlp.n_g_step == nlp.NX + c.n_pedestrians + c.n_walls + c.n_circles  # every constraint stays


@pytest.mark.parametrize("iterations", [1, 2])
def test_rti_takes_its_iterations_per_warm_step(iterations):
    """A warm-started rti step takes at most ``rti_iterations`` QPs (unless it restarts cold)."""
    p = MPCPlanner(solver="rti", rti_iterations=iterations)
    run_episode(scenarios.make("random", seed=1, n_pedestrians=6), p, max_time=6)
    warm = [s["iterations"] for s in p.stats[1:] if not s["restarted"] and not s["fallback"]]
    assert len(warm) > 30 and max(warm) == iterations


def test_rti_with_a_rescue_hands_iterates_in_doubt_to_ipopt():
    """``rescue``: a real-time iterate over the slack limit is solved again by ipopt, whose plan then drives; a
    walker coming at the robot makes some; without ``rescue`` none are."""
    plain, rescuing, ipopt = MPCPlanner(rescue=None), MPCPlanner(rescue=0.0), MPCPlanner(solver="ipopt")
    for p in (plain, rescuing, ipopt):
        run_episode(head_on(0), p, max_time=20)
    assert not any(s["rescued"] for s in plain.stats + ipopt.stats)  # ipopt: its default rescue has no effect
    rescued = [s for s in rescuing.stats if s["rescued"]]
    assert rescued and all(s["status"] == "Solve_Succeeded" and not s["fallback"] for s in rescued)
    assert len(rescued) < len(rescuing.stats)  # an iterate within its limits (no slack at all) drives itself
    assert MPCConfig().solver == "rti" and MPCConfig().rescue == 0.01  # the default: rescued real-time iterations


def test_rti_with_a_reversal_rescue_hands_turn_reversals_to_ipopt():
    """``rescue_reversal``: a real-time iterate that reverses the last command's turn rate is solved again by
    ipopt; in a walking-pace episode where the real-time MPC wavers left and right, that halves its reversals."""
    open_room = next(c for c in held_out(TASKS, "real") if c.label == "fitted-open")
    plain, reversing = MPCPlanner(), MPCPlanner(rescue_reversal=0.01)
    flips = {}
    for p in (plain, reversing):
        result = run_episode(open_room.make(VALIDATION_SEED_OFFSET + 14), p)
        assert result.outcome == "success"
        flips[p] = turn_flips(result.trajectory)
    assert not any(s["reversed"] for s in plain.stats)  # off by default: not even looked for
    reversals = [s for s in reversing.stats if s["reversed"]]
    assert reversals and sum(s["rescued"] for s in reversals) > len(reversals) / 2  # ipopt's plan passed its checks
    assert flips[reversing] < 0.5 * flips[plain]
    assert MPCConfig().rescue_reversal is None


# ------------------------------------------------------------------ closed loop
def test_reaches_the_goal_in_an_empty_room(planner):
    # The goal lies behind the robot: it must turn first.
    sc = scenarios.make("random", seed=3, n_pedestrians=0, start=(6.0, 6.0, 0.0), goal=(3.0, 8.0))
    res = run_episode(sc, planner, max_time=40)
    assert res.outcome == "success", res.reason
    assert res.path_length < 1.3 * math.dist((6, 6), (3, 8))
    assert not res.trajectory["clipped"].any()
    assert planner.fallback_count == 0
    assert len(planner.stats) == res.steps
    assert {"solve_time", "iterations", "fallback", "status"} <= set(planner.stats[0])


def head_on(seed: int, offset: float = 0.0, blind: bool = True) -> scenarios.Scenario:
    """A pedestrian who walks straight at the robot along its line to the goal.

    ``blind``: the pedestrian ignores the robot (social force robot factor 0),
    so only the robot can avoid the collision.
    """
    sf = SocialForceConfig(robot_factor=0.0) if blind else SocialForceConfig()
    sc = scenarios.make(
        "random",
        seed=seed,
        n_pedestrians=1,
        start=(4.0, 10.0, 0.0),
        goal=(14.0, 10.0),
        world=WorldConfig(social_force=sf),
    )
    p = sc.pedestrians
    p.pos[0], p.goal[0], p.vel[0] = (10.0, 10.0 + offset), (1.0, 10.0 + offset), (-0.3, 0.0)
    p.speed[0], p.kind[0], p.state[0] = 0.3, PedType.ADULT, SocialState.WALKING
    return sc


class _Straight:
    def reset(self, info):
        pass

    def act(self, obs):
        return Command(0.22, 0.0)


def test_head_on_scenario_is_a_collision_course():
    assert run_episode(head_on(0), _Straight(), max_time=30).outcome == "collision"


@pytest.mark.parametrize(("seed", "offset"), [(0, 0.0), (1, 0.2)])
def test_avoids_a_pedestrian_walking_at_it(planner, seed, offset):
    """The walker comes at the robot on its line to the goal 10 m away: around them, and on to the goal.

    (Seed 1 at a 0.1 m offset was the second case until the batched tracker: there the real-time MPC's outcome
    turns on the last bit of the tracked positions — 1-ulp nudges of the per-track filters' estimates gave 5
    successes, 3 timeouts and 5 collisions in 13 — so it tested rounding, not avoidance.)"""
    res = run_episode(head_on(seed, offset), planner, max_time=70)
    assert res.outcome == "success", res.reason
    assert gaps(res.trajectory).min() > 0.0
    # It stayed within its limits on every step: the world never had to clip a command.
    traj = res.trajectory
    assert not traj["clipped"].any()
    lim = RobotConfig()
    assert np.all((traj["command"][:, 0] >= lim.v_min) & (traj["command"][:, 0] <= lim.v_max))
    assert np.all(np.abs(traj["command"][:, 1]) <= lim.w_max)


@pytest.mark.parametrize("solver", SOLVERS)
def test_limits_come_from_the_episode(solver):
    """Other robot limits: commands stay inside them, never clipped."""
    robot = RobotConfig(v_max=0.5, w_max=1.0, v_min=-0.1)
    sc = scenarios.make(
        "random", seed=2, n_pedestrians=0, start=(5.0, 5.0, math.pi), goal=(9.0, 6.0), world=WorldConfig(robot=robot)
    )
    p = MPCPlanner(horizon=10, dt=0.2, solver=solver)
    res = run_episode(sc, p, max_time=30)
    assert res.outcome == "success", res.reason
    cmd = res.trajectory["command"]
    assert not res.trajectory["clipped"].any()
    assert cmd[:, 0].max() == pytest.approx(0.5, abs=1e-3) and cmd[:, 0].min() >= -0.1
    assert np.abs(cmd[:, 1]).max() <= 1.0


def test_waits_when_the_subgoal_is_its_position(planner):
    sc = scenarios.make("random", seed=1, n_pedestrians=0)
    ep = Episode(sc)
    planner.reset(ep.info)
    for _ in range(5):
        obs = dataclasses.replace(ep.observe(), subgoal=ep.world.robot.position)
        cmd = planner.act(obs)
        ep.step(cmd.v, cmd.w)
    assert abs(cmd.v) < 1e-3 and abs(cmd.w) < 1e-2
    assert math.dist(ep.world.robot.position, sc.start[:2]) < 1e-2


def test_keeps_off_walls_and_pillars(planner):
    """Goal behind a pillar and a wall of the station map: the local MPC may stall, but never hits them."""
    for start, goal in (((4.1, 1.0, math.pi / 2), (4.0, 7.0)), ((10.0, 12.0, math.pi / 2), (10.0, 17.0))):
        sc = scenarios.make("random", seed=0, n_pedestrians=0, map="station", start=start, goal=goal)
        res = run_episode(sc, planner, max_time=15)
        assert res.outcome != "collision", res.reason


# ------------------------------------------------------------------ fallback
def test_failed_solves_fall_back_and_are_counted():
    sc = scenarios.make("random", seed=5, n_pedestrians=5)
    p = MPCPlanner(solver="ipopt", max_iter=1)  # ipopt cannot converge in one iteration from a cold start
    res = run_episode(sc, p, max_time=3)
    assert res.outcome != "error", res.reason
    assert p.fallback_count >= 1
    first = p.stats[0]
    assert first["fallback"] and first["reason"] == "solver" and first["status"] == "Maximum_Iterations_Exceeded"
    assert res.trajectory["command"][1].tolist() == [0.0, 0.0]  # no plan yet: brake
    tiny = MPCPlanner(solver="ipopt", max_solve_time=1e-6)
    res = run_episode(sc, tiny, max_time=1)
    assert res.outcome != "error", res.reason
    assert tiny.fallback_count == len(tiny.stats) > 0
    assert {s["reason"] for s in tiny.stats} <= {"solver", "budget"}


class _Failing:
    """Stands in for a casadi solver that raises (an evaluation error inside the solver)."""

    def __call__(self, **args):
        raise RuntimeError("solver crashed")


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_falls_back_on_failure(solver):
    """A raising solver, then a non-finite subgoal: shift the last plan on, then brake; never raise."""
    sc = scenarios.make("random", seed=5, n_pedestrians=5)
    ep = Episode(sc)
    p = MPCPlanner(solver=solver)
    p.reset(ep.info)
    first = p.act(ep.observe())
    assert not p.stats[-1]["fallback"]
    ep.step(first.v, first.w)
    plan = p._plan.u.copy()
    p._nlp.cold = p._nlp.warm = _Failing()
    if p._nlp.rescue is not None:  # rti's rescue by ipopt fails too
        p._nlp.rescue = _Failing()
    cmd = p.act(ep.observe())
    assert p.stats[-1]["reason"] == "solver" and p.stats[-1]["status"] == "exception: RuntimeError"
    assert (cmd.v, cmd.w) == pytest.approx(tuple(plan[0]), abs=1e-12)  # 0.1 s into the 0.2 s first step
    p.reset(ep.info)
    cmd = p.act(dataclasses.replace(ep.observe(), subgoal=(math.nan, math.nan)))
    assert p.stats[-1]["reason"] == "solver" and p.stats[-1]["status"] == "non-finite input"
    assert cmd == Command(0.0, 0.0)  # no plan yet: brake
    assert p.fallback_count == 1


@pytest.mark.parametrize("solver", SOLVERS)
def test_pedestrian_overlapping_the_robot_gives_a_safe_command(solver):
    """Someone standing inside the robot's disc: no exception, and the command never drives into them."""
    sc = scenarios.make("random", seed=4, n_pedestrians=0, start=(5.0, 5.0, 0.0), goal=(12.0, 5.0))
    ep = Episode(sc)
    p = MPCPlanner(perception="truth", solver=solver)
    p.reset(ep.info)
    obs = ep.observe()
    ped = Humans(
        pos=np.array([[5.4, 5.0]]),  # 0.4 m ahead: bodies overlap by 0.22 m, and it is on the way to the goal
        vel=np.array([[-0.3, 0.0]]),
        radius=np.array([0.32]),
        kind=np.array([0]),
        state=np.array([0]),
        safety_distance=np.array([1.1]),
        id=np.array([0]),
    )
    cmd = p.act(dataclasses.replace(obs, humans=ped))
    x1 = unicycle_step(5.0, 5.0, 0.0, cmd.v, cmd.w, 0.1)
    predicted = ped.pos[0] + 0.1 * ped.vel[0]
    assert math.dist(x1[:2], predicted) >= math.dist((5.0, 5.0), predicted) - 1e-9
    assert p.stats[-1]["slack_max"] > 0 or p.stats[-1]["fallback"]


@pytest.mark.parametrize("solver", SOLVERS)
def test_forced_collision_plan_brakes_and_counts(solver):
    """A plan whose first step drives into a pedestrian is replaced by a brake and counted."""
    sc = scenarios.make("random", seed=4, n_pedestrians=0, start=(5.0, 5.0, 0.0), goal=(12.0, 5.0))
    ep = Episode(sc)
    # No slack cost worth speaking of: the optimiser drives through the pedestrian.
    p = MPCPlanner(perception="truth", w_slack=1e-6, w_slack_sq=0.0, fallback="shift", solver=solver)
    p.reset(ep.info)
    ped = Humans(
        np.array([[5.55, 5.0]]),
        np.zeros((1, 2)),
        np.array([0.32]),
        np.array([0]),
        np.array([0]),
        np.array([1.1]),
        np.array([0]),
    )
    cmd = p.act(dataclasses.replace(ep.observe(), humans=ped))
    assert p.stats[-1]["fallback"] and p.stats[-1]["reason"] == "collision"
    assert cmd == Command(0.0, 0.0)
    assert p.fallback_count == 1


# ------------------------------------------------------------------ tasks, determinism
@pytest.mark.parametrize("task", ["guiding", "following"])
def test_runs_the_vip_tasks(planner, task):
    sc = scenarios.make("random", seed=2, n_pedestrians=4, task=task)
    res = run_episode(sc, planner, max_time=15)
    assert res.outcome in OUTCOMES and res.outcome != "error", res.reason
    assert not res.trajectory["clipped"].any()


def test_same_seed_same_episode(planner):
    sc = scenarios.make("random", seed=8, n_pedestrians=6, start=(3.0, 3.0, 0.5), goal=(9.0, 8.0))
    a = run_episode(sc, planner, max_time=8)
    b = run_episode(sc, MPCPlanner(planner.config), max_time=8)
    np.testing.assert_array_equal(a.trajectory["robot"], b.trajectory["robot"])


def test_on_a_robot_with_acceleration_limits_every_planned_change_keeps_them(planner):
    """The walking robot: the whole plan changes its command as fast as the robot can, the first over a control step;
    the reach covers what it drives over the horizon. The paper's robot gets the NLP without those constraints."""
    walking = ROBOT_PROFILES["walking"]
    ep = Episode(scenarios.make("crowd", seed=2, robot="walking", n_pedestrians=10), 10.0)
    planner.reset(ep.info)
    assert planner._nlp.ramp
    h = planner._dt  # [s] the model's step
    assert (planner._static_range, planner._pedestrian_range) == (
        pytest.approx(1.2 * h * planner._nlp.n + 0.3 + planner.config.static_margin),
        pytest.approx(2 * 1.2 * h * planner._nlp.n),
    )
    tol = 1e-3  # the solvers' constraint tolerance
    for _ in range(20):
        obs = ep.observe()
        cmd = planner.act(obs)
        if not planner.stats[-1]["fallback"]:
            u = planner._plan.u
            first = np.abs(u[0] - obs.robot_velocity)
            assert first[0] <= walking.a_max * 0.1 + tol and first[1] <= walking.alpha_max * 0.1 + tol
            later = np.abs(np.diff(u, axis=0))
            assert np.all(later[:, 0] <= walking.a_max * h + tol) and np.all(later[:, 1] <= walking.alpha_max * h + tol)
        ep.step(cmd.v, cmd.w)
        assert not ep.world.last_clipped
    paper = Episode(scenarios.make("crowd", seed=2, n_pedestrians=10), 10.0)
    planner.reset(paper.info)
    assert not planner._nlp.ramp
    assert (planner._static_range, planner._pedestrian_range) == (planner.config.static_range, 6.0)
