"""Tests for eval.protocol: the shipped protocols, validation messages, matrix expansion and seeds."""

from __future__ import annotations

from pathlib import Path

import pytest

from eval import protocol as protocols
from eval.metrics import METRICS
from eval.protocol import episode_seed, expand

PAPER_PLANNERS = ["sdrl-complete", "sdrl-safe", "sdrl-nosafe", "sdrl-raw", "mpc", "ompl", "reference"]

GOOD = """
name = "t"
base_seed = 3
timeout = 20.0
planners = ["reference", "ompl"]
metrics = ["success", "spl"]

[[cells]]
label = "a"
scenario = "random"
task = "navigation"
episodes = 3
params = { n_pedestrians = 5 }

[[cells]]
label = "b"
scenario = "crowd"
task = "following"
episodes = 2
planners = ["ompl+mpc", "reference"]
params = { n_pedestrians = 5, group_size = [2, 3] }
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "proto.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------ the shipped protocols
def test_paper_protocol_is_the_papers_section_iv():
    p = protocols.load("paper")
    assert p.name == "paper" and p.timeout == 180.0 and list(p.planners) == PAPER_PLANNERS
    assert p.metrics == tuple(METRICS)
    cells = {c.label: c for c in p.cells}
    for label, speed in (("random", 0.3), ("crowd", 0.3), ("running", 1.0)):
        c = cells[label]
        assert (c.scenario, c.task, c.episodes, c.fixed) == (label, "navigation", 500, False)
        assert c.params["n_pedestrians"] == 20 and c.params["speed"] == speed
        q = cells[f"fixed-{label}"]
        assert (q.scenario, q.task, q.episodes, q.fixed) == (label, "navigation", 1, True)
    for task in ("guiding", "following"):
        c = cells[task]
        assert (c.task, c.episodes, c.params["n_pedestrians"]) == (task, 100, 20)
    station = cells["station"]
    assert station.map == "station"
    assert {"ompl+sdrl-complete", "ompl+mpc"} <= set(station.planners) and "mpc" in station.planners


def test_quick_is_the_paper_matrix_small_and_one_recorded_cell():
    quick, paper, real = protocols.load("quick"), protocols.load("paper"), protocols.load("real")
    assert quick.base_seed == paper.base_seed and quick.timeout == paper.timeout and quick.planners == paper.planners
    *paper_cells, recorded = quick.cells
    assert [(c.label, c.scenario, c.task, c.fixed, c.params, c.planners) for c in paper_cells] == [
        (c.label, c.scenario, c.task, c.fixed, c.params, c.planners) for c in paper.cells
    ]
    assert all(c.episodes <= 4 for c in quick.cells)
    # Same base seed and labels: quick's episodes are the first episodes of the paper protocol.
    labels = {c.label for c in paper.cells}
    assert [s for s in expand(quick) if s.cell in labels] == expand(paper, episodes=4)
    # Its last cell is one of real.toml's.
    same = [c for c in real.cells if c.label == recorded.label]
    assert same and (same[0].scenario, same[0].task, same[0].params) == (
        recorded.scenario,
        recorded.task,
        recorded.params,
    )


def test_real_runs_every_recorded_cell_end_to_end(tmp_path: Path):
    """real.toml, one episode per cell, through the benchmark's runner (the reference planner: fast)."""
    from eval.runner import run_protocol

    real = protocols.load("real")
    recorded = [c for c in real.cells if c.scenario == "recorded"]
    assert {c.params["recording"] for c in recorded} == {"biwi_eth", "biwi_hotel", "students001", "students003"}
    assert {(c.task, c.params["replay"]) for c in recorded} == {
        (t, r) for t in ("navigation", "following") for r in ("exact", "reactive")
    }
    assert len(recorded) == 16
    fitted = [c for c in real.cells if c.params.get("crowd_model") == "fitted"]
    assert {c.params.get("map", "open") for c in fitted} == {"open", "station", "indoor"}
    assert all(c.params["robot"] == "walking" for c in real.cells)
    summary = run_protocol(
        real, tmp_path / "run", workers=1, episodes=1, planners=["reference"], progress=False, log=lambda _: None
    )
    assert summary.errors == 0 and summary.ran == len(real.cells)


