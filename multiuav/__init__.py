"""multiuav: dual-band (sub-6 GHz / 28 GHz) cellular-connected UAVs, N of them, for RL research.

>>> import multiuav
>>> env = multiuav.parallel_env("tiny", n_uavs=2)   # PettingZoo ParallelEnv (multiuav_v1)
>>> aec = multiuav.env("tiny", n_uavs=2)            # the AEC form
>>> import gymnasium as gym
>>> single = gym.make("multiuav/SingleUAV-v1", scenario="tiny")
>>> batch = multiuav.vector_env("tiny", num_envs=8, n_uavs=2)  # 8 episodes in one batch

Layout: ``multiuav.physics`` (pure numpy radio model), ``multiuav.sim`` (the simulator core),
``multiuav.envs`` (PettingZoo / Gymnasium views), ``multiuav.scenarios`` (presets),
``multiuav.policies`` (scripted baselines), ``multiuav.maps`` (radio-map figures). The
subpackages load on first use (``multiuav.envs.MultiUAVParallelEnv`` works after ``import
multiuav``). The env's manual: ``help(multiuav.envs.MultiUAVParallelEnv)``; the model:
docs/MODEL.md.
"""

from __future__ import annotations

import importlib

import gymnasium

from multiuav.config import ConfigError, Scenario
from multiuav.scenarios import get_scenario, list_scenarios

__version__ = "0.1.0"
__all__ = ["ConfigError", "Scenario", "__version__", "env", "get_scenario", "list_scenarios",
           "parallel_env", "vector_env"]


def parallel_env(scenario="paper", n_uavs=1, band_policy="smart", threshold=None,
                 render_mode=None, **kwargs):
    """The PettingZoo ``ParallelEnv`` ``multiuav_v1``: a :class:`multiuav.envs.MultiUAVParallelEnv`.

    Its manual (spaces, reward, every info key, arguments) is that class's docstring:
    ``help(multiuav.envs.MultiUAVParallelEnv)``, or ``help(env)`` on the returned env.
    """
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


_SUBPACKAGES = ("envs", "maps", "physics", "policies", "sim")


def __getattr__(name: str):
    """Load a subpackage on first attribute access (``multiuav.envs`` after ``import multiuav``)."""
    if name in _SUBPACKAGES:
        return importlib.import_module(f"multiuav.{name}")
    raise AttributeError(f"module 'multiuav' has no attribute {name!r}")


if "multiuav/SingleUAV-v1" not in gymnasium.registry:
    gymnasium.register(id="multiuav/SingleUAV-v1", entry_point="multiuav.envs.single:SingleUAVEnv",
                       vector_entry_point="multiuav.envs.vector:SingleUAVVectorEnv")
