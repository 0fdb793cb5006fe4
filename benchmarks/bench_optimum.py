"""Exact-optimum solve times (MODEL §14) and the quadrature check.

    python benchmarks/bench_optimum.py [--scenario paper] [--threshold T3] [--repeats 3]
        [--check-nodes] [--episodes 200]

Prints, median over ``--repeats``: the expected-step-cost build (cold: computed and written to
an empty cache; warm: loaded from it), each planner (smart, blind, optimal; the ``reward``
objective) on the built costs, and a whole cold and warm :func:`multiuav.optimum.solve`.
``--check-nodes`` also solves smart with twice the quadrature nodes and flies both solutions
on the same evaluation episodes (2 000 000 + i): the % failures must move by < 0.3 points
(the costs' own max change is printed too).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

import multiuav
from multiuav.metrics import failure_pct
from multiuav.optimum import get_step_costs, solve
from multiuav.optimum.costs import DEFAULT_NODES
from multiuav.optimum.solve import _plan, clear_memory_cache
from multiuav.sim.band_rules import PAPER_POLICIES, SMART
from multiuav.sim.core import Simulator


def _median(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--threshold", default="T3")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--check-nodes", action="store_true")
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    scenario = multiuav.get_scenario(args.scenario, {"threshold": args.threshold})
    sim = Simulator(scenario, 1, SMART)
    dest = int(sim.fixed_dest @ sim.lattice.strides)
    print(f"scenario {args.scenario} {args.threshold}: {sim.lattice.next_point.shape[0]:,} lattice "
          f"points x {sim.radio_map.n_cells} cells, {DEFAULT_NODES} quadrature nodes; "
          f"median of {args.repeats}")
    with tempfile.TemporaryDirectory() as cache:
        cold = _median(lambda: get_step_costs(scenario, cache_dir=tempfile.mkdtemp(dir=cache)),
                       args.repeats)
        costs, _ = get_step_costs(scenario, cache_dir=cache)
        warm = _median(lambda: get_step_costs(scenario, cache_dir=cache), args.repeats)
        print(f"  step costs: cold build {cold:.1f} s, warm load {warm:.2f} s")
        for policy in PAPER_POLICIES:
            seconds = _median(lambda p=policy: _plan(p, "reward", scenario, costs,
                                                     sim.lattice.next_point, dest), args.repeats)
            print(f"  planner {policy:<8} {seconds:.1f} s")
        for policy in PAPER_POLICIES:
            def whole(p=policy, d=None):
                clear_memory_cache()
                return solve(scenario, p, cache_dir=d or tempfile.mkdtemp(dir=cache))

            cold_solve = _median(whole, 1)
            whole(policy, cache)
            warm_solve = _median(lambda p=policy: whole(p, cache), args.repeats)
            print(f"  solve {policy:<8} cold (costs + planner) {cold_solve:.1f} s, "
                  f"warm (cached solution) {warm_solve:.2f} s")
        if args.check_nodes:
            _check_nodes(args, cache)


def _check_nodes(args, cache) -> None:
    from eval.metrics import bootstrap_diff
    from eval.optimum import evaluate_optimum

    seeds = range(2_000_000, 2_000_000 + args.episodes)
    runs, costs = {}, {}
    for nodes in (DEFAULT_NODES, 2 * DEFAULT_NODES):
        clear_memory_cache()
        runs[nodes], _, _ = evaluate_optimum(args.scenario, SMART, args.threshold,
                                             seeds=seeds, nodes=nodes, cache_dir=cache)
        scenario = multiuav.get_scenario(args.scenario, {"threshold": args.threshold})
        costs[nodes] = get_step_costs(scenario, nodes, cache_dir=cache)[0]
    a, b = runs[DEFAULT_NODES], runs[2 * DEFAULT_NODES]

    def pct(records) -> float:
        return failure_pct(sum(r.failures for r in records), sum(r.steps for r in records))

    change = bootstrap_diff(b, a, "failure_pct", n_boot=500)
    worst = max(float(np.abs(getattr(costs[DEFAULT_NODES], k)
                             - getattr(costs[2 * DEFAULT_NODES], k)).max())
                for k in ("p_fail", "c_rate", "oracle_keep", "oracle_rate_cost"))
    verdict = "ok" if abs(change.value) < 0.3 else "TOO LARGE"
    print(f"  quadrature check ({args.episodes} episodes): smart optimum % failures "
          f"{DEFAULT_NODES} nodes {pct(a):.2f}%, {2 * DEFAULT_NODES} nodes {pct(b):.2f}%"
          f"; change {change} points ({verdict}); max cost change {worst:.2e}")


if __name__ == "__main__":
    main()