def test_agents_real_is_real_on_what_training_never_saw():
    """agents-real.toml: real.toml's cells, the recorded ones on the recordings' last 20 % (training replays the
    first 60 %, its validation the next 20 %) in 30 s windows, seeds of its own; every recorded cell can draw."""
    from hybridnav import scenarios
    from hybridnav.agents.train import REAL_TRAINING_SPAN, REAL_VALIDATION_SPAN, REAL_WINDOW

    real, test = protocols.load("real"), protocols.load(Path(protocols.__file__).parent / "protocols/agents-real.toml")
    assert [c.label for c in test.cells] == [c.label for c in real.cells] and test.base_seed != real.base_seed
    held_out = {"span": [0.8, 1.0], "window": REAL_WINDOW}
    assert REAL_TRAINING_SPAN[1] <= REAL_VALIDATION_SPAN[1] <= held_out["span"][0]
    for mine, theirs in zip(test.cells, real.cells, strict=True):
        recorded = mine.scenario == "recorded"
        assert (mine.scenario, mine.task) == (theirs.scenario, theirs.task)
        assert dict(mine.params) == {**theirs.params, **(held_out if recorded else {})}, mine.label
        if recorded:
            scenarios.make("recorded", seed=test.base_seed, task=mine.task, **dict(mine.params))
    fourth = [f"sdrl-{variant}@real" for variant in ("complete", "safe", "nosafe", "raw")]
    assert [*fourth, "mpc", "reference"] == list(test.planners)  # the fourth generation's agents, not the paper's
    for cell in (c for c in test.cells if c.planners):  # the floors with walls: OMPL's path under each of them
        assert {f"ompl+{p}" for p in [*fourth, "mpc"]} <= set(cell.planners), cell.label


def test_agents_real_vip_has_the_vip_tasks_on_what_training_never_saw():
    """agents-real-vip.toml: guiding among agents-real.toml's recorded people (the same held-out span and window)
    and guiding and following in its fitted open room, on seeds of its own, with agents-real.toml's planners."""
    from hybridnav import scenarios

    folder = Path(protocols.__file__).parent / "protocols"
    test, vip = protocols.load(folder / "agents-real.toml"), protocols.load(folder / "agents-real-vip.toml")
    assert vip.base_seed not in (test.base_seed, protocols.load("real").base_seed)
    assert vip.planners == test.planners and vip.timeout == test.timeout
    reactive = {
        c.params["recording"]: c for c in test.cells if c.label.endswith("-reactive") and c.task == "navigation"
    }
    recorded = [c for c in vip.cells if c.scenario == "recorded"]
    assert sorted(c.params["recording"] for c in recorded) == sorted(reactive)
    for cell in recorded:
        assert cell.task == "guiding" and dict(cell.params) == dict(reactive[cell.params["recording"]].params)
        scenarios.make("recorded", seed=vip.base_seed, task=cell.task, **dict(cell.params))
    (open_room,) = [c for c in test.cells if c.label == "fitted-open"]
    fitted = [c for c in vip.cells if c.scenario == "crowd"]
    assert sorted(c.task for c in fitted) == ["following", "guiding"]
    assert all(dict(c.params) == dict(open_room.params) for c in fitted)


def test_hybrid_real_runs_agents_reals_floors_with_walls_behind_ompl():
    """hybrid-real.toml: agents-real.toml's station and indoor floors, the same episodes, with the MPC, the agent and
    the blend on it each behind OMPL's path."""
    folder = Path(protocols.__file__).parent / "protocols"
    test, walls = protocols.load(folder / "agents-real.toml"), protocols.load(folder / "hybrid-real.toml")
    assert (walls.base_seed, walls.timeout) == (test.base_seed, test.timeout)
    theirs = {c.label: c for c in test.cells}
    for cell in walls.cells:
        mine = theirs[cell.label]
        assert (cell.scenario, cell.task, dict(cell.params)) == (mine.scenario, mine.task, dict(mine.params))
        assert "ompl+mpc" in mine.planners and "ompl+sdrl-complete@real" in mine.planners
    seeds = {(s.cell, s.episode): s.seed for s in protocols.select(test)}
    assert all(seeds[s.cell, s.episode] == s.seed for s in protocols.select(walls))
    assert [(d.label, d.name, dict(d.settings)) for d in walls.configured] == [
        ("ompl+sdrl+mpc@real", "ompl+sdrl+mpc", {"local": {"agent": "sdrl-complete@real"}})
    ]


