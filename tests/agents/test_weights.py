"""Regression tests of issue 13 for agent files: a bad weights or metadata file is refused, naming it.

Before, a truncated ``.pt`` raised torch's own ``RuntimeError``, an invalid or partial ``.json``
a ``JSONDecodeError`` or ``KeyError``, none naming the file; weights with a NaN loaded and
silently drove straight (every logit NaN, ``argmax`` 0: "forward").
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from hybridnav.agents.policy import WEIGHTS_DIR, SDRLPlanner, load_policy


def copy_agent(folder: Path, name: str = "agent") -> Path:
    """A copy of the shipped ``sdrl-safe`` as ``folder/<name>.pt`` and ``.json``; returns the path without suffix."""
    for suffix in (".pt", ".json"):
        shutil.copy(WEIGHTS_DIR / f"sdrl-safe{suffix}", folder / f"{name}{suffix}")
    return folder / name


def truncate(path: Path) -> Path:
    data = path.with_suffix(".pt").read_bytes()
    path.with_suffix(".pt").write_bytes(data[: len(data) // 2])
    return path.with_suffix(".pt")


def garbage(path: Path) -> Path:
    path.with_suffix(".pt").write_bytes(b"not a zip archive")
    return path.with_suffix(".pt")


def edit_json(text: str) -> Callable[[Path], Path]:
    def edit(path: Path) -> Path:
        path.with_suffix(".json").write_text(text)
        return path.with_suffix(".json")

    return edit


def edit_meta(**changes) -> Callable[[Path], Path]:
    def edit(path: Path) -> Path:
        meta = json.loads(path.with_suffix(".json").read_text())
        for key, value in changes.items():
            if value is None:
                del meta[key]
            else:
                meta[key] = value
        path.with_suffix(".json").write_text(json.dumps(meta))
        return path.with_suffix(".json")

    return edit


def poison(value: float, name: str = "action_net.weight") -> Callable[[Path], Path]:
    """Set one weight of tensor ``name`` to ``value``."""

    def edit(path: Path) -> Path:
        state = torch.load(path.with_suffix(".pt"), weights_only=True)
        state[name].view(-1)[0] = value
        torch.save(state, path.with_suffix(".pt"))
        return path.with_suffix(".pt")

    return edit


@pytest.mark.parametrize(
    ("damage", "words"),
    [
        (truncate, ["agent weights", "cannot be loaded", "truncated"]),
        (garbage, ["agent weights", "cannot be loaded"]),
        (edit_json('{"variant": "complete", '), ["agent metadata", "not valid JSON"]),
        (edit_json("[1, 2]"), ["agent metadata", "lacks", "a JSON object"]),
        (edit_meta(history=None), ["agent metadata", "lacks ['history']"]),
        (edit_meta(variant="everything"), ["agent metadata", "variant='everything' is invalid"]),
        (edit_meta(network="mlp"), ["agent weights", "'mlp' network", "of another agent"]),
        (poison(float("nan")), ["agent weights", "non-finite values", "refusing to load"]),
        (poison(float("inf")), ["agent weights", "non-finite values"]),
    ],
)
def test_a_bad_agent_file_is_refused_naming_it(tmp_path: Path, damage: Callable[[Path], Path], words: list[str]):
    agent = copy_agent(tmp_path)
    bad_file = damage(agent)
    with pytest.raises(ValueError) as info:
        SDRLPlanner(agent)
    message = str(info.value)
    assert str(bad_file) in message and all(w in message for w in words), message
    with pytest.raises(ValueError, match=r"agent (weights|metadata)"):
        load_policy(agent)


def test_nan_weights_are_named_by_tensor(tmp_path: Path):
    agent = copy_agent(tmp_path)
    poison(float("nan"), "mlp_extractor.policy_net.0.bias")(agent)
    with pytest.raises(
        ValueError, match=r"non-finite values \(NaN or inf\) in \['mlp_extractor\.policy_net\.0\.bias'\]"
    ):
        load_policy(agent)


def test_an_intact_copy_still_loads(tmp_path: Path):
    policy, meta = load_policy(copy_agent(tmp_path))
    assert meta["variant"] == "safe" and not policy.training
