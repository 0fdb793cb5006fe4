"""Tabular Double Q-learning (a diagnostic learner), the learning-curve helpers and the DDQN
model's schedules."""

from __future__ import annotations

import numpy as np
import pytest

from train.tabular import TabularDoubleQ, run_tabular


def test_tabular_double_q_update():
    q = TabularDoubleQ(n_points=3, gamma=1.0, alpha_power=1.0, q_init=0.0, seed=0)
    q.q[:, 0, 1, :] = -2.0
    q.q[:, 0, 1, 4] = -1.0  # best action at the next state
    band, point, action = np.array([0]), np.array([0]), np.array([3])
    q.update(band, point, action, np.array([-0.5]), np.array([0]), np.array([1]),
             np.array([False]))
    updated = q.q[:, 0, 0, 3]
    # step 1 / (1 + 1) towards -0.5 + (-1.0) in exactly one of the two tables
    assert sorted(updated.tolist()) == [-0.75, 0.0]
    q.update(band, point, action, np.array([-0.5]), np.array([0]), np.array([1]),
             np.array([True]))
    assert q.n[:, 0, 0, 3].sum() == 2
    assert q.policy_table().shape == (2, 3)


def test_run_tabular_reports_rows(tmp_path):
    rows = run_tabular("tiny", "T3", samples=2048, n_flights=1024, eval_every=1024,
                       eval_episodes=2, out=tmp_path)
    assert len(rows) == 2 and (tmp_path / "eval.csv").is_file()
    assert 0 <= rows[-1]["arrival_rate"] <= 1


def test_arrival_holds_and_optimum_line(tmp_path):
    from train.plot import arrival_holds, plot_learning_curves

    assert arrival_holds({"arrival_rate": [0.2, 1.0, 1.0, 0.995]})
    assert not arrival_holds({"arrival_rate": [0.2, 1.0, 0.9, 1.0]})
    assert arrival_holds({"arrival_rate": [0.2, 0.5]})  # never reached: vacuous
    data = {"timesteps": [1, 2], "arrival_rate": [0.5, 1], "failure_pct": [20, 10],
            "wall_s": [3, 6]}
    fig = plot_learning_curves({"r": data}, optimum=4.0)
    assert len(fig.axes) == 3
    labels = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert any("exact optimum" in s for s in labels)


def test_train_config_learning_rate_schedule_and_soft_target():
    from train.bridge import make_vec_env
    from train.config import TrainConfig
    from train.envs import make_env_fn
    from train.model import build_model

    config = TrainConfig(scenario="tiny", learning_rate=1e-3, learning_rate_final=1e-5,
                         target_tau=0.01, target_update_interval=16)
    venv = make_vec_env(make_env_fn(config), n_copies=1, seed=0)
    model = build_model(config, venv)
    assert model.tau == 0.01
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.0) == pytest.approx(1e-5)
    venv.close()
    for bad, match in (({"target_tau": 0.0}, "target_tau"),
                       ({"learning_rate_final": -1.0}, "learning_rate_final")):
        with pytest.raises(ValueError, match=match):
            TrainConfig(**bad)