def test_builtin_names_and_paths_load_the_same(tmp_path: Path):
    by_name = protocols.load("quick")
    by_path = protocols.load(protocols.builtin_path("quick"))
    assert by_name.hash == by_path.hash and by_name.to_dict()["cells"] == by_path.to_dict()["cells"]


# ------------------------------------------------------------------ expansion and seeds
def test_expansion_is_deterministic_and_ordered(tmp_path: Path):
    p = protocols.load(write(tmp_path, GOOD))
    specs = expand(p)
    assert specs == expand(protocols.load(write(tmp_path, GOOD)))
    assert [s.key for s in specs] == [
        "reference|a|0", "ompl|a|0", "reference|a|1", "ompl|a|1", "reference|a|2", "ompl|a|2",
        "ompl+mpc|b|0", "reference|b|0", "ompl+mpc|b|1", "reference|b|1",
    ]  # fmt: skip
    assert len({s.key for s in specs}) == len(specs)
    assert all(s.metrics == ("success", "spl") and s.timeout == 20.0 for s in specs)


def test_seed_depends_on_base_seed_label_and_index_only(tmp_path: Path):
    specs = expand(protocols.load(write(tmp_path, GOOD)))
    for s in specs:
        assert s.seed == episode_seed(3, s.cell, s.episode)
    # Every planner faces the same situation.
    by_situation: dict[tuple[str, int], set[int]] = {}
    for s in specs:
        by_situation.setdefault((s.cell, s.episode), set()).add(s.seed)
    assert all(len(seeds) == 1 for seeds in by_situation.values())
    assert len({next(iter(v)) for v in by_situation.values()}) == len(by_situation)
    # Golden values: stored results stay comparable across versions of this code.
    assert episode_seed(2021, "random", 0) == 3664752343
    assert episode_seed(2021, "random", 1) != episode_seed(2022, "random", 1) != episode_seed(2021, "crowd", 1)


def test_episode_override_and_planner_subset_keep_the_seeds(tmp_path: Path):
    p = protocols.load(write(tmp_path, GOOD))
    full = {s.key: s for s in expand(p)}
    few = expand(p, episodes=1, planners=["reference"])
    assert [s.key for s in few] == ["reference|a|0", "reference|b|0"]
    assert all(s == full[s.key] for s in few)
    # More than a cell has: the cell's own count.
    assert len(expand(p, episodes=100)) == len(full)
    # A planner no cell lists joins every cell, one with a planner list of its own ("b") too: it ran in no
    # station or indoor cell of the built-in protocols.
    extra = expand(p, planners=["reference", "my.pkg:Planner", "ompl+my.pkg:Planner"])
    for name in ("my.pkg:Planner", "ompl+my.pkg:Planner"):
        keys = [s.key for s in extra if s.planner == name]
        assert keys == [f"{name}|a|{i}" for i in range(3)] + [f"{name}|b|{i}" for i in range(2)]
    assert [s.key for s in extra if s.cell == "b" and s.episode == 0] == [
        "reference|b|0", "my.pkg:Planner|b|0", "ompl+my.pkg:Planner|b|0"
    ]  # fmt: skip
    # ompl+<module:Class> is a planner name a protocol and --planners take (it was "malformed").
    protocols.validate_planner_name("ompl+my.pkg:Planner")
    _, labels = protocols.add_planners(p, ["ompl+my.pkg:Planner"])
    assert labels == ("ompl+my.pkg:Planner",)
    # A planner of the protocol runs where the protocol lists it: "ompl" stays out of "b".
    assert {s.cell for s in expand(p, planners=["ompl"])} == {"a"}
    with pytest.raises(ValueError, match="episodes"):
        expand(p, episodes=0)


