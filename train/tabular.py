"""Tabular Double Q-learning over the one-UAV smart MDP (a diagnostic for the DDQN learners).

    python -m train.tabular --scenario tiny --threshold T3 --samples 2000000
    python -m train.tabular --scenario paper --threshold T3 --samples 20000000 --out runs/tab

The state is (band, lattice point), exactly the paper's smart state (MODEL §10), so there is
no function approximation: what this learner cannot learn in a budget, a network fed the same
experience will not either. Experience comes from :class:`train.dyna.flights.Flights` (B
independent one-UAV episodes, the env's physics; each step's reward is the env's reward of the
flown band, the paper's weights unless ``shaping`` / ``arrival`` are set). Double Q-learning
(van Hasselt, NeurIPS 2010): two tables, each step a coin picks the one to update, its own
argmax at the next state, evaluated by the other. Step size 1 / (1 + n(s, a))^``alpha_power``
(n = updates of that entry). Tables start at ``q_init`` (0 is optimistic: every reward is
≤ 0 with the paper's weights). Exploration: ε-greedy on the sum of the tables. Where two
flights update the same entry in one step, one of the updates is kept (numpy assignment). The
greedy policy (argmax of the sum) is evaluated in the env on the evaluation seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import multiuav
from multiuav.evaluation import evaluate_greedy_batched
from multiuav.fileio import cli_errors
from train.checkpoint import write_eval_csv
from train.dyna import plan_policy
from train.dyna.flights import Flights
from train.rundir import train_in_folder

__all__ = ["TabularDoubleQ"]


class TabularDoubleQ:
    """Two Q tables (2, P, 12) over (band, point, action) and their Double Q-learning update.

    Args:
        n_points: P, lattice points.  gamma: discount.  alpha_power: step size exponent.
        q_init: initial value of every entry.  seed: the coin stream.
    """

    def __init__(self, n_points: int, gamma: float = 1.0, alpha_power: float = 0.6,
                 q_init: float = 0.0, seed: int = 0) -> None:
        if not 0 < gamma <= 1 or not 0 < alpha_power <= 1:
            raise ValueError(f"need gamma in (0, 1] and alpha_power in (0, 1], got {gamma!r}, "
                             f"{alpha_power!r}")
        self.q = np.full((2, 2, n_points, 12), float(q_init))  # table, band, point, action
        self.n = np.zeros((2, 2, n_points, 12))
        self.gamma, self.alpha_power = gamma, alpha_power
        self.rng = np.random.default_rng(seed)

    def greedy(self, band, point) -> np.ndarray:
        """Greedy actions (argmax of the summed tables) at (band, point)."""
        return (self.q[0, band, point] + self.q[1, band, point]).argmax(axis=-1)

    def policy_table(self) -> np.ndarray:
        """(2, P) greedy action of every state."""
        return (self.q[0] + self.q[1]).argmax(axis=-1)

    def update(self, band, point, action, reward, next_band, next_point, done) -> None:
        """One Double Q-learning step for a batch of transitions (arrays of one length)."""
        k = self.rng.integers(2, size=len(reward))  # the table updated by each transition
        best = self.q[k, next_band, next_point].argmax(axis=-1)  # its own argmax at s'
        value = self.q[1 - k, next_band, next_point, best]  # ... evaluated by the other
        target = reward + self.gamma * np.where(done, 0.0, value)
        idx = (k, band, point, action)
        self.n[idx] += 1.0
        step = (1.0 + self.n[idx]) ** -self.alpha_power
        self.q[idx] += step * (target - self.q[idx])


def run_tabular(scenario: str, threshold: str, samples: int, n_flights: int = 1024,
                eps: float = 0.2, gamma: float = 1.0, alpha_power: float = 0.6,
                q_init: float = 0.0, seed: int = 0, eval_every: int = 1_000_000,
                eval_episodes: int = 50, eval_seed_base: int = 1_000_000,
                out: str | Path | None = None) -> list[dict]:
    """Train for ``samples`` flight steps; return the evaluation rows (and write ``eval.csv``
    into ``out`` when given: a run folder under the protocol of :mod:`train.rundir`, locked
    while it trains, ``tabular.json`` holding the arguments, ``manifest.json`` written last)."""
    params = {"scenario": scenario, "threshold": threshold, "samples": samples,
              "n_flights": n_flights, "eps": eps, "gamma": gamma, "alpha_power": alpha_power,
              "q_init": q_init, "seed": seed, "eval_every": eval_every,
              "eval_episodes": eval_episodes, "eval_seed_base": eval_seed_base}
    if out is None:
        return _run_tabular(None, **params)
    rows: list[dict] = []

    def body(run_dir: Path) -> Path:
        rows.extend(_run_tabular(run_dir, **params))
        return run_dir

    train_in_folder(Path(out).parent, Path(out).name, "tabular", "tabular.json",
                    json.dumps(params, indent=1), ("eval.csv",), False, body)
    return rows


def _run_tabular(out: Path | None, *, scenario, threshold, samples, n_flights, eps, gamma,
                 alpha_power, q_init, seed, eval_every, eval_episodes,
                 eval_seed_base) -> list[dict]:
    kwargs = {"scenario": scenario, "band_policy": "smart", "threshold": threshold}
    env = multiuav.parallel_env(**kwargs)
    flights = Flights(env.scenario, n_flights, seed=seed, radio_map=env.sim.radio_map)
    learner = TabularDoubleQ(flights.problem.lattice.n_points, gamma, alpha_power, q_init,
                             seed=seed + 1)
    rng = np.random.default_rng([seed, 2])
    w = env.scenario.reward
    seeds = range(eval_seed_base, eval_seed_base + eval_episodes)
    rows: list[dict] = []
    started, cpu_started = time.perf_counter(), time.process_time()
    done_steps, next_eval = 0, eval_every
    while done_steps < samples:
        greedy = learner.greedy(flights.band, flights.point)
        explore = rng.random(n_flights) < eps
        random = rng.integers(flights.problem.actions.n, size=n_flights)
        step = flights.step(np.where(explore, random, greedy))
        reward = -(w.time + w.rate * step["cost"] + w.switch * step["switched"])
        learner.update(step["band"], step["point"], step["action"], reward, step["next_band"],
                       step["next_point"], step["arrived"])
        done_steps += n_flights
        if done_steps >= next_eval or done_steps >= samples:
            next_eval += eval_every
            table = learner.policy_table()
            policy = plan_policy(env.scenario, np.zeros(table.shape), table,
                                 flights.problem.dest_point)
            result = evaluate_greedy_batched(policy, kwargs, seeds)
            rows.append({"timesteps": done_steps, **result.as_dict(),
                         "seen_fraction": float((learner.n.sum(axis=(0, 3)) > 0).mean()),
                         "wall_s": time.perf_counter() - started,
                         "cpu_s": time.process_time() - cpu_started})
            print(json.dumps(rows[-1]), flush=True)
            if out is not None:
                write_eval_csv(out / "eval.csv", rows)
    return rows


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.tabular",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="tiny")
    parser.add_argument("--threshold", default="T3")
    parser.add_argument("--samples", type=int, default=2_000_000)
    parser.add_argument("--flights", type=int, default=1024)
    parser.add_argument("--eps", type=float, default=0.2)
    parser.add_argument("--gamma", type=float, default=1.0)
    parser.add_argument("--alpha-power", type=float, default=0.6)
    parser.add_argument("--q-init", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=1_000_000)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed-base", type=int, default=1_000_000)
    parser.add_argument("--out", help="folder for eval.csv")
    args = parser.parse_args(argv)
    try:
        run_tabular(args.scenario, args.threshold, args.samples, args.flights, args.eps,
                    args.gamma, args.alpha_power, args.q_init, args.seed, args.eval_every,
                    args.eval_episodes, args.eval_seed_base, args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
