"""``ship`` against the reference planner: a median at zero or below it is refused unless forced (issue 33)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from hybridnav import cli
from hybridnav.agents import train as training
from hybridnav.agents.policy import WEIGHTS_DIR
from tests.commands import cli_error


def seed_runs(folder: Path, successes: list[float]) -> list[Path]:
    """Runs of one agent whose ``final`` and ``best`` are the shipped sdrl-complete, with their validation
    kept as :func:`~hybridnav.agents.train.validate` keeps it (``best`` scoring ``success``, ``final`` 0)."""
    runs = []
    for seed, success in enumerate(successes):
        run = folder / f"complete__seed{seed}"
        run.mkdir(parents=True)
        for candidate in training.CANDIDATES:
            for suffix in (".pt", ".json"):
                shutil.copy(WEIGHTS_DIR / f"sdrl-complete{suffix}", run / f"{candidate}{suffix}")
        meta = json.loads((run / "final.json").read_text())
        conditions = [c.label for c in training.validation_conditions(meta.get("config", {}))]
        scores = {"final": {"success": 0.0}, "best": {"success": success}}
        steps = {c: meta["steps"] for c in training.CANDIDATES}
        record = {"episodes": 2, "steps": steps, "conditions": conditions, "scores": scores}
        (run / "validation.json").write_text(json.dumps(record))
        runs.append(run)
    return runs


@pytest.fixture
def reference_scores(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """What the reference planner validates (set it: ``reference_scores.append(x)``); the candidates' scores
    are read from their runs, so the one evaluation left is the reference planner's."""
    scores: list[float] = []

    def evaluate(planner, episodes, **kwargs):
        assert type(planner).__name__ == "ReferencePlanner" and kwargs["seed0"] == training.VALIDATION_SEED_OFFSET
        return {"success": scores[-1]}

    monkeypatch.setattr(training, "evaluate", evaluate)
    return scores


def test_ship_refuses_a_median_below_the_reference_planner_unless_forced(tmp_path, reference_scores, capsys):
    """It shipped a run that validated 0.000 without a word."""
    runs = [str(r) for r in seed_runs(tmp_path, [0.3, 0.2, 0.4])]  # the median: seed0's best, 0.3
    weights = tmp_path / "weights"
    argv = ["ship", *runs, "--name", "sdrl-x", "--episodes", "2", "--weights-dir", str(weights)]
    reference_scores.append(0.5)
    message = cli_error(capsys, argv)
    assert "the median run complete__seed0/best validates 0.300 on 2 validation episodes, below the reference " in (
        message
    )
    assert "(it validates 0.500 on the same episodes)" in message and "--force" in message
    assert not weights.exists()
    assert cli.main([*argv, "--force"]) == 0
    out, err = capsys.readouterr()
    assert "the reference planner validates 0.500 on the same episodes" in out
    assert "warning: shipped with --force although it validates 0.300, below the reference planner (0.500)" in err
    meta = json.loads((weights / "sdrl-x.json").read_text())
    assert meta["reference_validation"] == {"success": 0.5} and "below the reference" in meta["shipped_despite"]
    reference_scores.append(0.3)  # level with it: shipped, and nothing to say
    assert cli.main(argv) == 0 and "warning" not in capsys.readouterr().err
    assert "shipped_despite" not in json.loads((weights / "sdrl-x.json").read_text())


def test_ship_refuses_a_median_at_zero(tmp_path, reference_scores):
    runs = seed_runs(tmp_path, [0.0, 0.0, 0.1])
    reference_scores.append(0.0)
    with pytest.raises(ValueError, match=r"validates 0\.000 on 2 validation episodes, at zero"):
        training.ship(runs, "sdrl-x", episodes=2, weights_dir=tmp_path / "weights")
    meta = training.ship(runs, "sdrl-x", episodes=2, weights_dir=tmp_path / "weights", force=True)
    assert meta["shipped_despite"] == "validates 0.000, at zero (0.000)"
