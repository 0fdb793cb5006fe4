"""Random-action stepping speed of the ``paper`` city (agent-steps per second).

    python benchmarks/bench_env.py [--n 1 4 16 64] [--seconds 3] [--repeats 3]

Measures the PettingZoo ParallelEnv (actions as a dict, observations / rewards / infos out)
and, for reference, the simulator core alone. Median over repeats; auto-resets included.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import multiuav
from multiuav.sim import Simulator


def _env_rate(n_uavs: int, seconds: float, policy: str) -> float:
    env = multiuav.parallel_env("paper-multi" if n_uavs > 1 else "paper", n_uavs=n_uavs,
                                band_policy=policy)
    n_act = env.action_space("uav_0").n
    rng = np.random.default_rng(0)
    table = rng.integers(0, n_act, size=(4096, n_uavs)).tolist()
    env.reset(seed=0)
    agent_steps, i, episode = 0, 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(50):
            if not env.agents:
                episode += 1
                env.reset(seed=episode)
            row = table[i % 4096]
            actions = {a: row[int(a[4:])] for a in env.agents}
            env.step(actions)
            agent_steps += len(actions)
            i += 1
    return agent_steps / (time.perf_counter() - start)


def _core_rate(n_uavs: int, seconds: float, policy: str) -> float:
    scenario = multiuav.get_scenario("paper-multi" if n_uavs > 1 else "paper")
    sim = Simulator(scenario, n_uavs, policy)
    rng = np.random.default_rng(0)
    moves = rng.integers(0, 6, size=(4096, n_uavs))
    switch = rng.random((4096, n_uavs)) < 0.2
    state = sim.reset(0)
    agent_steps, i = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(50):
            if not state.flying.any():
                state = sim.reset(i)
            agent_steps += int(state.flying.sum())
            sim.step(state, moves[i % 4096], switch[i % 4096])
            i += 1
    return agent_steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--policy", default="smart")
    args = parser.parse_args()
    multiuav.parallel_env("paper").reset(seed=0)  # build / load the radio maps first
    multiuav.parallel_env("paper-multi").reset(seed=0)
    print(f"policy={args.policy}, {args.seconds:g} s per run, median of {args.repeats}")
    print(f"{'N':>4} {'env agent-steps/s':>18} {'env steps/s':>12} {'core agent-steps/s':>19}")
    for n in args.n:
        env = statistics.median(_env_rate(n, args.seconds, args.policy)
                                for _ in range(args.repeats))
        core = statistics.median(_core_rate(n, args.seconds, args.policy)
                                 for _ in range(args.repeats))
        print(f"{n:>4} {env:>18,.0f} {env / n:>12,.0f} {core:>19,.0f}")


if __name__ == "__main__":
    main()
