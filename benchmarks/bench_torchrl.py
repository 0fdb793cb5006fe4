"""TorchRL frames/s: the batched env (multiuav.integrations.torchrl) against TorchRL's
PettingZooWrapper over the ParallelEnv, random actions, resets included.

    python benchmarks/bench_torchrl.py [--n 4] [--batch 1 16 256] [--frames 20000] [--repeats 3]

A frame is one step of one episode (N UAVs), TorchRL's count (``frames_per_batch`` of a
collector, BenchMARL's ``collected_frames``); agent-steps are frames × N. The wrapper steps one
episode per call; BenchMARL runs B of them in a SerialEnv, whose frames/s is the wrapper's
(plus its own overhead), so the wrapper alone is the reference. Each run is ``rollout``
over at least ``--frames`` frames and two episode lengths (every row resets). Medians over
repeats; compare within one run (noisy machines).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torchrl.envs import PettingZooWrapper

import multiuav
from multiuav.integrations.torchrl import MultiUAVTorchEnv


def _scenario(n: int) -> str:
    return "paper-multi" if n > 1 else "paper"


def _rate(env, frames: int) -> float:
    """Frames/s of ``env.rollout`` (random actions, no break on done)."""
    b = max(int(torch.Size(env.batch_size).numel()), 1)
    steps = max(frames // b, 1)
    env.rollout(3, break_when_any_done=False)  # warm up
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps * b / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[4])
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16, 256])
    parser.add_argument("--frames", type=int, default=20_000)
    parser.add_argument("--wrapper-frames", type=int, default=1_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"random actions, median of {args.repeats}; frames/s (a frame = one step of one "
          "episode of N UAVs)")
    print(f"{'N':>3} {'env':>22} {'B':>5} {'frames/s':>11} {'agent-steps/s':>14} "
          f"{'vs wrapper':>10}")
    for n in args.n:
        k = multiuav.get_scenario(_scenario(n)).episode.max_moves
        pz = multiuav.parallel_env(_scenario(n), n_uavs=n)
        wrapper = PettingZooWrapper(pz, use_mask=True, categorical_actions=True, seed=0,
                                    done_on_any=False)
        base = statistics.median(_rate(wrapper, args.wrapper_frames)
                                 for _ in range(args.repeats))
        print(f"{n:>3} {'PettingZooWrapper':>22} {1:>5} {base:>11,.0f} {base * n:>14,.0f} "
              f"{1.0:>9.1f}x")
        for b in args.batch:
            env = MultiUAVTorchEnv(_scenario(n), num_envs=b, n_uavs=n, seed=0)
            frames = max(args.frames, 2 * (k + 1) * b)
            rate = statistics.median(_rate(env, frames) for _ in range(args.repeats))
            print(f"{n:>3} {'MultiUAVTorchEnv':>22} {b:>5} {rate:>11,.0f} {rate * n:>14,.0f} "
                  f"{rate / base:>9.1f}x")


if __name__ == "__main__":
    main()
