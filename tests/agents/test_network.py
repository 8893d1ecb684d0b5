"""The SARL-style network: shapes, attention over real blocks, padding ignored."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from hybridnav.agents.network import N_BLOCKS, N_SELF, SARLExtractor, field_scales
from hybridnav.agents.observation import BLOCK_SIZE, INVALID, OBS_SIZE, SLICES

_RHO = 9  # block field "rho"


def frames(batch: int, real: int, seed: int = 0) -> torch.Tensor:
    """Random frames whose first ``real`` blocks are real and the rest padding (rho = INVALID)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 3.0, size=(batch, OBS_SIZE)).astype(np.float32)
    start = SLICES["human"].start
    blocks = x[:, start : start + N_BLOCKS * BLOCK_SIZE].reshape(batch, N_BLOCKS, BLOCK_SIZE)
    blocks[:, real:, 9:] = INVALID
    x[:, start : start + N_BLOCKS * BLOCK_SIZE] = blocks.reshape(batch, -1)
    return torch.as_tensor(x)


def extractor(history: int = 1) -> SARLExtractor:
    torch.manual_seed(0)
    return SARLExtractor(spaces.Box(-np.inf, np.inf, shape=(history * OBS_SIZE,), dtype=np.float32))


def test_block_rho_index_matches_layout():
    from hybridnav.agents.observation import BLOCK_FIELDS

    assert BLOCK_FIELDS[_RHO].name == "rho"


@pytest.mark.parametrize("history", [1, 3])
def test_output_shape(history: int):
    net = extractor(history)
    x = frames(4 * history, real=7).reshape(4, history * OBS_SIZE)
    out = net(x)
    assert out.shape == (4, net.features_dim)
    assert net.features_dim == history * (SLICES["lidar"].start + N_SELF + 64 + 32)


@pytest.mark.parametrize("real", [1, 3, 7])
def test_attention_sums_to_one_over_real_blocks(real: int):
    _, w = extractor().attention(frames(5, real))
    assert torch.allclose(w.sum(1), torch.ones(5), atol=1e-6)
    assert torch.all(w[:, real:] == 0)
    assert torch.all(w[:, :real] > 0)


def test_no_real_block_gives_zero_weights_and_finite_features():
    net = extractor()
    x = frames(2, real=0)
    _, w = net.attention(x)
    assert torch.all(w == 0)
    assert torch.isfinite(net(x)).all()


def test_robot_state_reaches_the_heads_without_any_real_block():
    net = extractor()
    a = frames(2, real=0, seed=2)
    b = a.clone()
    b[:, SLICES["human"].start + 7] += 3.0  # the goal distance in the robot's self state
    assert not torch.allclose(net(a), net(b))


def test_padding_content_does_not_change_the_features():
    net = extractor()
    a = frames(3, real=2, seed=1)
    b = a.clone()
    start = SLICES["human"].start + 2 * BLOCK_SIZE
    b[:, start : start + 9] += 5.0  # change the padding blocks' self-state part
    assert torch.allclose(net(a), net(b), atol=1e-6)


def test_field_scales_are_positive_and_cover_the_frame():
    s = field_scales()
    assert s.shape == (OBS_SIZE,) and np.all(s > 0) and np.all(np.isfinite(s))
    assert s[SLICES["lidar"]].max() == pytest.approx(8.0)