def test_a_selection_from_a_later_episode_keeps_the_seeds_and_keys(tmp_path: Path):
    p = protocols.load(write(tmp_path, GOOD))  # cell a: 3 episodes, cell b: 2
    full = {s.key: s for s in expand(p)}
    later = protocols.select(p, first=1, planners=["reference"])
    specs = list(later)
    assert [s.key for s in specs] == ["reference|a|1", "reference|a|2", "reference|b|1"]
    assert all(s == full[s.key] for s in specs) and len(later) == 3
    assert "reference|a|2" in later and "reference|a|0" not in later and "reference|a|3" not in later
    # episodes counts from the first one; a cell too short for the offset runs nothing.
    assert [s.key for s in expand(p, first=1, episodes=1, planners=["reference"])] == ["reference|a|1", "reference|b|1"]
    assert [s.key for s in expand(p, first=2, planners=["reference"])] == ["reference|a|2"]
    assert len(protocols.select(p, first=3)) == 0
    # The selections from 0 and from 1 together are the whole protocol, each episode once.
    assert sorted(s.key for s in expand(p, episodes=1) + expand(p, first=1)) == sorted(full)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="first"):
            expand(p, first=bad)


def test_specs_make_their_scenario(tmp_path: Path):
    spec = expand(protocols.load(write(tmp_path, GOOD)))[-1]
    sc = spec.make_scenario()
    assert (sc.name, sc.task, sc.seed, len(sc.pedestrians.pos)) == ("crowd", "following", spec.seed, 5)
    assert sc.params.group_size == (2, 3)


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("old", "new", "key", "allowed"),
    [
        ('planners = ["reference", "ompl"]', 'planners = ["reference", "opml"]', "planners[1]", "'mpc'"),
        ('planners = ["ompl+mpc", "reference"]', 'planners = ["ompl+mcp", "reference"]', "planners[0]", "ompl+"),
        ('planners = ["reference", "ompl"]', 'planners = ["reference", "mpc+ompl"]', "planners[1]", "ompl+<local>"),
        ('planners = ["reference", "ompl"]', 'planners = ["reference", "a b:C"]', "planners[1]", "module:ClassName"),
        ('planners = ["reference", "ompl"]', "planners = []", "planners", "non-empty list"),
        ('planners = ["reference", "ompl"]', 'planners = ["ompl", "ompl"]', "planners", "each planner once"),
        ('scenario = "random"', 'scenario = "randon"', "scenario", "'running'"),
        ('task = "navigation"', 'task = "nav"', "task", "'guiding'"),
        ('metrics = ["success", "spl"]', 'metrics = ["success", "sucess"]', "metrics[1]", "'time_to_goal'"),
        ('metrics = ["success", "spl"]', 'metrics = "some"', "metrics", '"all"'),
        ("episodes = 3", "episodes = 0", "episodes", "an integer in 1..100000"),
        ("episodes = 3", "episodes = -2", "episodes", "an integer in 1..100000"),
        ("episodes = 3", "episodes = 2.5", "episodes", "an integer in 1..100000"),
        # issue 13: a count beyond the limit is refused before any spec is built (it was built whole in memory)
        ("episodes = 3", "episodes = 1000000000000", "episodes=1000000000000", "an integer in 1..100000"),
        ("base_seed = 3", "base_seed = -1", "base_seed", "an integer >= 0"),
        ("timeout = 20.0", "timeout = 0", "timeout=0", "a finite number in [1, 3600] [s]"),
        # issue 13: an episode of one ten-thousandth of a step, or of 1e300 s, was accepted
        ("timeout = 20.0", "timeout = 1e-9", "timeout=1e-09", "a finite number in [1, 3600] [s]"),
        ("timeout = 20.0", "timeout = 1e300", "timeout=1e+300", "a finite number in [1, 3600] [s]"),
        ("timeout = 20.0", "timeout = nan", "timeout=nan", "a finite number in [1, 3600] [s]"),
        ('label = "b"', 'label = "a"', "label", "not used by another cell"),
        ('label = "b"', 'label = "b|c"', "label", "letters, digits"),
        ("timeout = 20.0", "timeout = 20.0\ntimout = 3", "timout", "'timeout'"),
        ('label = "a"', 'label = "a"\nepisode = 3', "cells[0]: key 'episode' is unknown", "'episodes'"),
        ("{ n_pedestrians = 5 }", "{ n_pedestrian = 5 }", "params: key 'n_pedestrian' is unknown", "'n_pedestrians'"),
        ("{ n_pedestrians = 5 }", "{ n_pedestrians = -5 }", "params", "an integer in 0..10000"),
        # issue 13: a scenario parameter's own error names the parameter (was a bare TypeError / ValueError)
        ("{ n_pedestrians = 5 }", "{ speed = 'fast' }", "params", "ScenarioParams.speed='fast' is invalid"),
        ("{ n_pedestrians = 5 }", "{ group_size = [2] }", "params", "ScenarioParams.group_size=(2,) is invalid"),
        ("{ n_pedestrians = 5 }", "{ map = 'open 1.2.3x5' }", "params", "unknown map 'open 1.2.3x5'"),
        ("{ n_pedestrians = 5 }", "{ task = 'guiding' }", "params: key 'task' is unknown", "'speed'"),
        ('name = "t"', "", "name", "missing"),
    ],
)
def test_a_bad_protocol_is_rejected_naming_file_key_and_allowed_values(tmp_path, old, new, key, allowed):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ValueError) as info:
        protocols.load(path)
    message = str(info.value)
    assert str(path) in message and key in message and allowed in message, message


