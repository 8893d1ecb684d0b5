"""The agents' ablation tables (eval.ablation) from synthetic episode rows with known counts."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest
from scipy import stats as sps

from eval import protocol as protocols
from eval import stats
from eval.ablation import COMPARISONS, ablation_markdown, agent_of, main, planned_comparisons
from hybridnav.agents.policy import load_policy


def conditions(cell, leave_out: tuple[str, ...] = ("planners",)) -> dict:
    """A protocol cell's definition without the keys ``leave_out`` (default: its planners): what its episodes are."""
    return {k: v for k, v in cell.to_dict().items() if k not in leave_out}


def rows_of(planner: str, cell: str, task: str, successes: int, n: int, **metrics) -> list[dict]:
    return [
        {"planner": planner, "cell": cell, "task": task, "outcome": "success" if k < successes else "collision"}
        | {m: (v(k) if callable(v) else v) for m, v in metrics.items()}
        for k in range(n)
    ]


@pytest.fixture
def rows() -> list[dict]:
    out = []
    for agent, seeds in (("sdrl-complete", (18, 16)), ("sdrl-raw", (10, 6)), ("sdrl-nosafe", (12, 12))):
        for s, k in enumerate(seeds):
            out += rows_of(f"{agent}.seed{s}", "random", "navigation", k, 20, intrusion_child=0.1 * (s + 1))
            out += rows_of(f"{agent}.seed{s}", "guiding", "guiding", k // 2, 20, vip_distance_std=1.5, task_success=1)
    return out


def test_labels_name_the_agent_before_the_seed():
    assert agent_of("sdrl-complete.seed2") == "sdrl-complete"
    assert agent_of("mpc") == "mpc"


def test_seeds_are_pooled_and_the_planned_comparisons_tested(rows):
    md = ablation_markdown(rows)
    assert "| random | sdrl-complete | seed0: 18/20 = 90 %" in md
    assert "seed1: 16/20 = 80 %" in md and "| 34/40 = 85 %" in md
    line = next(x for x in md.splitlines() if x.startswith("| random | sdrl-complete | sdrl-raw |"))
    p = sps.fisher_exact([[34, 6], [16, 24]]).pvalue
    assert "| 34/40 | 16/40 |" in line and f"{p:.3g}" in line
    # Holm over the cell's two testable comparisons (sdrl-safe is absent): the smaller p doubled.
    p_nosafe = sps.fisher_exact([[34, 6], [24, 16]]).pvalue
    assert line.endswith(f"| {min(1.0, 2 * min(p, p_nosafe)):.3g} |")
    assert not re.search(r"\| sdrl-safe \| sdrl-nosafe \|", md)


def test_the_planned_comparisons_are_pooled_over_the_cells(rows):
    """Complete against raw: 34/40 against 16/40 in random, 17/40 against 8/40 in guiding; as equally many
    episodes each, the cells weigh the same: (45 + 22.5) / 2 points. And across the seeds, Welch's test."""
    md = ablation_markdown(rows)
    line = next(x for x in md.splitlines() if x.startswith("| sdrl-complete | sdrl-raw | 2 |"))
    assert "| 51/80 = 64 % [53, 73] | 24/80 = 30 % [21, 41] | +33.8 [" in line
    expected = stats.stratified_difference([(34, 40, 16, 40), (17, 40, 8, 40)])
    assert f"[{100 * expected['lo']:+.1f}, {100 * expected['hi']:+.1f}]" in line
    assert f"| {100 * expected['detectable']:.1f} |" in line
    # Each seed over both cells: complete (18 + 9) / 40 and (16 + 8) / 40, raw (10 + 5) / 40 and (6 + 3) / 40.
    welch = sps.ttest_ind([0.675, 0.6], [0.375, 0.225], equal_var=False).pvalue
    assert line.endswith(f"| 67.5 / 60.0 | 37.5 / 22.5 | {welch:.3g} |")


def test_the_planned_comparisons_hold_within_each_generation(rows):
    """The fourth generation's agents (``sdrl-complete@real``) are compared as the third generation's are, and
    never across generations."""
    real = [r | {"planner": r["planner"].replace(".seed", "@real.seed")} for r in rows]
    md = ablation_markdown(rows + real)
    assert any(x.startswith("| random | sdrl-complete@real | sdrl-raw@real | 34/40 | 16/40 |") for x in md.splitlines())
    assert any(x.startswith("| random | sdrl-complete | sdrl-raw | 34/40 | 16/40 |") for x in md.splitlines())
    assert not re.search(r"\| sdrl-complete \| sdrl-raw@real \|", md)
    assert planned_comparisons(["mpc", "sdrl-complete@real"])[len(COMPARISONS)] == (
        "sdrl-complete@real",
        "sdrl-raw@real",
    )


def test_each_agent_is_tested_against_the_floor_when_the_run_has_it(rows):
    assert "Against the floor" not in ablation_markdown(rows)
    md = ablation_markdown(rows + rows_of("reference", "random", "navigation", 25, 40))
    line = next(x for x in md.splitlines() if x.startswith("| random | sdrl-complete | 34/40 | 25/40 |"))
    p = {k: sps.fisher_exact([[k, 40 - k], [25, 15]]).pvalue for k in (34, 16, 24)}  # complete, raw, nosafe
    assert p[34] < p[16] < p[24]  # so Holm multiplies complete's p, the smallest of the cell's three, by 3
    holm = 3 * p[34]
    assert "| +22 |" in line and f"| {p[34]:.3g} | {holm:.3g} |" in line
    assert "| random | sdrl-raw | 16/40 | 25/40 | -22 |" in md
    assert not any(x.startswith("| guiding | sdrl-complete | 17/40 | ") for x in md.splitlines())  # no floor there


def test_intrusion_per_type_and_vip_numbers_pool_the_seeds(rows):
    md = ablation_markdown(rows)
    intrusion = md[md.index("## Safety-zone intrusion") :]
    row = next(x for x in intrusion.splitlines() if x.startswith("| sdrl-complete | ") and "[" in x)
    assert row.split(" | ")[2].startswith("0.150")  # children: mean of 0.1 (seed 0) and 0.2 (seed 1)
    assert "| guiding | sdrl-raw | 40/40 = 100 %" in md and "| 1.500 [1.500, 1.500] |" in md


def test_the_command_names_a_folder_without_results(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nothing")])
    assert "nothing: no results store there (expected a folder with results.sqlite)" in capsys.readouterr().err


class StoredRows:
    """A results store's stand-in: ``rows()`` gives the rows it was made with."""

    def __init__(self, rows: list[dict]):
        self._rows = rows

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def rows(self) -> list[dict]:
        return self._rows


def test_the_command_counts_each_cells_first_episodes_when_told(tmp_path, monkeypatch, capsys):
    """A run that took one planner further (200 episodes) than the others (100) is compared on the first N."""
    stored = [r | {"episode": k} for k, r in enumerate(rows_of("sdrl-complete.seed0", "random", "navigation", 12, 20))]
    stored += [r | {"episode": k} for k, r in enumerate(rows_of("sdrl-raw.seed0", "random", "navigation", 3, 10))]
    monkeypatch.setattr("eval.ablation.Store.open", lambda path: StoredRows(stored))
    out = tmp_path / "first.md"
    assert main([str(tmp_path), "--episodes", "10", "--out", str(out)]) == 0
    assert "| random | sdrl-complete | seed0: 10/10 = 100 %" in out.read_text()
    assert main([str(tmp_path)]) == 0  # every episode, into the run's folder
    assert "| random | sdrl-complete | seed0: 12/20 = 60 %" in (tmp_path / "ablation.md").read_text()
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--episodes", "0"])
    assert "--episodes must be >= 1, got 0" in capsys.readouterr().err


def test_seed_labels_are_valid_protocol_planner_labels(tmp_path):
    """A run of seeds is an ordinary protocol: ``<agent>.<seed>`` labels pass its validation."""
    path = tmp_path / "seeds.toml"
    path.write_text(
        'name = "seeds"\nbase_seed = 1\ntimeout = 5.0\n'
        'planners = [{ name = "reference", label = "reference.seed0" }, '
        '{ name = "reference", label = "reference.seed1", turn_gain = 0.5 }]\n'
        '[[cells]]\nlabel = "random"\nscenario = "random"\ntask = "navigation"\nepisodes = 1\n'
    )
    assert [agent_of(p) for p in protocols.load(path).all_planners] == ["reference", "reference"]


def seeds_commit(root: Path) -> str:
    """The commit that holds the seeds' weights: docs/results.md's restore command for ``runs/seeds``."""
    text = (root / "docs" / "results.md").read_text(encoding="utf-8")
    [commit] = re.findall(r"git archive ([0-9a-f]{12,40}) benchmarks/results/agents_v7 \| tar -x -C runs/seeds", text)
    return commit


def test_the_ablation_protocol_runs_every_seed_of_every_agent():
    """eval/protocols/ablation.toml: three seeds of each agent, on agents.toml's cells, each a checkpoint that
    docs/results.md's restore command brings back into runs/seeds (checked in git's history where it is there)."""
    root = Path(__file__).resolve().parents[2]
    ablation = protocols.load(root / "eval" / "protocols" / "ablation.toml")
    agents = protocols.load("agents")
    seeds = [ablation.definition(label) for label in ablation.all_planners if label != "reference"]
    assert sorted({agent_of(p.label) for p in seeds}) == sorted(agents.planners)
    assert all(sum(agent_of(p.label) == a for p in seeds) == 3 for a in agents.planners)
    commit = seeds_commit(root)
    in_history = (root / ".git").exists() and subprocess.run(
        ["git", "-C", str(root), "cat-file", "-e", f"{commit}^{{commit}}"], capture_output=True, check=False
    ).returncode == 0
    for planner in seeds:
        agent = planner.settings["agent"]
        assert agent.startswith("runs/seeds/agents_v7/"), planner.label
        if (root / agent).with_suffix(".pt").exists():  # restored
            _, meta = load_policy(root / agent)
        elif in_history:
            stored = "benchmarks/results/" + agent.removeprefix("runs/seeds/")
            for suffix in (".pt", ".json"):
                shown = subprocess.run(
                    ["git", "-C", str(root), "cat-file", "-e", f"{commit}:{stored}{suffix}"], check=False
                )
                assert shown.returncode == 0, (planner.label, stored + suffix)
            meta = json.loads(
                subprocess.run(
                    ["git", "-C", str(root), "show", f"{commit}:{stored}.json"], capture_output=True, check=True
                ).stdout
            )
        else:
            continue
        assert meta["variant"] == planner.name.removeprefix("sdrl-") and meta["waypoints"], planner.label
    assert "reference" in ablation.all_planners  # the trivial planner, the lower bound every agent must clear
    # The same base seed and cell labels: a cell's first episodes are agents.toml's.
    assert ablation.base_seed == agents.base_seed
    assert [c.label for c in ablation.cells] == [c.label for c in agents.cells]
    # ... and the same conditions: everything of a cell but the planners that run it.
    assert [conditions(c) for c in ablation.cells] == [conditions(c) for c in agents.cells]


def test_the_targets_protocol_shares_the_random_cell_and_adds_the_oblivious_crowd():
    """eval/protocols/targets.toml: agents.toml's random episodes (same label, base seed, conditions), the
    oblivious crowd beside them, and the two planners the targets are measured against."""
    root = Path(__file__).resolve().parents[2]
    targets = protocols.load(root / "eval" / "protocols" / "targets.toml")
    agents = protocols.load("agents")
    assert targets.base_seed == agents.base_seed
    random = {c.label: c for c in agents.cells}["random"].to_dict()
    cells = {c.label: c.to_dict() for c in targets.cells}
    assert cells["random"] == random
    oblivious = cells["random-oblivious"]
    assert oblivious["params"] == {**random["params"], "crowd_behaviour": "oblivious"}
    assert {k: v for k, v in oblivious.items() if k not in ("label", "description", "params")} == {
        k: v for k, v in random.items() if k not in ("label", "params")
    }
    assert set(agents.planners) | {"reference", "mpc"} == set(targets.all_planners)


def test_an_agent_of_some_cells_only_has_rows_there_only(rows):
    md = ablation_markdown(rows + rows_of("ompl+sdrl-complete", "random", "navigation", 5, 10))
    assert "| random | ompl+sdrl-complete | ompl+sdrl-complete: 5/10 = 50 %" in md
    assert not any(x.startswith("| guiding | ompl+sdrl-complete |") for x in md.splitlines())


def test_the_lookahead_protocol_runs_the_agents_cells_with_and_without_the_lookahead():
    """eval/protocols/lookahead.toml: agents.toml's six cells (same labels, base seed, conditions) and targets.toml's
    oblivious cell; the shipped agents, the floor, and sdrl-complete with ``lookahead = 0`` under the label the
    planned comparison names."""
    root = Path(__file__).resolve().parents[2]
    look = protocols.load(root / "eval" / "protocols" / "lookahead.toml")
    agents = protocols.load("agents")
    targets = protocols.load(root / "eval" / "protocols" / "targets.toml")
    assert look.base_seed == agents.base_seed == targets.base_seed
    cells = {c.label: conditions(c) for c in look.cells}
    for c in agents.cells:
        assert cells[c.label] == conditions(c)
    assert cells["random-oblivious"] == {c.label: c.to_dict() for c in targets.cells}["random-oblivious"]
    assert len(cells) == len(agents.cells) + 1
    alone = look.definition("sdrl-complete-nolookahead")
    assert (alone.name, dict(alone.settings)) == ("sdrl-complete", {"lookahead": 0})
    assert ("sdrl-complete", "sdrl-complete-nolookahead") in COMPARISONS
    assert set(agents.all_planners) | {"reference", "sdrl-complete-nolookahead"} == set(look.all_planners)


def test_the_mpc_cells_protocol_runs_the_mpc_on_the_agents_cells_first_episodes():
    """eval/protocols/mpc-cells.toml: the MPC on agents.toml's cells but random (targets.toml runs it there), with
    agents.toml's labels, base seed and conditions but fewer episodes (so its episodes are agents.toml's first)."""
    root = Path(__file__).resolve().parents[2]
    mpc = protocols.load(root / "eval" / "protocols" / "mpc-cells.toml")
    agents = protocols.load("agents")
    assert mpc.base_seed == agents.base_seed
    theirs = {c.label: c for c in agents.cells}
    assert {c.label for c in mpc.cells} == set(theirs) - {"random"}
    for c in mpc.cells:
        assert conditions(c, ("planners", "episodes")) == conditions(theirs[c.label], ("planners", "episodes"))
        assert 0 < c.episodes <= theirs[c.label].episodes
    assert set(mpc.all_planners) == {"mpc", "ompl+mpc"}


def test_the_lookahead_turn_protocol_runs_the_lookahead_protocols_episodes_with_turned_people():
    """eval/protocols/lookahead-turn.toml: lookahead.toml's cells (labels, base seed, conditions, episodes), for the
    three agents whose lookahead predicts people, each with the turned people under its own label."""
    root = Path(__file__).resolve().parents[2]
    turn = protocols.load(root / "eval" / "protocols" / "lookahead-turn.toml")
    look = protocols.load(root / "eval" / "protocols" / "lookahead.toml")
    assert turn.base_seed == look.base_seed
    assert [conditions(c) for c in turn.cells] == [conditions(c) for c in look.cells]
    for agent in ("sdrl-complete", "sdrl-safe", "sdrl-nosafe"):
        d = turn.definition(f"{agent}-turn45")
        assert (d.name, d.settings) == (agent, {"lookahead": {"turn": 45, "turn_horizon": 2}})
