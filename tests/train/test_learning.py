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


@pytest.mark.slow
def test_tiny_smart_learns_to_arrive(tmp_path):
    config = TrainConfig.from_file("tiny_smart")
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
