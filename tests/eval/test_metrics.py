"""Per-episode metrics on hand-made trajectories with known answers, and on one real episode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval import metrics
from eval.metrics import METRICS, episode_metrics
from hybridnav import run_episode, scenarios
from hybridnav.planners import make_planner
from hybridnav.sim.pedestrians import PedType

DT = 0.1
R = 0.2  # [m] robot radius of the hand-made trajectories


def make_traj(
    xy: np.ndarray,
    *,
    command: np.ndarray | None = None,
    goal=(10.0, 0.0),
    peds: np.ndarray | None = None,
    ped_radius=(),
    ped_safety=None,
    ped_kind=None,
    subgoal: np.ndarray | None = None,
    flag: np.ndarray | None = None,
    vip: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """A trajectory dict in the shape ``EpisodeResult.trajectory`` has, from positions and optional parts."""
    xy = np.asarray(xy, dtype=float)
    n_rows = len(xy)
    peds = np.zeros((n_rows, 0, 2)) if peds is None else np.asarray(peds, dtype=float)
    n = peds.shape[1]
    if command is None:  # the speeds that produce the positions, row 0 zeros
        speed = np.concatenate([[0.0], np.hypot(*np.diff(xy, axis=0).T) / DT])
        command = np.stack([speed, np.zeros(n_rows)], axis=1)
    traj = {
        "t": np.arange(n_rows) * DT,
        "robot": np.column_stack([xy, np.zeros(n_rows)]),
        "command": np.asarray(command, dtype=float),
        "clipped": np.zeros(n_rows, dtype=bool),
        "peds": peds,
        "ped_state": np.zeros((n_rows, n), dtype=int),
        "ped_safety": np.ones((n_rows, n)) if ped_safety is None else np.broadcast_to(ped_safety, (n_rows, n)),
        "ped_radius": np.asarray(ped_radius, dtype=float).reshape(n),
        "ped_kind": np.zeros(n, dtype=int) if ped_kind is None else np.asarray(ped_kind),
        "goal": np.asarray(goal, dtype=float),
        "subgoal": np.tile(goal, (n_rows, 1)) if subgoal is None else np.asarray(subgoal, dtype=float),
        "flag": np.zeros(n_rows, dtype=int) if flag is None else np.asarray(flag),
    }
    if vip is not None:
        traj["vip"] = np.asarray(vip, dtype=float)
        traj["vip_state"] = np.zeros(n_rows, dtype=int)
    return traj


def straight(n_steps: int = 50, v: float = 0.2) -> np.ndarray:
    """Positions of a robot driving along +x from the origin at ``v`` [m/s]."""
    return np.column_stack([np.arange(n_steps + 1) * v * DT, np.zeros(n_steps + 1)])


def metrics_of(traj, task="navigation", outcome=None):
    return episode_metrics(traj, task=task, dt=DT, robot_radius=R, start=traj["robot"][0], outcome=outcome)


# ------------------------------------------------------------------ navigation
def test_straight_line_path_spl_time_and_zero_jerk():
    traj = make_traj(straight(), goal=(1.0, 0.0))  # 50 steps × 0.02 m, ends on the goal
    m = metrics_of(traj)
    assert m["success"] == 1.0  # derived from the trajectory: last position inside the goal radius
    assert m["path_length"] == pytest.approx(1.0)
    assert m["straight_line"] == pytest.approx(1.0)
    assert m["spl"] == pytest.approx(1.0)
    assert m["time_to_goal"] == pytest.approx(5.0)
    for k in ("jerk_v", "jerk_v_rms", "jerk_w", "jerk_w_rms"):
        assert m[k] == pytest.approx(0.0, abs=1e-9)
    assert m["frozen_time"] == 0.0
    assert m["clipped"] == 0.0
    assert math.isnan(m["min_distance"])  # no agents
    assert m["intrusion_ratio"] == 0.0
    assert m["zone_public"] == 1.0


def test_spl_uses_the_straight_line_and_failure_gives_zero():
    traj = make_traj(straight(), goal=(0.5, 0.0))  # drives 1 m for a 0.5 m straight line (overshoot)
    assert metrics_of(traj, outcome="success")["spl"] == pytest.approx(0.5)
    m = metrics_of(traj, outcome="collision")
    assert m["spl"] == 0.0 and m["success"] == 0.0 and math.isnan(m["time_to_goal"])
    assert metrics.spl(True, 0.0, 0.0) == 1.0


def test_success_from_trajectory_per_task():
    traj = make_traj(straight(), goal=(1.0, 0.0))
    assert metrics.success_from_trajectory(traj, "navigation")
    assert not metrics.success_from_trajectory(traj, "guiding")  # last flag 0, not 2
    traj["flag"][-1] = 2
    assert metrics.success_from_trajectory(traj, "guiding")
    traj["flag"][-1] = 5
    assert metrics.success_from_trajectory(traj, "following")
    assert not metrics.success_from_trajectory(make_traj(straight(), goal=(3.0, 0.0)), "navigation")


def test_jerk_of_a_known_speed_profile():
    v = np.array([0.0, 0.0, 0.1, 0.1, 0.1])  # applied commands in rows 1..4: Δ²v = [0.1, -0.1, 0]
    cmd = np.column_stack([np.concatenate([[0.0], v]), np.zeros(6)])
    traj = make_traj(np.zeros((6, 2)), command=cmd)
    j = metrics.jerk(traj, DT)
    assert j["jerk_v"] == pytest.approx((0.1 + 0.1 + 0.0) / 3 / DT**2)  # ÷ dt², not ÷ dt
    assert j["jerk_v_rms"] == pytest.approx(math.sqrt(2 * 0.1**2 / 3) / DT**2)
    assert j["jerk_w"] == 0.0
    assert all(math.isnan(x) for x in metrics.jerk(make_traj(np.zeros((3, 2))), DT).values())


def test_turn_flips_count_sign_changes_between_turning_commands():
    # row 0 (at rest) is left out; then +, -, 0 (not turning), +, + : one flip of the four pairs (+ then -)
    w = np.array([-1.0, 0.5, -0.5, 0.0, 0.3, 0.4])
    traj = make_traj(np.zeros((6, 2)), command=np.column_stack([np.zeros(6), w]))
    assert metrics.turn_flips(traj) == pytest.approx(1 / 4)
    assert math.isnan(metrics.turn_flips(make_traj(np.zeros((2, 2)))))


def test_clipped_count_ignores_row_zero():
    traj = make_traj(straight(5))
    traj["clipped"][[0, 2, 3]] = True
    assert metrics.clipped_count(traj) == 2.0


# ------------------------------------------------------------------ humans
def test_pedestrian_at_known_distances():
    ped_x = np.array([3.0, 1.5, 1.1, 0.8, 2.5])  # centre distances to a robot standing at the origin
    peds = np.stack([ped_x, np.zeros(5)], axis=1)[:, None, :]
    traj = make_traj(np.zeros((5, 2)), peds=peds, ped_radius=[0.3], ped_safety=1.0)
    # surface distances: centre − 0.3 − 0.2 = [2.5, 1.0, 0.6, 0.3, 2.0]
    assert metrics.min_surface_distance(traj, R) == pytest.approx(0.3)
    # intrusion: centre < safety 1.0 + robot 0.2 = 1.2 in rows 2 (1.1) and 3 (0.8)
    assert metrics.safety_intrusion_ratio(traj, R) == pytest.approx(2 / 5)
    zones = metrics.proxemic_shares(traj, R)
    assert zones == pytest.approx({"zone_intimate": 0.2, "zone_personal": 0.4, "zone_social": 0.4, "zone_public": 0.0})


def test_intrusion_uses_the_recorded_safety_distance_per_step_and_agent():
    peds = np.tile([[[1.0, 0.0], [0.0, 5.0]]], (4, 1, 1))  # one agent at 1 m, one at 5 m, every step
    safety = np.array([[0.5, 1.0], [0.9, 1.0], [0.5, 5.0], [0.7, 1.0]])  # thresholds: + 0.2 m
    traj = make_traj(np.zeros((4, 2)), peds=peds, ped_radius=[0.3, 0.3], ped_safety=safety)
    # row 1: 1.0 < 1.1; row 2: 5.0 < 5.2 (second agent); rows 0 and 3: none
    assert metrics.safety_intrusion_ratio(traj, R) == pytest.approx(0.5)


def test_zones_count_persons_only_but_min_distance_counts_every_agent():
    peds = np.tile([[[1.0, 0.0], [0.0, 3.0]]], (3, 1, 1))
    traj = make_traj(np.zeros((3, 2)), peds=peds, ped_radius=[0.7, 0.32], ped_kind=[PedType.FORKLIFT, PedType.ADULT])
    assert metrics.min_surface_distance(traj, R) == pytest.approx(0.1)  # the forklift
    assert metrics.proxemic_shares(traj, R)["zone_social"] == 1.0  # the adult, 2.48 m away


# ------------------------------------------------------------------ frozen robot
def test_standing_robot_is_frozen_unless_at_goal_or_waiting():
    traj = make_traj(np.zeros((11, 2)), goal=(5.0, 0.0))  # 10 steps with zero commands
    assert metrics.frozen_time(traj, DT) == pytest.approx(1.0)
    assert metrics_of(traj)["frozen_time"] == pytest.approx(1.0)
    waiting = make_traj(np.zeros((11, 2)), goal=(5.0, 0.0), subgoal=np.zeros((11, 2)))  # subgoal = own position
    assert metrics.frozen_time(waiting, DT) == 0.0
    at_goal = make_traj(np.zeros((11, 2)), goal=(0.3, 0.0))  # inside the 0.5 m goal radius
    assert metrics.frozen_time(at_goal, DT) == 0.0
    turning = make_traj(np.zeros((11, 2)), goal=(5.0, 0.0), command=np.tile([0.0, 0.5], (11, 1)))
    assert metrics.frozen_time(turning, DT) == 0.0


# ------------------------------------------------------------------ VIP
def test_vip_distance_profile():
    before = [6.0, 5.5, 5.0, 4.5, 4.2]  # robot approaching the requesting VIP (flag 1)
    during = [3.5, 3.5, 4.5, 4.5, 3.5, 3.5, 4.5, 3.5]  # task phase (flag 2)
    rho = np.array(before + during)
    xy = straight(len(rho) - 1)
    vip = xy - np.stack([rho, np.zeros(len(rho))], axis=1)  # the VIP behind the robot at distance ρ
    flag = np.array([1] * len(before) + [2] * len(during))
    m = metrics.vip_metrics(make_traj(xy, vip=vip, flag=flag), "guiding", DT)
    d = np.array(during)
    assert m["vip_reach_time"] == pytest.approx(len(before) * DT)
    assert m["vip_distance_mean"] == pytest.approx(d.mean())
    assert m["vip_distance_std"] == pytest.approx(d.std())
    assert m["vip_band_share"] == pytest.approx(5 / 8)  # ρ ≤ 4 m
    assert m["vip_lost_events"] == 2.0  # rises above 4 m at phase rows 2 and 6, re-armed at 3.5 m in between


def test_vip_lost_events_ignore_hovering_at_the_band_edge():
    rho = np.array([3.9, 4.05, 3.95, 4.05, 3.95, 4.05, 3.0, 4.2])
    assert metrics._exits(rho, 4.0, metrics.VIP_REARM) == 2  # first exit, then only after 3.0 ≤ 3.75


def test_vip_speed_correlation():
    speeds = 0.05 + 0.15 * (np.arange(30) % 7) / 6  # varying robot speed [m/s]
    xy = np.column_stack([np.concatenate([[0.0], np.cumsum(speeds * DT)]), np.zeros(31)])
    flag = np.full(31, 2)
    following = make_traj(xy, vip=xy - np.array([3.0, 0.0]), flag=flag)  # same speed profile
    assert metrics.vip_metrics(following, "guiding", DT)["vip_speed_corr"] == pytest.approx(1.0)
    mirrored = make_traj(xy, vip=np.column_stack([-xy[:, 0] * 0.5 - 3.0, xy[:, 1]]), flag=flag)
    # speeds, not velocities: a VIP walking the other way at half the speed correlates fully
    assert metrics.vip_metrics(mirrored, "guiding", DT)["vip_speed_corr"] == pytest.approx(1.0)
    standing = make_traj(xy, vip=np.tile([-3.0, 0.0], (31, 1)), flag=flag)
    assert math.isnan(metrics.vip_metrics(standing, "guiding", DT)["vip_speed_corr"])  # zero variance


def test_task_phase_ends_when_the_vip_clears_the_goal():
    flag = np.array([3, 3, 4, 4, 4, 5, 5])
    assert metrics.task_phase({"flag": flag}) == slice(2, 5)
    assert metrics.task_phase({"flag": np.array([1, 1, 2, 1, 2])}) == slice(2, 5)
    assert metrics.task_phase({"flag": np.array([1, 1, 1])}) is None


def test_following_band_tolerates_the_delivery_margin():
    rho = np.full(10, 4.3)
    xy = straight(9)
    traj = make_traj(xy, vip=xy + np.stack([rho, np.zeros(10)], axis=1), flag=np.full(10, 4))
    assert metrics.vip_metrics(traj, "following", DT)["vip_band_share"] == 1.0
    assert metrics.vip_metrics(traj, "guiding", DT)["vip_band_share"] == 0.0


def test_vip_metrics_are_nan_without_a_vip_or_task_phase():
    m = metrics_of(make_traj(straight()))
    assert all(math.isnan(m[k]) for k in METRICS if k.startswith("vip_"))
    assert math.isnan(m["task_success"])
    xy = straight()
    never = make_traj(xy, vip=xy + np.array([6.0, 0.0]), flag=np.ones(len(xy), dtype=int))
    m = metrics_of(never, task="guiding", outcome="timeout")
    assert all(math.isnan(m[k]) for k in METRICS if k.startswith("vip_"))
    assert m["task_success"] == 0.0


# ------------------------------------------------------------------ contract
def test_episode_metrics_on_a_real_episode_matches_the_contract():
    sc = scenarios.make("random", seed=0, n_pedestrians=5, start=(3.0, 3.0, 0.0), goal=(5.0, 3.0))
    res = run_episode(sc, make_planner("reference"), max_time=15.0)
    c = sc.params.world
    m = episode_metrics(res.trajectory, task="navigation", dt=c.dt, robot_radius=c.robot.radius, start=sc.start)
    assert list(m) == list(METRICS)
    assert all(isinstance(v, float) for v in m.values())
    assert m["success"] == float(res.outcome == "success")
    assert m["path_length"] == pytest.approx(res.path_length)
    if res.outcome == "success":
        assert m["time_to_goal"] == pytest.approx(res.time)
        assert 0 < m["spl"] <= 1
    zones = [m[k] for k in ("zone_intimate", "zone_personal", "zone_social", "zone_public")]
    assert sum(zones) == pytest.approx(1.0)


def test_collision_attribution_tells_who_moved_into_whom():
    # Robot along +x (heading 0) at 0.2 m/s; a person ahead at x = 1.0 (radius 0.3), overlapping at the end.
    xy = np.array([[0.0, 0.0], [0.02, 0.0], [0.04, 0.0], [0.56, 0.0]])
    still = np.array([[[1.0, 0.0]]] * 4)
    into_robot = np.array([[[1.6, 0.0]], [[1.4, 0.0]], [[1.2, 0.0]], [[0.96, 0.0]]])  # walks at it at 2.4 m/s
    drove = metrics.collision_attribution(
        make_traj(xy, peds=still, ped_radius=[0.3], command=np.tile([0.2, 0.0], (4, 1))), R, DT, "collision"
    )
    assert drove["collision_by_robot"] == 1.0 and drove["collision_robot_speed"] == pytest.approx(0.2)
    assert drove["collision_agent_speed"] == 0.0
    standing = np.array([[0.56, 0.0]] * 4)
    walked = metrics.collision_attribution(
        make_traj(standing, peds=into_robot, ped_radius=[0.3], command=np.zeros((4, 2))), R, DT, "collision"
    )
    assert walked["collision_by_robot"] == 0.0 and walked["collision_agent_speed"] == pytest.approx(2.4)
    # A wall (no agent overlaps): the robot drove into it; no collision: nan.
    wall = metrics.collision_attribution(make_traj(xy, command=np.tile([0.2, 0.0], (4, 1))), R, DT, "collision")
    assert wall["collision_by_robot"] == 1.0 and wall["collision_agent_speed"] == 0.0
    none = metrics.collision_attribution(make_traj(xy), R, DT, "success")
    assert all(math.isnan(v) for v in none.values())


def test_walking_into_a_robot_that_stood_in_view_for_a_second_is_counted():
    """collision_into_standing: the robot stood still 1 s or more, the agent walking at it (in its view)."""
    steps = round(metrics.STOOD_TIME / DT) + 3
    robot = np.tile([0.56, 0.0], (steps, 1))
    approach = np.linspace(2.0, 0.96, steps)  # straight at the robot, overlapping at the end
    walker = np.column_stack([approach, np.zeros(steps)])[:, None, :]
    still = make_traj(robot, peds=walker, ped_radius=[0.3], command=np.zeros((steps, 2)))
    assert metrics.collision_attribution(still, R, DT, "collision")["collision_into_standing"] == 1.0
    # The robot moved within the last second: not standing.
    command = np.zeros((steps, 2))
    command[-3, 0] = 0.1
    moved = make_traj(robot, peds=walker, ped_radius=[0.3], command=command)
    assert metrics.collision_attribution(moved, R, DT, "collision")["collision_into_standing"] == 0.0
    # Overlapping while walking away (the robot behind the walker): not in its view.
    away = np.column_stack([np.linspace(0.76, 0.86, steps), np.zeros(steps)])[:, None, :]
    behind = make_traj(robot, peds=away, ped_radius=[0.3], command=np.zeros((steps, 2)))
    assert metrics.collision_attribution(behind, R, DT, "collision")["collision_into_standing"] == 0.0


def test_intrusion_ratio_per_type_counts_only_that_type():
    # A child (safety 1.2 m) the robot passes 0.5 m from, and an adult far away.
    xy = np.column_stack([np.linspace(0.0, 4.0, 5), np.zeros(5)])
    peds = np.tile([[2.0, 0.5], [2.0, 9.0]], (5, 1, 1))
    kind = [PedType.CHILD, PedType.ADULT]
    traj = make_traj(xy, peds=peds, ped_radius=[0.25, 0.32], ped_safety=[1.2, 1.0], ped_kind=kind)
    child = metrics.safety_intrusion_ratio(traj, R, (int(PedType.CHILD),))
    adult = metrics.safety_intrusion_ratio(traj, R, (int(PedType.ADULT),))
    assert child == pytest.approx(metrics.safety_intrusion_ratio(traj, R)) and child > 0
    assert adult == 0.0
    assert math.isnan(metrics.safety_intrusion_ratio(traj, R, (int(PedType.ELDER),)))
    row = episode_metrics(traj, task="navigation", dt=DT, robot_radius=R, start=xy[0])
    assert row["intrusion_child"] == child and row["intrusion_adult"] == 0.0 and math.isnan(row["intrusion_elder"])
