"""The hybrid ``sdrl+mpc``: the agent's command as the MPC's reference, the MPC's constraints as its safety."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from baselines.hybrid import HybridPlanner
from baselines.mpc import MPCPlanner, Reference
from eval import protocol as protocols
from hybridnav import run_episode, scenarios
from hybridnav.episode import Episode
from hybridnav.planners import Command, make_planner
from hybridnav.settings import SettingError
from tests.baselines.test_mpc import _Straight, gaps, head_on


def first_command(planner: MPCPlanner, reference: Reference | None) -> Command:
    """The MPC's first command in an empty room, the goal 5 m straight ahead."""
    episode = Episode(scenarios.make("random", seed=1, n_pedestrians=0, start=(5.0, 10.0, 0.0), goal=(10.0, 10.0)))
    planner.reset(episode.info)
    planner.reference = reference
    return planner.act(episode.observe())


def test_a_reference_pulls_the_mpcs_first_commands_and_a_zero_weight_changes_nothing():
    mpc = MPCPlanner()
    alone = first_command(mpc, None)
    assert alone.v > 0.1 and abs(alone.w) < 0.05  # straight at the goal
    assert first_command(mpc, Reference(Command(0.0, 0.0), 0.0)) == alone  # weight 0: the same solve
    pulled = first_command(mpc, Reference(Command(0.0, 1.0), 100.0))
    assert pulled.w > 0.5 and pulled.v < alone.v  # towards the reference's turn on the spot


def test_the_mpc_keeps_a_reckless_agent_off_a_walker_coming_at_it():
    """The agent's command (here: straight ahead, whatever comes) is a wish; the MPC's keep-out constraints win."""
    assert run_episode(head_on(0), _Straight(), max_time=30).outcome == "collision"
    hybrid = make_planner("sdrl+mpc", weight=10.0, route=False)  # (a stand-in agent has no route to share)
    hybrid.policy = _Straight()
    res = run_episode(head_on(0), hybrid, max_time=70)
    assert res.outcome == "success", res.reason
    assert gaps(res.trajectory).min() > 0.0


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(lambda: head_on(1, 0.1), id="walker-in-the-path"),
        pytest.param(lambda: scenarios.make("crowd", seed=2, map="indoor", n_pedestrians=0), id="doors"),
        pytest.param(lambda: scenarios.make("random", seed=1, task="following", n_pedestrians=6), id="vip-stops"),
    ],
)
@pytest.mark.slow
def test_the_hybrid_is_no_worse_than_the_mpc_on_scripted_cases(case):
    """A person stepping into the robot's path, a floor of rooms and doors, a VIP who stops and walks on (the
    following task's VIP stands until the robot comes, and stops at its goal): where the MPC succeeds, so does
    the hybrid of the shipped agent and the MPC."""
    mpc = run_episode(case(), make_planner("mpc"), max_time=120)
    hybrid = run_episode(case(), make_planner("sdrl+mpc"), max_time=120)
    assert mpc.outcome == "success", mpc.reason  # the case is one the fallback solves
    assert hybrid.outcome == "success", hybrid.reason


def test_the_hybrid_takes_its_settings_and_refuses_bad_ones():
    h = make_planner("sdrl+mpc", agent="sdrl-safe", weight=3, lookahead=6.0, local={"solver": "ipopt"})
    assert isinstance(h, HybridPlanner) and h.weight == 3.0 and h.local.config.solver == "ipopt"
    assert h.policy.variant == "safe" and h.policy._lookahead is not None
    assert h.local.config.rescue_reversal == 0.01  # the hybrid's default for its MPC (the MPC alone: None)
    assert make_planner("sdrl+mpc", local={"rescue_reversal": math.inf}).local.config.rescue_reversal == math.inf
    assert make_planner("mpc").config.rescue_reversal is None
    behind = make_planner("ompl+sdrl+mpc", local={"weight": 5.0})
    assert isinstance(behind.local, HybridPlanner) and behind.local.weight == 5.0
    assert behind.local.local.config.rescue_reversal == 0.01
    with pytest.raises(SettingError, match=r"HybridPlanner.weight=-1 is invalid; allowed: .*>= 0"):
        make_planner("sdrl+mpc", weight=-1)
    with pytest.raises(SettingError, match=r"HybridPlanner\.local"):
        make_planner("sdrl+reference")


def test_a_protocol_runs_the_hybrid_with_its_settings_in_worker_processes(tmp_path: Path):
    from eval.runner import run_protocol

    toml = tmp_path / "hybrid.toml"
    toml.write_text(
        'name = "hybrid-check"\nbase_seed = 7\ntimeout = 8.0\n'
        'planners = [{ name = "sdrl+mpc", label = "hybrid-w5", weight = 5 }, "mpc"]\n'
        '[[cells]]\nlabel = "random"\nscenario = "random"\ntask = "navigation"\nepisodes = 1\n'
        "params = { n_pedestrians = 4 }\n"
    )
    spec = protocols.load(toml)
    assert list(spec.planners) == ["hybrid-w5", "mpc"]
    assert [(d.label, d.name, dict(d.settings)) for d in spec.configured] == [("hybrid-w5", "sdrl+mpc", {"weight": 5})]
    summary = run_protocol(spec, tmp_path / "run", workers=2, progress=False, log=lambda _: None)
    assert summary.errors == 0 and summary.ran == 2


