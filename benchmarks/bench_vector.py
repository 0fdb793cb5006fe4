"""Batched env vs today's ParallelEnv path: random-action agent-steps/s, reset cost, memory.

    python benchmarks/bench_vector.py [--n 1 16] [--slots 4096] [--repeats 3] [--profile]

For each N: the ParallelEnv stepped one episode at a time (``bench_env.py``'s loop, the path
the SuperSuit bridge steps) and ``multiuav.vector_env`` with B = slots // N rows, random
actions, auto-resets included (each run covers two full episode lengths, so every row resets
at least once). Also: the batched step alone, the reset cost per episode (starts + fading
pre-draw + start links), traced memory per 1 000 episodes in flight, and with ``--profile`` a
cProfile summary of the batched run (where the time goes). Medians over repeats.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import time
import tracemalloc

import numpy as np
from bench_env import _env_rate  # benchmarks/ is the script's directory

import multiuav


def _scenario(n: int) -> str:
    return "paper-multi" if n > 1 else "paper"


def _batched(n: int, rows: int, steps: int, policy: str) -> tuple[float, float, float]:
    """(agent-steps/s with resets, agent-steps/s of the step alone, reset µs per episode)."""
    env = multiuav.vector_env(_scenario(n), num_envs=rows, n_uavs=n, band_policy=policy)
    env.reset(seed=1)  # allocates the batch state (first touch of the fading buffers)
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset_us = (time.perf_counter() - t0) / rows * 1e6
    rng = np.random.default_rng(0)
    table = rng.integers(0, env.action_codec.n, size=(64, rows, n))
    agent_steps, step_only, step_s = 0, 0, 0.0
    start = time.perf_counter()
    for i in range(steps):
        t = time.perf_counter()
        _, _, _, _, infos = env.step(table[i % 64])
        dt = time.perf_counter() - t
        active = int(infos["active"].sum())
        agent_steps += active
        if not infos["_final_obs"].any():  # steps without an auto-reset
            step_only += active
            step_s += dt
    total = time.perf_counter() - start
    return agent_steps / total, step_only / max(step_s, 1e-9), reset_us


def _memory_per_1000(n: int, policy: str) -> float:
    """Traced MiB of 1 000 episodes of N UAVs in flight (state, fading, one step's outputs)."""
    env = multiuav.vector_env(_scenario(n), num_envs=10, n_uavs=n, band_policy=policy)
    env.reset(seed=0)  # radio map and per-point tables are shared, not per episode
    tracemalloc.start()
    env = multiuav.vector_env(_scenario(n), num_envs=1000, n_uavs=n, band_policy=policy)
    env.reset(seed=0)
    env.step(np.zeros((1000, n), dtype=np.int64))
    current, _peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return current / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--slots", type=int, default=4096, help="B x N")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=3.0, help="per ParallelEnv run")
    parser.add_argument("--policy", default="smart")
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    for n in args.n:
        multiuav.parallel_env(_scenario(n)).reset(seed=0)  # build / load the radio map first
    k = multiuav.get_scenario("paper").episode.max_moves
    steps = 2 * (k + 1)
    print(f"policy={args.policy}, B x N = {args.slots}, {steps} batched steps per run, "
          f"median of {args.repeats}")
    print(f"{'N':>3} {'B':>5} {'ParallelEnv':>12} {'batched':>10} {'speed-up':>8} "
          f"{'step alone':>11} {'reset/episode':>13} {'MiB/1000 ep':>11}")
    for n in args.n:
        rows = max(args.slots // n, 1)
        old = statistics.median(_env_rate(n, args.seconds, args.policy)
                                for _ in range(args.repeats))
        runs = [_batched(n, rows, steps, args.policy) for _ in range(args.repeats)]
        new, alone, reset_us = (statistics.median(r[i] for r in runs) for i in range(3))
        mem = _memory_per_1000(n, args.policy)
        print(f"{n:>3} {rows:>5} {old:>12,.0f} {new:>10,.0f} {new / old:>7.1f}x "
              f"{alone:>11,.0f} {reset_us:>10,.0f} us {mem:>11,.1f}")
    print("(agent-steps/s; 'step alone' = batched steps without an auto-reset)")
    if args.profile:
        for n in args.n:
            rows = max(args.slots // n, 1)
            profiler = cProfile.Profile()
            profiler.enable()
            _batched(n, rows, steps, args.policy)
            profiler.disable()
            out = io.StringIO()
            pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(12)
            print(f"\n--- cProfile, N = {n}, B = {rows} (tottime) ---")
            print("\n".join(line for line in out.getvalue().splitlines()[4:] if line.strip()))


if __name__ == "__main__":
    main()
