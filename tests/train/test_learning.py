"""A short run on the tiny preset learns to arrive (the whole pipeline: env, bridge, DDQN).

About a minute on one core: the tiny_smart config (240 k slot-steps).
"""

from __future__ import annotations

import csv

import pytest

from multiuav.evaluation import evaluate_greedy
from train.config import TrainConfig
from train.envs import make_env_fn
from train.policy import RandomPolicy, TrainedPolicy
from train.run import train


@pytest.mark.slow(minutes=2)
def test_tiny_smart_learns_to_arrive(tmp_path):
    # The shipped config cut to 100 k slot-steps (its exploration and learning-rate schedules
    # scale with the budget); its greedy policy arrives from 60 k on.
    config = TrainConfig.from_file("tiny_smart").replace(total_timesteps=100_000,
                                                         eval_every=20_000)
    run_dir = train(config, runs_dir=tmp_path, progress=False)
    env_fn = make_env_fn(config)
    seeds = range(config.eval_seed_base, config.eval_seed_base + config.n_eval_episodes)
    learned = evaluate_greedy(TrainedPolicy.load(run_dir, checkpoint="best"), env_fn, seeds)
    random = evaluate_greedy(RandomPolicy(12, seed=0), env_fn, seeds)
    print(f"tiny_smart: greedy arrival {learned.arrival_rate:.2f} "
          f"(random {random.arrival_rate:.2f}), failures {learned.failure_pct:.1f} % "
          f"(random {random.failure_pct:.1f} %)")
    assert learned.arrival_rate >= 0.9
    assert random.arrival_rate < 0.2
    assert learned.failure_pct < random.failure_pct
    rows = list(csv.DictReader((run_dir / "eval.csv").open()))
    assert max(float(r["arrival_rate"]) for r in rows) == pytest.approx(learned.arrival_rate)


@pytest.mark.slow(minutes=3)
def test_model_free_fix_keeps_arriving_past_the_collapse(tmp_path):
    """The shipped settings' greedy policy collapses after 10-15 k updates (docs/training.md
    "Why the paper's Double DQN collapses"); with advantage learning and the shorter target
    period the same task holds arrival from its first full evaluation on, here for 20 k updates
    (the same recipe without advantage learning collapses after 14.5 k)."""
    config = TrainConfig.from_file("mf_tiny_smart").replace(
        total_timesteps=80_000, n_eval_episodes=20)
    run_dir = train(config, runs_dir=tmp_path, progress=False)
    rows = list(csv.DictReader((run_dir / "eval.csv").open()))
    arrival = [float(r["arrival_rate"]) for r in rows]
    print("mf_tiny_smart arrival per evaluation:", arrival)
    assert len(arrival) == 8
    first = next(i for i, a in enumerate(arrival) if a >= 0.99)
    assert first <= 3  # reached within 40 k slot-steps
    assert min(arrival[first:]) >= 0.99
    assert float(rows[-1]["failure_pct"]) < 25.0  # the shipped settings: ~20 % while arriving
