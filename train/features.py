"""Fourier (positional-encoding) features of the observation for the Q-network.

The paper's state is the UAV position (and band), normalised to [0, 1]; adjacent lattice points
differ by 1/200 there, while the rate cost varies at the 10 m scale of the buildings. A plain
MLP on such inputs fits only slowly varying functions (spectral bias), and in our trials it
could not tell a cell from its neighbour. Encoding each input as
[x, sin(2^k π x), cos(2^k π x) for k < n_frequencies] (Tancik et al., NeurIPS 2020; the
positional encoding of NeRF) gives the network the resolution of the lattice. It changes the
network's input layer only, not the observation the env returns.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["FourierFeatures", "LatticeOneHot"]


class FourierFeatures(BaseFeaturesExtractor):
    """[x, sin(2^k π x_e), cos(2^k π x_e)]: every input as it is, and the Fourier features of
    the inputs ``encoded`` (indices; default all). Counts such as the cell loads are smooth
    in their value and better left out of the encoding."""

    def __init__(self, observation_space: gym.spaces.Box, n_frequencies: int = 8,
                 encoded: list[int] | None = None) -> None:
        if not isinstance(n_frequencies, int) or n_frequencies < 0:
            raise ValueError(f"n_frequencies must be an integer >= 0, got {n_frequencies!r}")
        n_inputs = int(np.prod(observation_space.shape))
        index = list(range(n_inputs)) if encoded is None else [int(i) for i in encoded]
        if not index or min(index) < 0 or max(index) >= n_inputs or len(set(index)) < len(index):
            raise ValueError(f"encoded must be distinct input indices in [0, {n_inputs}), got "
                             f"{encoded!r}")
        super().__init__(observation_space,
                         features_dim=n_inputs + 2 * len(index) * n_frequencies)
        scales = np.pi * 2.0 ** np.arange(n_frequencies)
        self.register_buffer("scales", th.as_tensor(scales, dtype=th.float32))
        self.register_buffer("index", th.as_tensor(index, dtype=th.long))
        self._all = encoded is None

    def forward(self, observations: th.Tensor) -> th.Tensor:
        x = observations.flatten(1)
        chosen = x if self._all else x[:, self.index]
        angles = chosen[..., None] * self.scales  # (B, D, F)
        return th.cat([x, th.sin(angles).flatten(1), th.cos(angles).flatten(1)], dim=1)


class LatticeOneHot(BaseFeaturesExtractor):
    """One-hot codes of the UAV's lattice coordinates (the first three observation entries,
    ``position`` normalised to [0, 1]) followed by the remaining entries as they are.

    The grid-world encoding: every lattice column, row and height level gets its own input, so
    neighbouring cells are as distinct as far ones.
    """

    def __init__(self, observation_space: gym.spaces.Box, lattice_shape: tuple[int, int, int]):
        n_inputs = int(np.prod(observation_space.shape))
        if n_inputs < 3 or len(lattice_shape) != 3 or min(lattice_shape) < 1:
            raise ValueError(f"need a position observation and a 3-D lattice shape, got "
                             f"{n_inputs} inputs and lattice {lattice_shape!r}")
        self.lattice_shape = tuple(int(n) for n in lattice_shape)
        super().__init__(observation_space, features_dim=sum(self.lattice_shape) + n_inputs - 3)
        self.register_buffer("span", th.as_tensor([max(n - 1, 1) for n in self.lattice_shape],
                                                  dtype=th.float32))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        x = observations.flatten(1)
        index = th.round(x[:, :3] * self.span).long()
        parts = [th.nn.functional.one_hot(index[:, i].clamp(0, n - 1), n).float()
                 for i, n in enumerate(self.lattice_shape)]
        return th.cat([*parts, x[:, 3:]], dim=1)
