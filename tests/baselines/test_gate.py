"""The gate ``gate+mpc``: a learned choice of which part drives, the agent or the MPC; its features and training."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines import gate_training
from baselines.gate import FEATURES, GatePlanner, Parts, load_gate
from baselines.gate_config import GateConfig
from baselines.gate_training import OUTCOME_REWARDS, PROGRESS_COLUMNS, GateEnv, agent_config, ship_gate, train_gate
from baselines.hybrid import HybridPlanner
from baselines.mpc import MPCPlanner
from hybridnav import run_episode, scenarios
from hybridnav.agents.policy import SDRLPlanner
from hybridnav.episode import Episode
from hybridnav.interface import Command
from hybridnav.planners import make_planner
from hybridnav.settings import SettingError
from hybridnav.sim.recordings import RECORDINGS
from hybridnav.tasks import OUTCOMES
from tests.commands import cli_error

AGENT = "sdrl-complete@real"
TINY = GateConfig(
    decisions=24, hold="period", reward="agent", n_envs=2, n_steps=6, batch_size=6, n_epochs=1, checkpoint_every=12
)


def column(name: str) -> int:
    return FEATURES.index(name)


def test_the_features_see_the_flag_the_way_the_nearest_people_and_the_vip_in_the_robots_frame():
    """A following episode's first step: the robot faces +x; the features put each person where the robot sees it."""
    sc = scenarios.make("random", seed=1, task="following", n_pedestrians=6, start=(5.0, 10.0, math.pi / 2))
    episode = Episode(sc)
    parts = Parts(MPCPlanner(), AGENT)
    parts.reset(episode.info)
    obs = episode.observe()
    x = parts.features(obs, Command(0.6, -0.5))
    assert x.shape == (len(FEATURES),) and x.dtype == np.float32 and np.isfinite(x).all()
    flags = x[: column("subgoal_distance")]
    assert flags.sum() == 1.0 and flags[int(obs.flag)] == 1.0
    assert x[column("agent_v")] == pytest.approx(0.6 / episode.info.robot.v_max)
    assert x[column("agent_w")] == pytest.approx(-0.5 / episode.info.robot.w_max)
    assert x[column("vip_seen")] == 1.0
    # The VIP in the robot's frame (heading +y: the robot's x axis is the world's y, its y axis the world's -x).
    d = obs.humans.pos[obs.vip] - obs.robot_pose[:2]
    expected = np.clip(np.array([d[1], -d[0]]) / 5.0, -2, 2)
    np.testing.assert_allclose(x[[column("vip_x"), column("vip_y")]], expected, atol=1e-6)
    gaps = np.hypot(*(obs.humans.pos - obs.robot_pose[:2]).T) - obs.humans.radius - obs.robot_radius
    nearest = np.argmin(gaps)
    d = obs.humans.pos[nearest] - obs.robot_pose[:2]
    expected = np.clip([d[1] / 5, -d[0] / 5], -2, 2)
    np.testing.assert_allclose(x[[column("person0_x"), column("person0_y")]], expected, atol=1e-6)
    assert x[column("person3_seen")] == 1.0 and x[column("mpc_drives")] == 0.0


def test_the_mpc_tracks_while_the_agent_drives_and_solves_only_when_it_drives():
    episode = Episode(scenarios.make("random", seed=2, n_pedestrians=6))
    parts = Parts(MPCPlanner(), AGENT)
    parts.reset(episode.info)
    obs = episode.observe()
    proposal = parts.propose(obs)
    assert parts.drive(obs, proposal) is proposal  # the agent drives first
    assert parts.local.stats == [] and parts.local.tracker.frames == 1  # tracked, not solved
    parts.switch(obs, True)
    command = parts.drive(obs, proposal)
    assert len(parts.local.stats) == 1 and command == Command(*_first_mpc_command(episode))


def _first_mpc_command(episode: Episode) -> tuple[float, float]:
    """What an MPC of its own gives at the episode's first step after one tracked frame (the same detections)."""
    mpc = MPCPlanner()
    mpc.reset(episode.info)
    obs = episode.observe()
    mpc.observe(obs)
    command = mpc.act(obs)
    return command.v, command.w


def test_the_mpc_refuses_to_observe_before_reset():
    with pytest.raises(RuntimeError, match="before reset"):
        MPCPlanner().observe(Episode(scenarios.make("random", seed=0)).observe())


