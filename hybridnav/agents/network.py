"""The SARL-style network of the semantic agents, as a stable-baselines3 features extractor.

Per frame (docs/design.md section 4, Chen et al. 2019):

* the 7 obstacle blocks (5 humans + 2 robot obstacles, 19 values each) go
  through one shared MLP to embeddings ``e_i``;
* attention: a score per block from ``[e_i, mean_j e_j]``, softmax over the
  *real* blocks (a block whose obstacle distance holds the invalid fill
  value is padding and gets no weight), crowd feature ``Σ α_i e_i``;
* the 360 lidar ranges go through their own body network (360→256→128→64,
  the authors' sizes);
* ``[time, flag, VIP(9), robot state(9), lidar features, crowd feature]``
  is the feature vector that SB3's separate policy and value heads receive
  (the paper feeds time, robot state, flag and VIP directly; the robot
  state, which holds the current goal, is read from the first block, where
  every variant keeps it — it must not depend on a human being in view).

Inputs are scaled by fixed per-field constants derived from the observation
layout (ranges by the lidar range, angles by π, ...), stored as a buffer so
that they travel with the weights. With a frame history, each frame is
encoded the same way and the features are concatenated.
"""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from hybridnav.agents.observation import (
    BLOCK_FIELDS,
    BLOCK_SIZE,
    INVALID,
    N_HUMAN_BLOCKS,
    N_ROBOT_BLOCKS,
    OBS_SIZE,
    SEGMENTS,
    SELF_FIELDS,
    SLICES,
)

__all__ = ["SARLExtractor", "field_scales"]

N_BLOCKS = N_HUMAN_BLOCKS + N_ROBOT_BLOCKS
_RHO = next(i for i, f in enumerate(BLOCK_FIELDS) if f.name == "rho")
N_SELF = len(SELF_FIELDS)  # the robot's self state, the first values of every block
# Scale of a field without finite bounds, by unit.
_UNIT_SCALE = {"m": 10.0, "m/s": 1.0, "rad/s": 1.0, "rad": math.pi}


def field_scales() -> np.ndarray:
    """Divisors ``(504,)`` that bring every observation value to about [-1, 1]."""
    scales = []
    for seg in SEGMENTS:
        for _ in range(seg.count):
            for f in seg.fields:
                bound = max(abs(f.low), abs(f.high))
                scales.append(bound if math.isfinite(bound) and bound > 0 else _UNIT_SCALE.get(f.unit, 1.0))
    out = np.array(scales, dtype=np.float32)
    assert len(out) == OBS_SIZE
    return out


def _mlp(sizes: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


class SARLExtractor(BaseFeaturesExtractor):
    """Features of one or more 504-value frames (see the module docstring).

    Args:
        observation_space: a Box of ``history × 504`` values.
        block_hidden: sizes of the shared block MLP after the 19 inputs.
        attention_hidden: hidden sizes of the attention score MLP.
        lidar_hidden: sizes of the lidar body after the 360 inputs.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        block_hidden: tuple[int, ...] = (64, 32),
        attention_hidden: tuple[int, ...] = (64,),
        lidar_hidden: tuple[int, ...] = (256, 128, 64),
    ) -> None:
        size = int(np.prod(observation_space.shape))
        if size % OBS_SIZE:
            raise ValueError(f"SARLExtractor: observation size must be a multiple of {OBS_SIZE}, got {size}")
        self.history = size // OBS_SIZE
        self.n_lidar = SLICES["lidar"].stop - SLICES["lidar"].start
        n_direct = SLICES["lidar"].start + N_SELF  # time, flag, VIP, robot state
        per_frame = n_direct + lidar_hidden[-1] + block_hidden[-1]
        super().__init__(observation_space, features_dim=self.history * per_frame)
        self.block_net = _mlp((BLOCK_SIZE, *block_hidden))
        self.attention_net = nn.Sequential(
            _mlp((2 * block_hidden[-1], *attention_hidden)), nn.Linear(attention_hidden[-1], 1)
        )
        self.lidar_net = _mlp((self.n_lidar, *lidar_hidden))
        self.register_buffer("scale", torch.as_tensor(field_scales()))

    def attention(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Embeddings ``(B, 7, E)`` and attention weights ``(B, 7)`` of raw frames ``(B, 504)``.

        Weights are zero on padding blocks and sum to one over the real ones
        (all zero when no block is real).
        """
        start = SLICES["human"].start
        blocks_raw = frames[:, start : start + N_BLOCKS * BLOCK_SIZE].reshape(-1, N_BLOCKS, BLOCK_SIZE)
        real = blocks_raw[:, :, _RHO] != INVALID
        blocks = blocks_raw / self.scale[start : start + BLOCK_SIZE]
        e = self.block_net(blocks)
        realf = real.to(e.dtype).unsqueeze(-1)
        mean = (e * realf).sum(1, keepdim=True) / realf.sum(1, keepdim=True).clamp(min=1.0)
        scores = self.attention_net(torch.cat([e, mean.expand_as(e)], dim=-1)).squeeze(-1)
        scores = scores.masked_fill(~real, -torch.inf)
        weights = torch.softmax(scores, dim=1)
        weights = torch.where(real.any(1, keepdim=True), weights, torch.zeros_like(weights))
        return e, weights

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        frames = observations.reshape(-1, OBS_SIZE)
        e, weights = self.attention(frames)
        crowd = (weights.unsqueeze(-1) * e).sum(1)
        scaled = frames / self.scale
        lidar = self.lidar_net(scaled[:, SLICES["lidar"]])
        start = SLICES["human"].start
        direct = torch.cat([scaled[:, : SLICES["lidar"].start], scaled[:, start : start + N_SELF]], dim=1)
        return torch.cat([direct, lidar, crowd], dim=1).reshape(observations.shape[0], -1)