def test_not_toml_and_no_file_are_rejected(tmp_path: Path):
    path = write(tmp_path, "name = \n")
    with pytest.raises(ValueError, match=rf"{path}: not valid TOML"):
        protocols.load(path)
    with pytest.raises(ValueError, match=r"nope.toml' not found; allowed: one of \['quick', 'paper'"):
        protocols.load(tmp_path / "nope.toml")


def test_protocol_hash_covers_situations_not_counts(tmp_path: Path):
    base = protocols.load(write(tmp_path, GOOD))
    more = protocols.load(write(tmp_path, GOOD.replace("episodes = 3", "episodes = 30")))
    fewer_planners = protocols.load(write(tmp_path, GOOD.replace('["reference", "ompl"]', '["reference"]')))
    other_seed = protocols.load(write(tmp_path, GOOD.replace("base_seed = 3", "base_seed = 4")))
    other_params = protocols.load(write(tmp_path, GOOD.replace("{ n_pedestrians = 5 }", "{ n_pedestrians = 6 }")))
    other_timeout = protocols.load(write(tmp_path, GOOD.replace("timeout = 20.0", "timeout = 21.0")))
    assert base.hash == more.hash == fewer_planners.hash
    assert len({base.hash, other_seed.hash, other_params.hash, other_timeout.hash}) == 4


def test_a_cell_runs_a_named_robot_and_its_identity_records_it(tmp_path: Path):
    from hybridnav.sim.robot import ROBOT_PROFILES

    base = protocols.load(write(tmp_path, GOOD))
    walking = protocols.load(
        write(tmp_path, GOOD.replace("{ n_pedestrians = 5 }", '{ n_pedestrians = 5, robot = "walking" }'))
    )
    assert walking.hash != base.hash  # a stored episode of the paper's robot is never resumed with another
    assert walking.to_dict()["cells"][0]["params"]["robot"] == "walking"  # the store's metadata
    spec = expand(walking)[0]
    assert spec.make_scenario().params.world.robot == ROBOT_PROFILES["walking"]
    assert expand(base)[0].make_scenario().params.world.robot == ROBOT_PROFILES["paper"]
    bad = write(tmp_path, GOOD.replace("{ n_pedestrians = 5 }", '{ n_pedestrians = 5, robot = "fast" }'))
    with pytest.raises(
        ValueError, match=r"cells\[0\] \(a\): params.*ScenarioParams.robot='fast'.*\['paper', 'walking'\]"
    ):
        protocols.load(bad)
