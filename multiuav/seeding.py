"""Named, independent random streams (never the global ``np.random`` state).

``named_rng(seed, "city")`` and ``named_rng(seed, "fading")`` are independent generators
derived from one integer seed through :class:`numpy.random.SeedSequence` with a spawn key
taken from a stable hash of the name, so adding a new stream never shifts an existing one.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np
from numpy.typing import NDArray

__all__ = ["TRAINING_SEED_END", "TRAINING_SEED_MIN", "named_pcg64_states", "named_rng",
           "named_seed_sequence", "next_episode_seed"]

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



# NumPy's SeedSequence hash (numpy/random/bit_generator.pyx) and PCG64 seeding constants.
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R, _MASK32 = 0xCA01F9DD, 0x4973F715, 0xFFFFFFFF
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_MASK128 = (1 << 128) - 1


def _constants(init: int, mult: int, n: int) -> tuple[NDArray, NDArray]:
    """The (before, after) hash constants of n successive hash calls, (n, 1) uint32 each."""
    before, h = [], init
    for _ in range(n):
        before.append(h)
        h = (h * mult) & _MASK32
    after = [(b * mult) & _MASK32 for b in before]
    return (np.array(before, dtype=np.uint32)[:, None], np.array(after, dtype=np.uint32)[:, None])


_HASH_A = _constants(_INIT_A, _MULT_A, 20)  # 4 pool fills, 12 mixes, 4 spawn-key mixes
_HASH_B = _constants(_INIT_B, _MULT_B, 8)  # generate_state's 8 words
_SHIFT = np.uint32(16)


def _hashmix(value: NDArray, before: NDArray, after: NDArray) -> NDArray:
    value = (value ^ before) * after
    return value ^ (value >> _SHIFT)


def _mix(x: NDArray, y: NDArray) -> NDArray:
    result = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
    return result ^ (result >> _SHIFT)


def named_pcg64_states(seeds, *names: str) -> list[list[dict]]:
    """``[[named_rng(s, name).bit_generator.state for s in seeds] for name in names]``, for
    all seeds and names at once (NumPy's SeedSequence hash vectorised): assign one to a reused
    ``PCG64``'s ``state`` to get that generator without building a SeedSequence (the batched
    env's resets, ~5× cheaper per generator). Seeds: integers in [0, 2**64). Equal to NumPy's
    (tested)."""
    seeds = [int(s) for s in seeds]
    if any(not 0 <= s < 2**64 for s in seeds):
        raise ValueError("seeds must be integers in [0, 2**64)")
    n = len(seeds)
    # entropy: seed low word, high word (0 below 2**32), zero-padded to the pool size of 4
    # (there is a spawn key), then the name's key
    entropy = np.zeros((4, n), dtype=np.uint32)
    entropy[0] = [s & _MASK32 for s in seeds]
    entropy[1] = [s >> 32 for s in seeds]
    (a_before, a_after), (b_before, b_after) = _HASH_A, _HASH_B
    pool = _hashmix(entropy, a_before[:4], a_after[:4])
    call = 4
    for src in range(4):  # every word mixed into the others (each with its own constants)
        dst = [d for d in range(4) if d != src]
        mixed = _hashmix(pool[src][None], a_before[call:call + 3], a_after[call:call + 3])
        pool[dst] = _mix(pool[dst], mixed)
        call += 3
    keys = np.array([[_name_key(name)] * 4 for name in names], dtype=np.uint32)[:, :, None]
    pools = _mix(pool[None], _hashmix(keys, a_before[16:], a_after[16:]))  # (names, 4, n)
    words = _hashmix(pools[:, [0, 1, 2, 3, 0, 1, 2, 3]], b_before, b_after).astype(np.uint64)
    w64 = (words[:, 0::2] | (words[:, 1::2] << np.uint64(32))).tolist()  # (names, 4, n)
    out = []
    for w0, w1, w2, w3 in w64:
        states = []
        for a, b, c, d in zip(w0, w1, w2, w3, strict=True):
            inc = ((((c << 64) | d) << 1) | 1) & _MASK128
            # pcg64 srandom: state = 0; step; state += initstate; step
            state = ((inc + ((a << 64) | b)) * _PCG_MULT + inc) & _MASK128
            states.append({"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
                           "has_uint32": 0, "uinteger": 0})
        out.append(states)
    return out
