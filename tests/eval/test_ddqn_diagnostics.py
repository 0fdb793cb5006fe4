"""eval.ddqn_diagnostics: the exact Q* it measures the network against, and its snapshots."""

from __future__ import annotations

import numpy as np
import pytest

from eval.ddqn_diagnostics import Diagnostics, run
from train.config import TrainConfig


@pytest.fixture(scope="module")
def diag():
    return Diagnostics(TrainConfig.from_file("tiny_smart"))


def test_q_star_is_the_exact_optimum(diag):
    from multiuav.optimum import solve

    optimum = solve(diag.env.scenario, "smart")
    n = diag.lattice.n_points
    best = diag.q_star.max(axis=1)
    act = np.asarray(optimum.action).reshape(-1)  # (band, point) rows, like q_star's
    chosen = diag.q_star[np.arange(2 * n), act]
    off_dest = diag.point != diag.dest
    # the optimum's action is a best action of Q* everywhere (shaping moves no action gap)
    np.testing.assert_allclose(chosen[off_dest], best[off_dest], atol=1e-9)


class _Net:
    """A stand-in network whose Q-values are Q* (so its greedy policy is the optimum's)."""

    def __init__(self, diag, noise=0.0):
        self.diag, self.noise = diag, noise

    def __call__(self, obs):
        import torch as th

        return th.as_tensor(self.diag.q_star + self.noise, dtype=th.float32)

    def _predict(self, obs, deterministic=True):
        import torch as th

        return th.as_tensor(self.diag.q_star.argmax(axis=1))


def test_a_network_at_q_star_arrives_from_every_start_and_is_never_wrong(diag):
    model = type("M", (), {})()
    model.q_net, model.q_net_target = _Net(diag), _Net(diag)
    model._n_calls, model.n_envs, model.target_update_interval = 7, 2, 5
    model.replay_buffer = type("B", (), {"full": False, "pos": 0, "buffer_size": 10})()
    row = diag.snapshot(model, np.random.default_rng(0))
    assert row["greedy_arrival"] == 1.0
    assert row["wrong_near"] == 0.0 and row["wrong_start"] == 0.0
    assert row["q_error_near"] == pytest.approx(0.0, abs=1e-4)
    assert row["target_gap"] == pytest.approx(0.0, abs=1e-4)
    assert row["target_age"] == 4.0  # (7 % 5) env calls of 2 envs


def test_a_short_run_logs_every_snapshot():
    config = TrainConfig.from_file("tiny_smart").replace(n_eval_episodes=2, learning_starts=500)
    rows = run(config, total=3000, every=1000, progress=False)
    assert [int(r["timesteps"]) // 1000 for r in rows] == [1, 2]
    for r in rows:
        assert 0.0 <= r["greedy_arrival"] <= 1.0
        assert r["n_other"] > 0.0 and np.isfinite(r["td_abs_other"])
