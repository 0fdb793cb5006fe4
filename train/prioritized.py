"""Prioritised experience replay (Schaul et al., ICLR 2016, proportional variant) for the
parameter-shared Double DQN.

:class:`PrioritizedSlotReplayBuffer` is :class:`train.vector.FlatSlotReplayBuffer` (padding
rows kept out, n-step returns per slot) that samples transition i with probability
P(i) = p_i^α / Σ_k p_k^α and returns the importance weights w_i = (size · P(i))^−β / max_k w_k
(β rises linearly from ``beta`` to 1 over the run, as in the paper). A new transition gets the
largest priority seen so far; after each gradient step :class:`train.double_dqn.DoubleDQN`
sets the sampled transitions' priorities to |δ| + ``eps`` (δ their TD error) and weighs their
losses by w.

Sampling draws from the buffer's own :class:`numpy.random.Generator` (seeded with the run's
seed; saved with the buffer, so a resumed run draws what the uninterrupted one would). It
inverts the cumulative sum of p^α with ``searchsorted``: O(size) per batch, ~0.1 ms for the
paper's 100 000 transitions, so no sum tree is needed.
"""

from __future__ import annotations

import numpy as np

from train.vector import FlatSlotReplayBuffer

__all__ = ["PrioritizedSlotReplayBuffer"]


class PrioritizedSlotReplayBuffer(FlatSlotReplayBuffer):
    """Proportional prioritised replay over flat slot transitions (module docstring)."""

    def __init__(self, *args, alpha: float = 0.6, beta: float = 0.4, eps: float = 1e-3,
                 seed: int | None = None, **kwargs):
        """``args`` / ``kwargs``: those of :class:`~train.bridge.SlotReplayBuffer`; ``alpha``,
        ``beta`` (at the start), ``eps`` (added to every |δ|), ``seed`` (the sampler's)."""
        if not 0 <= alpha <= 1:
            raise ValueError(f"prioritised replay alpha must be in [0, 1], got {alpha!r}")
        if not 0 <= beta <= 1:
            raise ValueError(f"prioritised replay beta must be in [0, 1], got {beta!r}")
        if not eps > 0:
            raise ValueError(f"prioritised replay eps must be > 0, got {eps!r}")
        super().__init__(*args, **kwargs)
        self.alpha, self.beta0, self.eps = float(alpha), float(beta), float(eps)
        self.beta = self.beta0
        self.priorities = np.zeros(self.buffer_size, dtype=np.float64)  # p^α of each row
        self.max_priority = 1.0
        self.rng = np.random.default_rng(seed)
        self.last_indices: np.ndarray | None = None

    def set_progress(self, progress: float) -> None:
        """β for the share ``progress`` ∈ [0, 1] of the run done: β0 + (1 − β0) · progress."""
        self.beta = self.beta0 + (1.0 - self.beta0) * min(max(float(progress), 0.0), 1.0)

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        pos, full = self.pos, self.full
        super().add(obs, next_obs, action, reward, done, infos)
        written = (self.pos - pos) % self.buffer_size
        if written == 0 and ((self.full and not full) or len(infos) >= self.buffer_size):
            written = self.buffer_size
        if written:
            at = (pos + np.arange(written)) % self.buffer_size
            self.priorities[at] = self.max_priority ** self.alpha

    def sample(self, batch_size: int, env=None):
        size = self.buffer_size if self.full else self.pos
        if size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        cumulative = np.cumsum(self.priorities[:size])
        total = cumulative[-1]
        # stratified: one draw in each of batch_size equal slices of the total mass
        u = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        indices = np.minimum(np.searchsorted(cumulative, u, side="right"), size - 1)
        p = self.priorities[indices] / total
        weights = (size * p) ** -self.beta
        weights /= weights.max()
        self.last_indices = indices
        samples = self._get_samples(indices, env=env)
        return samples, self.to_torch(weights.astype(np.float32).reshape(-1, 1))

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Priorities |δ| + eps for the rows ``indices`` (the last sample's)."""
        priority = np.abs(np.asarray(td_errors, dtype=np.float64).reshape(-1)) + self.eps
        if not np.all(np.isfinite(priority)):
            raise ValueError("prioritised replay got a non-finite TD error")
        self.max_priority = max(self.max_priority, float(priority.max()))
        self.priorities[np.asarray(indices)] = priority ** self.alpha
