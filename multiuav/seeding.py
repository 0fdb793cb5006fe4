"""Named, independent random streams (never the global ``np.random`` state).

``named_rng(seed, "city")`` and ``named_rng(seed, "fading")`` are independent generators
derived from one integer seed through :class:`numpy.random.SeedSequence` with a spawn key
taken from a stable hash of the name, so adding a new stream never shifts an existing one.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np

__all__ = ["TRAINING_SEED_END", "TRAINING_SEED_MIN", "named_rng", "named_seed_sequence",
           "next_episode_seed"]

#: The seed split: every episode seed drawn for training (an env reset without a seed, a
#: vector env's rows, ``train.bridge.copy_seed``) is in [TRAINING_SEED_MIN, TRAINING_SEED_END);
#: evaluation seeds stay below TRAINING_SEED_MIN, so evaluation never replays training.
TRAINING_SEED_MIN = 2**32
TRAINING_SEED_END = 2**63


@functools.lru_cache(maxsize=256)
def _name_key(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little")


def named_seed_sequence(seed: int | np.random.SeedSequence, *names: str) -> np.random.SeedSequence:
    """The child SeedSequence of ``seed`` for the stream path ``names``."""
    if isinstance(seed, np.random.SeedSequence):
        base_entropy, base_key = seed.entropy, tuple(seed.spawn_key)
    else:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        base_entropy, base_key = int(seed), ()
    key = base_key + tuple(_name_key(n) for n in names)
    return np.random.SeedSequence(entropy=base_entropy, spawn_key=key)


def named_rng(seed: int | np.random.SeedSequence, *names: str) -> np.random.Generator:
    """An independent ``np.random.Generator`` for the stream path ``names`` of ``seed``."""
    return np.random.default_rng(named_seed_sequence(seed, *names))


def next_episode_seed(rng: np.random.Generator) -> int:
    """The seed of the next training episode drawn from ``rng`` (a ParallelEnv reset without a
    seed, a vector env row): uniform on [TRAINING_SEED_MIN, TRAINING_SEED_END − 1)."""
    return int(rng.integers(TRAINING_SEED_MIN, TRAINING_SEED_END - 1))