def test_the_hybrid_protocol_runs_the_agents_benchmarks_episodes():
    """hybrid.toml: agents.toml's cells and targets.toml's oblivious one, the same seeds, with the hybrid and its
    parts in every cell (and behind OMPL's path indoors)."""
    folder = Path(protocols.__file__).parent / "protocols"
    hybrid, agents, targets = (protocols.load(folder / f"{name}.toml") for name in ("hybrid", "agents", "targets"))
    cell = {c.label: (c.scenario, c.task, dict(c.params)) for c in (*agents.cells, *targets.cells)}
    assert {c.label for c in hybrid.cells} == {c.label for c in agents.cells} | {"random-oblivious"}
    assert all(cell[c.label] == (c.scenario, c.task, dict(c.params)) for c in hybrid.cells)
    assert hybrid.base_seed == agents.base_seed == targets.base_seed
    runs = {(s.planner, s.cell) for s in protocols.select(hybrid)}
    assert all((p, c.label) in runs for p in ("sdrl+mpc", "mpc", "sdrl-complete", "reference") for c in hybrid.cells)
    assert ("ompl+sdrl+mpc", "indoor") in runs


def test_with_patience_the_agent_pulls_only_while_the_robot_stalls_away_from_its_subgoal():
    episode = Episode(scenarios.make("random", seed=1, n_pedestrians=0, start=(5.0, 10.0, 0.0), goal=(10.0, 10.0)))
    hybrid = make_planner("sdrl+mpc", patience=2.0)
    hybrid.reset(episode.info)
    obs = episode.observe()

    def at(t: float, x: float, subgoal: tuple[float, float] = (10.0, 10.0)) -> bool:
        pose = np.array([x, 10.0, 0.0])
        return hybrid._pulls(dataclasses.replace(obs, time=t, robot_pose=pose, subgoal=np.array(subgoal)))

    v_max = episode.info.robot.v_max
    assert not any(at(0.1 * k, 5.0 + 0.1 * k * v_max) for k in range(40))  # driving at full speed: the MPC leads
    standing = [at(4.0 + 0.1 * k, 5.0 + 4.0 * v_max) for k in range(30)]
    # after 5.5 s it has moved less than a quarter of 2 s at full speed: the agent pulls
    assert not any(standing[:16]) and all(standing[17:])
    assert at(8.8, 5.0 + 4.0 * v_max + 1.0)  # and pulls for 2 s after the last stall (6.9 s), however it moves
    assert not at(9.0, 5.0 + 4.0 * v_max + 2.0)
    hybrid.reset(episode.info)
    assert not any(at(0.1 * k, 9.5) for k in range(40))  # standing within 1 m of the subgoal: waiting, no stall
    assert make_planner("sdrl+mpc")._pulls(obs)  # without patience: always
    with pytest.raises(SettingError, match=r"HybridPlanner.patience=-1 is invalid"):
        make_planner("sdrl+mpc", patience=-1)


def test_with_route_the_mpc_heads_for_the_agents_waypoint_round_the_walls():
    """An indoor floor whose goal a wall hides: the fourth generation's agent sees the next corner of its route;
    the hybrid's MPC heads there too and arrives, where it stalls aiming straight at the goal."""

    def floor():
        return scenarios.make("crowd", seed=1, map="indoor", n_pedestrians=0, robot="walking")

    routed = make_planner("sdrl+mpc", agent="sdrl-complete@real")
    episode = Episode(floor())
    routed.reset(episode.info)
    seen = []
    act = routed.local.act
    routed.local.act = lambda obs: seen.append(obs.subgoal) or act(obs)
    obs = episode.observe()
    routed.act(obs)
    np.testing.assert_array_equal(seen[0], routed.policy.encoder.subgoal)
    assert math.dist(seen[0], obs.subgoal) > 1.0  # a corner of the route, not the hidden goal

    assert run_episode(floor(), make_planner("mpc"), max_time=40).outcome == "timeout"
    straight = make_planner("sdrl+mpc", agent="sdrl-complete@real", route=False)
    assert run_episode(floor(), straight, max_time=40).outcome == "timeout"
    result = run_episode(floor(), make_planner("sdrl+mpc", agent="sdrl-complete@real"), max_time=40)
    assert result.outcome == "success", result.reason
    with pytest.raises(SettingError, match=r"HybridPlanner.route=1 is invalid; allowed: True or False"):
        make_planner("sdrl+mpc", route=1)
