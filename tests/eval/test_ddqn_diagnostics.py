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
    # SB3 keeps the interval in slot-steps (10) and copies every 10 // 2 = 5 calls
    model._n_calls, model.n_envs, model.target_update_interval = 7, 2, 10
    model.replay_buffer = type("B", (), {"full": False, "pos": 0, "buffer_size": 10})()
    row = diag.snapshot(model, np.random.default_rng(0))
    assert row["greedy_arrival"] == 1.0
    assert row["wrong_near"] == 0.0 and row["wrong_start"] == 0.0
    assert row["q_error_near"] == pytest.approx(0.0, abs=1e-4)
    assert row["target_gap"] == pytest.approx(0.0, abs=1e-4)
    assert row["target_age"] == 4.0  # (7 % 5) env calls of 2 envs
    assert row["q_bias_start"] == pytest.approx(0.0, abs=1e-4)
    near = np.sort(diag.q_star[diag.near], axis=1)
    assert row["gap_star_near"] == pytest.approx((near[:, -1] - near[:, -2]).mean())
    assert row["gap_star_near"] > 0


def test_a_short_run_logs_every_snapshot():
    config = TrainConfig.from_file("tiny_smart").replace(n_eval_episodes=2, learning_starts=500)
    rows = run(config, total=3000, every=1000, progress=False)
    assert [int(r["timesteps"]) // 1000 for r in rows] == [1, 2]
    for r in rows:
        assert 0.0 <= r["greedy_arrival"] <= 1.0
        assert r["n_other"] > 0.0 and np.isfinite(r["td_abs_other"])


def test_compare_draws_several_runs_and_names_a_bad_folder(tmp_path):
    from eval.ddqn_diagnostics import main

    for name, arrival in (("a", 1.0), ("b", 0.5)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "diagnostics.csv").write_text(
            "timesteps,greedy_arrival,q_error_near,q_error_start,gap_star_near\n"
            f"10000,{arrival},2.0,30.0,0.3\n20000,{arrival},1.0,20.0,0.3\n")
    out = tmp_path / "out"
    assert main(["--compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]) == 0
    assert (out / "comparison.png").stat().st_size > 0
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "diagnostics.csv").write_text("x,y\n1,2\n")
    assert main(["--compare", str(tmp_path / "c"), "--out", str(out)]) == 2
    assert main(["--compare", str(tmp_path / "missing"), "--out", str(out)]) == 2
