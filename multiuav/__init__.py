"""multiuav: dual-band (sub-6 GHz / 28 GHz) cellular-connected UAVs, N of them, for RL research.

>>> import multiuav
>>> env = multiuav.parallel_env("tiny", n_uavs=2)   # PettingZoo ParallelEnv (multiuav_v0)
>>> aec = multiuav.env("tiny", n_uavs=2)            # the AEC form
>>> import gymnasium as gym
>>> single = gym.make("multiuav/SingleUAV-v0", scenario="tiny")
>>> batch = multiuav.vector_env("tiny", num_envs=8, n_uavs=2)  # 8 episodes in one batch

Layout: ``multiuav.physics`` (pure numpy radio model), ``multiuav.sim`` (the simulator core),
``multiuav.envs`` (PettingZoo / Gymnasium views), ``multiuav.scenarios`` (presets).
"""

from __future__ import annotations

import gymnasium

from multiuav.config import ConfigError, Scenario
from multiuav.scenarios import get_scenario, list_scenarios

__version__ = "0.1.0"
__all__ = ["ConfigError", "Scenario", "__version__", "env", "get_scenario", "list_scenarios",
           "parallel_env", "vector_env"]


def parallel_env(scenario="paper", n_uavs=1, band_policy="smart", threshold=None,
                 render_mode=None, **kwargs):
    """The PettingZoo ``ParallelEnv`` ``multiuav_v0`` (manual: ``multiuav.envs.parallel``)."""
    from multiuav.envs.parallel import MultiUAVParallelEnv

    return MultiUAVParallelEnv(scenario, n_uavs=n_uavs, band_policy=band_policy,
                               threshold=threshold, render_mode=render_mode, **kwargs)


def vector_env(scenario="paper", num_envs=1, n_uavs=1, band_policy="smart", threshold=None,
               **kwargs):
    """B = ``num_envs`` independent episodes of N UAVs in one batch (manual:
    ``multiuav.envs.vector``); row b of ``reset(seed=s)`` replays ``parallel_env(...)
    .reset(seed=s + b)``."""
    from multiuav.envs.vector import MultiUAVVectorEnv

    return MultiUAVVectorEnv(scenario, num_envs=num_envs, n_uavs=n_uavs,
                             band_policy=band_policy, threshold=threshold, **kwargs)


def env(scenario="paper", n_uavs=1, band_policy="smart", threshold=None, render_mode=None,
        **kwargs):
    """The AEC form of :func:`parallel_env` (PettingZoo's ``parallel_to_aec``, order-enforced)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, n_uavs, band_policy, threshold, render_mode,
                                        **kwargs))


if "multiuav/SingleUAV-v0" not in gymnasium.registry:
    gymnasium.register(id="multiuav/SingleUAV-v0", entry_point="multiuav.envs.single:SingleUAVEnv",
                       vector_entry_point="multiuav.envs.vector:SingleUAVVectorEnv")
