"""Shared pieces of the integration tests: scripted shortest-path actions from observations."""

from __future__ import annotations

import numpy as np

from multiuav.policies.scripted import ShortestPathPolicy


def shortest_path(env) -> ShortestPathPolicy:
    """The scripted policy for an env with ``scenario`` and ``obs_codec``."""
    return ShortestPathPolicy(env.scenario, env.obs_codec.features)


def act(policy: ShortestPathPolicy, obs: np.ndarray) -> np.ndarray:
    """Actions of ``obs`` (…, D), shaped as ``obs`` without its last axis."""
    flat = np.asarray(obs).reshape(-1, obs.shape[-1])
    actions, _ = policy.predict(flat)
    return np.asarray(actions, dtype=np.int64).reshape(obs.shape[:-1])
