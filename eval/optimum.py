"""Fly the exact one-UAV optimum (MODEL §14) in the env and summarise it.

    python -m eval.optimum --scenario paper --policy smart --threshold T3 --episodes 200 --json

solves the scenario (:func:`multiuav.optimum.solve`, cached on disk), flies the solution in
``multiuav.parallel_env(..., band_policy=<policy>)`` on the evaluation seeds 2 000 000 + i
(common random numbers with every other method) and prints one JSON object (``--json``) or a
table. Keys: ``failure_pct`` (failure steps / steps, pooled over episodes), ``switches`` (mean
per episode), ``arrival`` (fraction of episodes that arrive), ``mission_steps`` (mean moves of
the arrived episodes), ``return`` (mean episode return), each with ``<key>_ci`` (95 % bootstrap
interval over episodes), ``planned_value`` (the solution's value averaged over the episodes'
starts) and, for the ``reward`` objective, ``expected_return`` = −``planned_value`` (the
planner's prediction of ``return``), ``episodes``, the settings and ``solve`` (cost build and
planner seconds, cache hits, sweeps, quadrature nodes, longest planned path, ``horizon`` = K when
the smart plan had to be capped at K moves).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

import numpy as np

import multiuav
from eval.metrics import bootstrap_ci
from multiuav.evaluation import rollout
from multiuav.fileio import cli_errors
from multiuav.optimum import OBJECTIVES, OPTIMUM_FEATURES, OPTIMUM_POLICIES, OptimumPolicy, solve
from multiuav.optimum.costs import DEFAULT_NODES
from multiuav.sim.band_rules import SMART, check_plannable

__all__ = ["evaluate_optimum", "main", "method_name", "parse_overrides", "summarise_optimum"]

EVAL_SEED_BASE = 2_000_000
_KEYS = {"failure_pct": "failure_pct", "switches": "switches", "arrival": "arrival_rate",
         "mission_steps": "mission_steps",
         "return": lambda r: float(r["paper_return"].mean())}


def method_name(policy: str, objective: str = "reward") -> str:
    """The ``method`` / ``policy`` column of an optimum's records."""
    return f"{policy} optimum" + ("" if objective == "reward" else f" ({objective})")


def evaluate_optimum(scenario: str = "paper", policy: str = SMART, threshold: str | None = None,
                     objective: str = "reward", seeds: Sequence[int] = range(EVAL_SEED_BASE,
                                                                              EVAL_SEED_BASE + 200),
                     overrides: dict | None = None, nodes: int = DEFAULT_NODES,
                     cache_dir=None, trace: bool = False, progress: bool = False):
    """Solve and fly the optimum; return ``(episode records, step records, info)``; ``info``
    has ``solve`` (the solution's info, with ``seconds``), ``planned_value`` and, for the
    ``reward`` objective, ``expected_return``."""
    check_plannable(policy)
    env = multiuav.parallel_env(scenario, band_policy=policy, threshold=threshold,
                                obs_features=OPTIMUM_FEATURES[policy], cache_dir=cache_dir,
                                **(overrides or {}))
    started = time.perf_counter()
    optimum = solve(env.scenario, policy, objective, nodes=nodes, cache_dir=cache_dir,
                    progress=progress)
    solve_info = {**optimum.info, "seconds": time.perf_counter() - started}
    seeds = list(seeds)
    starts = []
    for seed in seeds:  # the start each episode draws (the env's own reset)
        state = env.sim.reset(seed)
        starts.append(int(state.point[0]))
    problem = env.sim.problem  # the start's model state: the initial band, nothing pending
    value = optimum.value[int(problem.rule.model_state(problem.initial_band, False))]
    iterable = seeds
    if progress:
        from tqdm.auto import tqdm

        iterable = tqdm(seeds, desc=f"{policy} optimum", unit="episode", file=sys.stderr)
    episodes, steps = rollout(OptimumPolicy(optimum), lambda: env, iterable,
                              policy_name=method_name(policy, objective), trace=trace)
    planned = float(np.mean(value[starts]))
    info = {"solve": solve_info, "planned_value": planned}
    if objective == "reward":
        info["expected_return"] = -planned
    return episodes, steps, info