def test_the_gate_env_holds_a_decision_for_its_period_and_refuses_other_actions():
    env = GateEnv(AGENT, period=0.5)
    obs, info = env.reset(seed=4)
    assert obs.shape == (len(FEATURES),) and info["task"] in ("navigation", "guiding", "following")
    steps = env.crowd.running().world.steps
    _, _, terminated, truncated, info = env.step(1)
    assert not (terminated or truncated)
    assert info["mpc_drives"] and len(env.parts.local.stats) == 5  # the MPC solved each of the period's steps
    assert env.crowd.running().world.steps - steps == 5
    with pytest.raises(ValueError, match=r"action 2 is invalid; allowed: 0 .* or 1"):
        env.step(2)


def test_the_gate_trains_in_the_agents_own_world():
    config = agent_config(SDRLPlanner(AGENT))
    assert config.world == "real" and config.waypoints and config.max_time == 60.0


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gate") / "run"
    train_gate(TINY, out, resume=False, progress=False)
    return out


def test_a_tiny_run_trains_end_to_end_and_is_deterministic_for_a_seed(tiny: Path, tmp_path: Path):
    _, meta = load_gate(tiny / "final")
    assert meta["decisions"] >= TINY.decisions and meta["agent"] == AGENT and meta["features"] == list(FEATURES)
    with (tiny / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(r["outcome"] in OUTCOMES and 0.0 <= float(r["mpc_share"]) <= 1.0 for r in rows)
    assert tuple(rows[0]) == PROGRESS_COLUMNS
    again = train_gate(TINY, tmp_path / "again", resume=False, progress=False)
    for name, tensor in torch.load(tiny / "final.pt", weights_only=True).items():
        assert torch.equal(tensor, torch.load(again / "final.pt", weights_only=True)[name]), name
    other = train_gate(dataclasses.replace(TINY, seed=1), tmp_path / "other", resume=False, progress=False)
    differs = torch.load(other / "final.pt", weights_only=True)
    assert any(not torch.equal(t, differs[n]) for n, t in torch.load(tiny / "final.pt", weights_only=True).items())


def test_a_run_resumes_from_its_checkpoint_and_refuses_other_settings(tiny: Path, tmp_path: Path):
    out = tmp_path / "resumed"
    shutil.copytree(tiny, out)
    rows = (out / "progress.csv").read_text().splitlines()
    longer = dataclasses.replace(TINY, decisions=2 * TINY.decisions)
    train_gate(longer, out, resume=True, progress=False)
    assert load_gate(out / "final")[1]["decisions"] >= longer.decisions
    assert (out / "progress.csv").read_text().splitlines()[: len(rows)] == rows  # the first part's log is kept
    with pytest.raises(SettingError, match=r"GateConfig.period=2.0 is invalid; allowed: 1.0"):
        train_gate(dataclasses.replace(longer, period=2.0), out, resume=True, progress=False)


def record_decisions(planner: GatePlanner, force: bool | None = None) -> list[int]:
    """The steps at which ``planner`` decides from now on (appended as it runs); ``force``: the part it picks then,
    the MPC (``True``) or the agent (``False``), whatever its policy says."""
    decisions: list[int] = []
    switch = planner.parts.switch

    def record(obs, mpc_drives):
        decisions.append(obs.step)
        switch(obs, mpc_drives if force is None else force)

    planner.parts.switch = record
    return decisions


def test_a_trained_gate_drives_an_episode_and_switches_once_a_period(tiny: Path):
    planner = GatePlanner(MPCPlanner(), gate=tiny / "final")
    decisions = record_decisions(planner)
    result = run_episode(scenarios.make("random", seed=3, n_pedestrians=4, robot="walking"), planner, max_time=8)
    assert result.steps > 0 and decisions[:3] == [0, 10, 20]


def once_gate(tiny: Path, folder: Path, **metadata) -> Path:
    """The tiny run's gate with its metadata changed (``hold="episode"`` and ``metadata``): ``folder/once``."""
    (folder / "once.pt").write_bytes((tiny / "final.pt").read_bytes())
    meta = json.loads((tiny / "final.json").read_text()) | {"hold": "episode"} | metadata
    (folder / "once.json").write_text(json.dumps(meta))
    return folder / "once"


@pytest.mark.parametrize(("partner", "mpc_drives"), [("mpc", False), ("mpc", True), ("sdrl+mpc", True)])
def test_a_gate_that_holds_for_the_episode_drives_as_its_choice_alone(tiny: Path, tmp_path: Path, partner, mpc_drives):
    """Decided once, at step 0: the episode is the chosen part's own, bit for bit (the partner, the MPC or the
    hybrid over it, or the agent)."""
    planner = GatePlanner(MPCPlanner(), gate=once_gate(tiny, tmp_path, partner=partner))
    decisions = record_decisions(planner, force=mpc_drives)

    def scenario():
        return scenarios.make("random", seed=3, task="following", n_pedestrians=6, robot="walking")

    gated = run_episode(scenario(), planner, max_time=12)
    alone = {"mpc": MPCPlanner(), "sdrl+mpc": HybridPlanner(MPCPlanner(), agent=AGENT, route=False)}[partner]
    alone = run_episode(scenario(), alone if mpc_drives else SDRLPlanner(AGENT), max_time=12)
    assert decisions == [0] and gated.outcome == alone.outcome and gated.steps == alone.steps > 20
    for key in ("robot", "command", "peds"):
        np.testing.assert_array_equal(gated.trajectory[key], alone.trajectory[key], err_msg=key)


def test_a_partner_other_than_the_mpc_is_chosen_for_whole_episodes_only(tiny: Path, tmp_path: Path):
    says = r"partner='sdrl\+mpc' .*allowed: 'mpc' where hold is 'period'"
    with pytest.raises(SettingError, match=says):
        GateConfig(partner="sdrl+mpc", hold="period")
    with pytest.raises(ValueError, match=says):
        Parts(MPCPlanner(), AGENT, hold="period", partner="sdrl+mpc")
    held = r"partner='sdrl\+mpc' with hold='period' is invalid; allowed: 'mpc' where hold"
    with pytest.raises(ValueError, match=held):
        load_gate(once_gate(tiny, tmp_path, partner="sdrl+mpc", hold="period"))
    with pytest.raises(ValueError, match=r"partner='ompl' is invalid; allowed: one of \['mpc', 'sdrl\+mpc'\]"):
        load_gate(once_gate(tiny, tmp_path, partner="ompl"))
    parts = Parts(MPCPlanner(), AGENT, hold="episode", partner="sdrl+mpc")
    assert isinstance(parts.partner, HybridPlanner) and parts.partner.local is parts.local


@pytest.mark.parametrize("partner", ["mpc", "sdrl+mpc"])
def test_a_tiny_run_that_holds_for_the_episode_decides_once_an_episode(tmp_path: Path, partner: str):
    once = dataclasses.replace(
        TINY, hold="episode", partner=partner, reward="outcome", decisions=2, n_envs=1, n_steps=2, batch_size=2
    )
    out = train_gate(once, tmp_path / "once", resume=False, progress=False)
    assert {k: load_gate(out / "final")[1][k] for k in ("hold", "partner")} == {"hold": "episode", "partner": partner}
    with (out / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(r["length"] == "1" and r["mpc_share"] in ("0.000", "1.000") for r in rows)
    env = GateEnv(AGENT, reward="outcome", hold="episode", partner=partner)
    env.reset(seed=5)
    _, reward, terminated, truncated, info = env.step(1)
    assert (terminated or truncated) and reward == OUTCOME_REWARDS.get(info["outcome"], 0.0)
    assert env.crowd.episode.done and info["mpc_drives"]
    assert isinstance(env.parts.partner, HybridPlanner if partner == "sdrl+mpc" else MPCPlanner)


def test_a_gate_of_other_features_or_missing_files_is_refused(tiny: Path, tmp_path: Path):
    with pytest.raises(FileNotFoundError, match=r"gate .*nope.* not found .*allowed: a shipped gate's name"):
        load_gate(tmp_path / "nope")
    (tmp_path / "old.pt").write_bytes((tiny / "final.pt").read_bytes())
    meta = json.loads((tiny / "final.json").read_text())
    (tmp_path / "old.json").write_text(json.dumps({**meta, "features": meta["features"][:-1]}))
    with pytest.raises(ValueError, match=r"features .* are not this version's"):
        load_gate(tmp_path / "old")
    (tmp_path / "bad.json").write_text(json.dumps({**meta, "period": 0}))
    (tmp_path / "bad.pt").write_bytes((tiny / "final.pt").read_bytes())
    with pytest.raises(ValueError, match="period"):
        load_gate(tmp_path / "bad")
    (tmp_path / "bad.json").write_text(json.dumps({**meta, "hold": "forever"}))
    with pytest.raises(ValueError, match=r"hold='forever' is invalid; allowed: one of \['period', 'episode'\]"):
        load_gate(tmp_path / "bad")


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["train-gate", "--period", "0"], "argument --period: GateConfig.period=0.0 is invalid; allowed: a finite"),
        (["train-gate", "--agent", "nope", "--out", "{tmp}/g"], "nope' not found (no nope.json)"),
        (["ship-gate", "{tmp}/none", "--name", "g"], "hold no finished gate (final.json)"),
        (["ship-gate", "{tmp}/run", "--name", "a@b@c"], "name='a@b@c' is invalid"),
    ],
)
def test_the_gate_commands_refuse_bad_input_in_one_line(argv, says, tmp_path: Path, tiny: Path, capsys):
    (tmp_path / "run").symlink_to(tiny)
    message = cli_error(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv])
    assert says in message


