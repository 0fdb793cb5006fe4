"""Training: Double DQN (:mod:`train.double_dqn`) and the PettingZoo → SB3 bridge
(:mod:`train.bridge`) for parameter-shared learning over all UAV slots.

>>> import multiuav
>>> from train import DoubleDQN, SlotReplayBuffer, make_vec_env
>>> venv = make_vec_env(lambda: multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind"),
...                     n_copies=2, seed=0)
>>> model = DoubleDQN("MlpPolicy", venv, replay_buffer_class=SlotReplayBuffer, seed=0)
"""

from __future__ import annotations

from train.bridge import (
    MultiAgentVecEnv,
    SlotPaddingWrapper,
    SlotReplayBuffer,
    copy_seed,
    make_vec_env,
)
from train.double_dqn import DoubleDQN

__all__ = [
    "DoubleDQN",
    "MultiAgentVecEnv",
    "SlotPaddingWrapper",
    "SlotReplayBuffer",
    "copy_seed",
    "make_vec_env",
]
