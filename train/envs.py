"""The env of a :class:`~train.config.TrainConfig`: its keyword arguments, its ParallelEnv and
its training ``VecEnv`` (one factory for every trainer and evaluation of a config).

:func:`env_kwargs` are the arguments of ``multiuav.parallel_env`` and ``multiuav.vector_env``
(the config's scenario, band policy, threshold, observation features, shaping weights and
scenario overrides); :func:`make_env_fn` builds that ParallelEnv; :func:`make_train_vec_env`
the SB3 ``VecEnv`` of ``config.env_backend``: the SuperSuit bridge
(:func:`train.bridge.make_vec_env`, the reference) or :class:`train.vector.BatchedVecEnv`
(:func:`make_batched_vec_env`), seeded alike. This module imports without the ``train`` extra;
the two ``VecEnv`` makers need it.
"""

from __future__ import annotations

import json

import multiuav
from train.config import TrainConfig

__all__ = ["env_kwargs", "make_batched_vec_env", "make_env_fn", "make_train_vec_env"]


def env_kwargs(config: TrainConfig) -> dict:
    """Keyword arguments of the config's env (shaping weights and overrides applied), for
    ``multiuav.parallel_env`` and ``multiuav.vector_env``."""
    overrides = json.loads(json.dumps(config.scenario_overrides))  # deep copy
    reward = dict(overrides.pop("reward", {}))
    reward.setdefault("progress", config.progress_shaping)
    reward.setdefault("arrival", config.arrival_bonus)
    features = tuple(config.obs_features) if config.obs_features is not None else None
    return {"scenario": config.scenario, "n_uavs": config.n_uavs,
            "band_policy": config.band_policy, "threshold": config.threshold,
            "obs_features": features, "reward": reward, **overrides}


def make_env_fn(config: TrainConfig):
    """Factory of the config's ParallelEnv (shaping weight and overrides applied)."""
    kwargs = env_kwargs(config)

    def env_fn():
        return multiuav.parallel_env(**kwargs)

    return env_fn


def make_batched_vec_env(config: TrainConfig):
    """The batched ``VecEnv`` of a config (:class:`train.vector.BatchedVecEnv`): ``n_copies``
    episode rows of ``n_uavs`` slots, the env of :func:`make_env_fn`, seeded like
    :func:`train.bridge.make_vec_env` (row ``c`` starts with ``copy_seed(config.seed, c)``)."""
    from train.vector import BatchedVecEnv  # SB3 is the train extra: envs imports without it

    vector = multiuav.vector_env(num_envs=config.n_copies, **env_kwargs(config))
    return BatchedVecEnv(vector, seed=config.seed)


def make_train_vec_env(config: TrainConfig):
    """The training ``VecEnv`` of ``config.env_backend``: the SuperSuit bridge
    (:func:`train.bridge.make_vec_env`, the reference) or :func:`make_batched_vec_env`."""
    if config.env_backend == "batched":
        return make_batched_vec_env(config)
    from train.bridge import make_vec_env  # SB3, SuperSuit: the train extra (as above)

    return make_vec_env(make_env_fn(config), n_copies=config.n_copies, seed=config.seed)
