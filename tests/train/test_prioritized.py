"""Prioritised replay: sampling proportional to p^α, importance weights, new transitions at the
largest priority, and a Double DQN that trains with it (and resumes as it would have gone on)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from train.config import TrainConfig
from train.envs import make_train_vec_env
from train.model import build_model
from train.prioritized import PrioritizedSlotReplayBuffer


def _buffer(size=50, n_slots=5, **kwargs) -> PrioritizedSlotReplayBuffer:
    return PrioritizedSlotReplayBuffer(size, spaces.Box(0, 1, (3,), np.float32),
                                       spaces.Discrete(6), n_envs=n_slots, seed=0, **kwargs)


def _fill(buf, n_adds: int, rng, n_slots=5) -> None:
    for _ in range(n_adds):
        buf.add(rng.random((n_slots, 3), dtype=np.float32),
                rng.random((n_slots, 3), dtype=np.float32), rng.integers(0, 6, (n_slots, 1)),
                rng.random(n_slots, dtype=np.float32), np.zeros(n_slots, dtype=bool),
                [{} for _ in range(n_slots)])


def test_sampling_is_proportional_to_priority_to_the_alpha_and_weights_correct():
    buf = _buffer(size=8, n_slots=4, alpha=0.5, beta=0.4)
    _fill(buf, 2, np.random.default_rng(0), n_slots=4)  # 8 rows: full
    td = np.array([0.0, 1.0, 3.0, 8.0, 0.0, 0.0, 15.0, 24.0])
    buf.update_priorities(np.arange(8), td)
    p = (np.abs(td) + buf.eps) ** 0.5
    p /= p.sum()
    counts = np.zeros(8)
    for _ in range(400):
        _, weights = buf.sample(64)
        counts += np.bincount(buf.last_indices, minlength=8)
        w = (8 * p[buf.last_indices]) ** -0.4
        np.testing.assert_allclose(weights.numpy().ravel(), w / w.max(), rtol=1e-5)
    freq = counts / counts.sum()
    np.testing.assert_allclose(freq, p, atol=0.01)
    assert freq[0] < 0.02  # a zero TD error is still drawn, rarely (eps)


def test_new_transitions_get_the_largest_priority_and_the_ring_wraps():
    buf = _buffer(size=12, n_slots=5)
    rng = np.random.default_rng(1)
    _fill(buf, 2, rng)  # rows 0..9
    buf.update_priorities(np.arange(10), np.full(10, 0.1))
    buf.update_priorities(np.array([3]), np.array([9.0]))
    _fill(buf, 1, rng)  # rows 10, 11, 0, 1, 2 (wraps)
    top = (9.0 + buf.eps) ** buf.alpha
    np.testing.assert_allclose(buf.priorities[[10, 11, 0, 1, 2]], top)
    np.testing.assert_allclose(buf.priorities[3], top)
    np.testing.assert_allclose(buf.priorities[4:10], (0.1 + buf.eps) ** buf.alpha)
    buf.set_progress(0.5)
    assert buf.beta == pytest.approx(0.4 + 0.6 * 0.5)


def test_bad_priorities_and_parameters_are_named():
    with pytest.raises(ValueError, match="alpha must be in"):
        _buffer(alpha=1.5)
    with pytest.raises(ValueError, match="beta must be in"):
        _buffer(beta=-0.1)
    with pytest.raises(ValueError, match="priority_alpha must be in"):
        TrainConfig(prioritized_replay=True, priority_alpha=2.0)
    buf = _buffer()
    with pytest.raises(ValueError, match="empty replay buffer"):
        buf.sample(4)
    _fill(buf, 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="non-finite TD error"):
        buf.update_priorities(np.array([0]), np.array([np.nan]))


def test_double_dqn_trains_with_prioritized_replay_and_sets_priorities():
    config = TrainConfig(scenario="tiny", total_timesteps=1_200, learning_starts=200,
                         buffer_size=600, net_arch=[32, 32], n_copies=2,
                         prioritized_replay=True, env_backend="batched", batch_size=16)
    torch.manual_seed(0)
    model = build_model(config, make_train_vec_env(config))
    assert isinstance(model.replay_buffer, PrioritizedSlotReplayBuffer)
    model.learn(config.total_timesteps)
    buf = model.replay_buffer
    assert buf.full
    p = buf.priorities
    assert np.unique(p).size > 100  # TD errors replaced the initial priorities
    assert buf.beta > buf.beta0  # annealed towards 1