def summarise_optimum(episodes, n_boot: int = 1000, metrics: dict | None = None) -> dict:
    """The metrics of the module docstring (or ``metrics``: key → metric of
    :func:`eval.metrics.bootstrap_ci`) with 95 % bootstrap intervals over the records."""
    out = {}
    for key, metric in (metrics or _KEYS).items():
        est = bootstrap_ci(episodes, metric, n_boot=n_boot)
        out[key] = est.value
        out[f"{key}_ci"] = [est.low, est.high]
    out["episodes"] = len(episodes)
    return out


def parse_overrides(parser: argparse.ArgumentParser, text: str) -> dict:
    """The ``--overrides`` JSON object (nested scenario overrides); a parser error if not."""
    try:
        overrides = json.loads(text)
    except json.JSONDecodeError as exc:
        parser.error(f"--overrides is not JSON: {exc}")
    if not isinstance(overrides, dict):
        parser.error("--overrides must be a JSON object")
    return overrides


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.optimum",
        description="Solve the exact one-UAV optimum of a band policy (MODEL §14) and fly it "
                    "on the evaluation seeds (2 000 000 + i).",
        epilog="smart: the agent switches when it asks (state position, band); blind: switch "
               "after a failure (state position, band, pending); optimal: the failure-aware "
               "oracle picks the band, the planner the moves. Objective 'reward' is the "
               "paper's (time + rate cost + switches), 'failures' the expected number of "
               "failure steps (+1e-3 per move and per switch). Solutions are cached "
               "($MULTIUAV_CACHE_DIR, default ~/.cache/multiuav).")
    parser.add_argument("--scenario", default="paper", help="scenario preset (default paper)")
    parser.add_argument("--policy", choices=OPTIMUM_POLICIES, default=SMART,
                        help="band policy whose optimum is solved (default smart; see below)")
    parser.add_argument("--threshold", default=None,
                        help="threshold set, e.g. T1 / T2 / T3 (default: the scenario's)")
    parser.add_argument("--objective", choices=OBJECTIVES, default="reward",
                        help="what the optimum minimises (default reward; see below)")
    parser.add_argument("--episodes", type=int, default=200, help="evaluation episodes")
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE,
                        help="first evaluation seed (default 2000000)")
    parser.add_argument("--overrides", default="{}",
                        help='nested scenario overrides as JSON, e.g. \'{"channel": '
                             '{"fading": false}}\'')
    parser.add_argument("--nodes", type=int, default=DEFAULT_NODES,
                        help=f"quadrature nodes per integral (default {DEFAULT_NODES})")
    parser.add_argument("--cache-dir", default=None, help="cache folder for maps and optima")
    parser.add_argument("--n-boot", type=int, default=1000, help="bootstrap resamples")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    overrides = parse_overrides(parser, args.overrides)
    seeds = range(args.seed_base, args.seed_base + args.episodes)
    episodes, _, info = evaluate_optimum(args.scenario, args.policy, args.threshold,
                                         args.objective, seeds, overrides, args.nodes,
                                         args.cache_dir, progress=not args.no_progress)
    summary = {"scenario": args.scenario, "policy": args.policy,
               "threshold": episodes[0].threshold, "objective": args.objective,
               "seed_base": args.seed_base, **summarise_optimum(episodes, args.n_boot), **info}
    if args.json:
        print(json.dumps(summary, default=float))
        return 0
    rows = [("failure % (steps)", "failure_pct", 2), ("switches / episode", "switches", 2),
            ("arrival", "arrival", 3), ("mission steps", "mission_steps", 1),
            ("return", "return", 3)]
    print(f"{method_name(args.policy, args.objective)} on {args.scenario} "
          f"{summary['threshold']}, {summary['episodes']} episodes from seed {args.seed_base}")
    for label, key, digits in rows:
        low, high = summary[f"{key}_ci"]
        print(f"  {label:<20} {summary[key]:.{digits}f}  [{low:.{digits}f}, {high:.{digits}f}]")
    if "expected_return" in summary:
        print(f"  {'expected return':<20} {summary['expected_return']:.3f} (planner)")
    else:
        print(f"  {'planned value':<20} {summary['planned_value']:.3f} (expected failure steps "
              f"+ 0.001 per move and switch)")
    s = summary["solve"]
    print(f"  solve {s['seconds']:.1f} s (costs {s.get('costs_seconds', 0.0):.1f} s, "
          f"planner {s['plan_seconds']:.1f} s, cached: {s['plan_cached']}); "
          f"longest planned path {s.get('max_planned_moves')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
