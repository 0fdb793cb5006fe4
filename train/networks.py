"""Q-network heads for :class:`train.double_dqn.DoubleDQN` (SB3 ``DQNPolicy`` subclasses).

* **Dueling head** (Wang et al., ICML 2016): the hidden layers feed a state value V(s) and
  advantages A(s, a), combined as Q = V + A − mean_a A. With the paper's reward the Q-values
  span tens of units while the action gaps that decide the greedy action are a few tenths
  (one move or one switch); the value stream absorbs the per-state offset so the advantage
  stream fits the gaps at their own scale (README "Training").
* **Output scale**: Q = ``q_offset`` + ``q_scale`` × (network output), fixed (not trained)
  buffers saved with the model, so the layers work on values of order one whatever the
  reward's scale; the Q-values the network returns stay in the reward's units (TD targets,
  ``predict`` and evaluation are unchanged). The defaults (0, 1) are the plain network.

* **Blocked-move mask** (``position_index``, invalid-action masking): a move that would leave
  the flight area keeps the UAV where it is for one step (MODEL §9), a hover that can never
  help; the greedy action (``predict``) is then chosen among the moves that stay inside the
  area, read from the normalised position in the observation (entries ``position_index`` ..
  + 2, in [0, 1]). The Q-values themselves (training, TD targets) are not masked. Off by
  default.

``policy_kwargs={"dueling": True, "q_offset": -40.0, "q_scale": 10.0}`` with
``policy=QPolicy``; :func:`train.model.build_model` does this from the
:class:`~train.config.TrainConfig` fields ``dueling``, ``q_offset`` and ``q_scale``.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn

from multiuav.sim.lattice import N_MOVES, ActionCodec

__all__ = ["DuelingHead", "QPolicy", "ScaledQNetwork"]


def _check_scale(q_offset: float, q_scale: float) -> None:
    if not (math.isfinite(q_offset) and math.isfinite(q_scale) and q_scale > 0):
        raise ValueError(f"q_offset must be finite and q_scale finite and > 0, got "
                         f"{q_offset!r}, {q_scale!r}")


class DuelingHead(nn.Module):
    """Hidden layers, then V(s) (one unit) and A(s, ·) (``n_actions`` units);
    returns V + A − mean_a A."""

    def __init__(self, in_dim: int, n_actions: int, net_arch: list[int],
                 activation_fn: type[nn.Module] = nn.ReLU) -> None:
        super().__init__()
        self.trunk = nn.Sequential(*create_mlp(in_dim, -1, net_arch, activation_fn))
        width = net_arch[-1] if net_arch else in_dim
        self.value = nn.Linear(width, 1)
        self.advantage = nn.Linear(width, n_actions)

    def forward(self, x: th.Tensor) -> th.Tensor:
        h = self.trunk(x)
        advantage = self.advantage(h)
        return self.value(h) + advantage - advantage.mean(dim=1, keepdim=True)


class ScaledQNetwork(QNetwork):
    """SB3's ``QNetwork`` with an optional dueling head and a fixed output affine map."""

    def __init__(self, *args, dueling: bool = False, q_offset: float = 0.0,
                 q_scale: float = 1.0, position_index: int | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if position_index is not None and (isinstance(position_index, bool) or not isinstance(
                position_index, int) or position_index < 0):
            raise ValueError(f"position_index must be None or an integer >= 0, got "
                             f"{position_index!r}")
        self.position_index = position_index
        _check_scale(q_offset, q_scale)
        self.dueling = bool(dueling)
        if self.dueling:
            self.q_net = DuelingHead(self.features_dim, int(self.action_space.n),
                                     list(self.net_arch), self.activation_fn)
        self.register_buffer("q_offset", th.tensor(float(q_offset)))
        self.register_buffer("q_scale", th.tensor(float(q_scale)))

    def set_output_scale(self, q_offset: float, q_scale: float) -> None:
        """Set the fixed affine map (before training: it changes every Q-value)."""
        _check_scale(q_offset, q_scale)
        self.q_offset.fill_(float(q_offset))
        self.q_scale.fill_(float(q_scale))

    def forward(self, obs) -> th.Tensor:
        return self.q_offset + self.q_scale * super().forward(obs)

    def blocked_moves(self, obs: th.Tensor) -> th.Tensor:
        """(batch, n_actions) bool: the action's move (MODEL §9 order +x, −x, +y, −y, +z, −z;
        :class:`~multiuav.sim.lattice.ActionCodec`) would leave the area."""
        i = self.position_index
        pos = obs.flatten(1)[:, i:i + 3]
        tol = 1e-4  # lattice steps are >= 1/200 apart in [0, 1]
        per_move = th.stack([pos[:, 0] >= 1 - tol, pos[:, 0] <= tol, pos[:, 1] >= 1 - tol,
                             pos[:, 1] <= tol, pos[:, 2] >= 1 - tol, pos[:, 2] <= tol], dim=1)
        moves = ActionCodec(int(self.action_space.n) // N_MOVES).move(
            np.arange(int(self.action_space.n)))
        return per_move[:, th.as_tensor(moves)]

    def _predict(self, observation, deterministic: bool = True) -> th.Tensor:
        q_values = self(observation)
        if self.position_index is not None:
            q_values = q_values.masked_fill(self.blocked_moves(observation), -th.inf)
        return q_values.argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data.update(dueling=self.dueling, q_offset=float(self.q_offset),
                    q_scale=float(self.q_scale), position_index=self.position_index)
        return data


class QPolicy(DQNPolicy):
    """``DQNPolicy`` whose online and target networks are :class:`ScaledQNetwork`."""

    def __init__(self, *args, dueling: bool = False, q_offset: float = 0.0,
                 q_scale: float = 1.0, position_index: int | None = None, **kwargs) -> None:
        self._head_kwargs = {"dueling": bool(dueling), "q_offset": float(q_offset),
                             "q_scale": float(q_scale), "position_index": position_index}
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> ScaledQNetwork:
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return ScaledQNetwork(**net_args, **self._head_kwargs).to(self.device)

    def set_output_scale(self, q_offset: float, q_scale: float) -> None:
        """Set the output affine map of the online and the target network alike."""
        self._head_kwargs.update(q_offset=float(q_offset), q_scale=float(q_scale))
        self.q_net.set_output_scale(q_offset, q_scale)
        self.q_net_target.set_output_scale(q_offset, q_scale)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data.update(self._head_kwargs)
        return data
