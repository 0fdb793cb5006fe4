"""Train with a loop of your own on the Gymnasium view: tabular Q-learning, no RL library.

The single-UAV env ``multiuav/SingleUAV-v1`` with the ``smart`` policy has 12 actions (6 moves ×
keep / switch band) and observes the normalised position and band. On the ``tiny`` scenario the
lattice is small enough for a table: the observation is mapped back to lattice indices, and
ε-greedy Q-learning updates Q(s, a) toward r + γ max Q(s', ·) (no bootstrap past termination).
It prints the mean return and arrival rate of the greedy policy before and after training.

    python examples/own_training_loop.py --episodes 2000
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import multiuav  # noqa: F401  (registers multiuav/SingleUAV-v1)


def state_of(obs: np.ndarray, span: np.ndarray) -> tuple[int, ...]:
    """Observation (x, y, h normalised to [0, 1], band) -> (ix, iy, ih, band) indices."""
    return (*np.rint(obs[:3] * span).astype(int).tolist(), round(float(obs[3])))


def evaluate(env, q, span, seeds) -> tuple[float, float]:
    returns, arrived = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, done, info = 0.0, False, {}
        while not done:
            action = int(np.argmax(q[state_of(obs, span)]))
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
        arrived.append(info["arrived"])
    return float(np.mean(returns)), float(np.mean(arrived))


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=2000, help="training episodes")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--alpha", type=float, default=0.5, help="learning rate")
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--epsilon", type=float, default=0.2)
    parser.add_argument("--arrival", type=float, default=20.0, help="weight of F5 (arrival)")
    parser.add_argument("--progress", type=float, default=3.0, help="weight of F4 (shaping)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    # The paper's reward plus the arrival bonus and progress shaping the shipped training
    # configs use (README, "Training"): with the paper's reward alone, stopping short of the
    # destination in a good-rate cell is cheaper per step than arriving.
    env = gym.make("multiuav/SingleUAV-v1", scenario="tiny", band_policy="smart",
                   reward={"arrival": args.arrival, "progress": args.progress})
    span = np.array(env.unwrapped.scenario.area.shape) - 1
    q = np.zeros((*(span + 1), 2, env.action_space.n))
    rng = np.random.default_rng(args.seed)
    eval_seeds = range(2_000_000, 2_000_000 + args.eval_episodes)  # disjoint from training
    before = evaluate(env, q, span, eval_seeds)
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed * 1_000_003 + episode)
        s, done = state_of(obs, span), False
        while not done:
            a = int(rng.integers(env.action_space.n)) if rng.random() < args.epsilon \
                else int(np.argmax(q[s]))
            obs, reward, terminated, truncated, _ = env.step(a)
            s2 = state_of(obs, span)
            target = reward + (0.0 if terminated else args.gamma * q[s2].max())
            q[s][a] += args.alpha * (target - q[s][a])
            s, done = s2, terminated or truncated
    after = evaluate(env, q, span, eval_seeds)
    print(f"greedy policy on {args.eval_episodes} evaluation episodes: return "
          f"{before[0]:.1f} -> {after[0]:.1f}, arrival {before[1]:.0%} -> {after[1]:.0%} "
          f"after {args.episodes} training episodes")
    return {"before": before, "after": after}


if __name__ == "__main__":
    main()