def test_the_outcome_reward_is_zero_until_the_end_and_then_the_outcomes():
    env = GateEnv(AGENT, reward="outcome")
    env.reset(seed=5)
    rewards, done = [], False
    while not done:
        _, reward, terminated, truncated, info = env.step(0)
        rewards.append(reward)
        done = terminated or truncated
    assert rewards[:-1] == [0.0] * (len(rewards) - 1)
    assert rewards[-1] == OUTCOME_REWARDS.get(info["outcome"], 0.0)
    with pytest.raises(ValueError, match=r"reward='best' is invalid; allowed: one of \['agent', 'outcome'\]"):
        GateEnv(AGENT, reward="best")


def test_ship_gate_validates_the_runs_beside_both_parts_and_refuses_a_median_below_the_better(
    tiny: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    meta = ship_gate([tiny], "gate-test", episodes=1, gates_dir=tmp_path, force=True)
    assert set(meta["parts_validation"]) == {"agent", "mpc"} and meta["validation_episodes"] == 1
    assert meta["seeds"]["run"] == meta["validation"] == json.loads((tiny / "validation.json").read_text())["scores"]
    _, shipped = load_gate(tmp_path / "gate-test")
    assert shipped["name"] == "gate-test" and shipped["shipped_from"] == "run"
    better = max(p["success"] for p in meta["parts_validation"].values())
    assert ("shipped_despite" in shipped) == (meta["validation"]["success"] < better)
    other = tmp_path / "other"
    other.mkdir()
    once_gate(tiny, other, partner="sdrl+mpc").with_suffix(".json").rename(other / "final.json")
    (other / "once.pt").rename(other / "final.pt")
    with pytest.raises(ValueError, match=r"runs of \(agent, partner\) .*allowed: the gates of one agent and partner"):
        ship_gate([tiny, other], "gate-test", episodes=1, gates_dir=tmp_path)
    monkeypatch.setattr(gate_training, "validate_gate", lambda run, episodes: {"success": -1.0})
    with pytest.raises(ValueError, match=r"validates -1.000 on 1 validation episodes, below the better of its parts"):
        ship_gate([tiny], "gate-test", episodes=1, gates_dir=tmp_path)


@pytest.mark.parametrize(
    ("gate", "partner", "navigation"), [(None, "mpc", False), ("gate-hybrid@real", "sdrl+mpc", None)]
)
def test_the_shipped_gates_give_their_partner_the_following_on_held_out_windows(gate, partner, navigation):
    """The shipped gates (one decision an episode): on windows of the recordings' last 20 %, which neither their
    training (0-60 %) nor their validation (60-80 %) saw, they give following to the partner, which validated better
    there; ``gate-complete@real`` (``gate+mpc``'s default) gives navigation to the agent (docs/results.md, "The
    gate"); ``gate-hybrid@real`` is split on it, and is not tested there."""
    planner = make_planner("gate+mpc", **({"gate": gate} if gate else {}))
    meta = planner.metadata
    assert (meta["hold"], meta["agent"], meta["partner"]) == ("episode", AGENT, partner)
    assert isinstance(planner.parts.partner, HybridPlanner if partner == "sdrl+mpc" else MPCPlanner)
    picks = {}
    for task in ("following", "navigation"):
        for recording in RECORDINGS:
            sc = scenarios.make(
                "recorded",
                seed=9_100_000,
                recording=recording,
                replay="reactive",
                robot="walking",
                task=task,
                span=(0.8, 1.0),
                window=30.0,
            )
            episode = Episode(sc)
            planner.reset(episode.info)
            planner.act(episode.observe())
            picks[task, recording] = planner.parts.mpc_drives
    assert all(picks["following", r] for r in RECORDINGS)
    if navigation is not None:
        assert all(picks["navigation", r] == navigation for r in RECORDINGS)
