"""Training: Double DQN (:mod:`train.double_dqn`) and the PettingZoo → SB3 bridge
(:mod:`train.bridge`) for parameter-shared learning over all UAV slots.

>>> import multiuav
>>> from train import DoubleDQN, SlotReplayBuffer, make_vec_env
>>> venv = make_vec_env(lambda: multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind"),
...                     n_copies=2, seed=0)
>>> model = DoubleDQN("MlpPolicy", venv, replay_buffer_class=SlotReplayBuffer, seed=0)
"""

from __future__ import annotations

import importlib

from multiuav.extras import require_extra

__all__ = [
    "DoubleDQN",
    "MultiAgentVecEnv",
    "SlotPaddingWrapper",
    "SlotReplayBuffer",
    "copy_seed",
    "make_vec_env",
]

_HOME = {"DoubleDQN": "train.double_dqn", **dict.fromkeys(
    ("MultiAgentVecEnv", "SlotPaddingWrapper", "SlotReplayBuffer", "copy_seed", "make_vec_env"),
    "train.bridge")}


def __getattr__(name: str):
    # Loaded on first use, so that ``python -m train`` and ``train.config`` work without the
    # ``train`` extra and can say which extra is missing (multiuav.extras).
    if name not in _HOME:
        raise AttributeError(f"module 'train' has no attribute {name!r}")
    require_extra("train", "train." + name)
    return getattr(importlib.import_module(_HOME[name]), name)
