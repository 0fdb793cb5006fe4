"""Training throughput: env slot-steps/s and gradient updates/s of parameter-shared DDQN.

    python benchmarks/bench_train.py [--steps 30000] [--repeats 3]

N = 1 (`paper`, 4 env copies = 4 slots) and N = 8 (`paper-multi`, 1 copy = 8 slots), the
default TrainConfig hyperparameters (one gradient step per 4 vector steps). Medians over repeats.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # train/ lives beside the package

from train.config import TrainConfig
from train.run import _build_model, make_env_fn


def _measure(config: TrainConfig, steps: int) -> tuple[float, float]:
    import torch

    from train.bridge import make_vec_env

    torch.set_num_threads(config.torch_threads)
    venv = make_vec_env(make_env_fn(config), n_copies=config.n_copies, seed=config.seed)
    model = _build_model(config, venv)
    model.learn(config.learning_starts + 1_000)  # warm up past learning_starts
    start_steps, start_updates = model.num_timesteps, model._n_updates
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    return ((model.num_timesteps - start_steps) / seconds,
            (model._n_updates - start_updates) / seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cases = {
        "N=1 (paper, 4 copies)": TrainConfig(scenario="paper", n_uavs=1, n_copies=4),
        "N=8 (paper-multi, 1 copy)": TrainConfig(scenario="paper-multi", n_uavs=8, n_copies=1),
    }
    print(f"{args.steps} slot-steps per run, median of {args.repeats}")
    for label, config in cases.items():
        runs = [_measure(config, args.steps) for _ in range(args.repeats)]
        steps = statistics.median(r[0] for r in runs)
        updates = statistics.median(r[1] for r in runs)
        print(f"  {label:28s} {steps:8,.0f} slot-steps/s  {updates:6,.0f} gradient updates/s")


if __name__ == "__main__":
    main()
