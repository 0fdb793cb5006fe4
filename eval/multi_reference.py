"""The single-UAV exact optimum of each UAV of the multi-UAV study's evaluation episodes.

    python -m eval.multi_reference --n-uavs 1 --episodes 50 --policy smart optimal --json

draws the starts and destinations of the evaluation episodes exactly as the study
(:mod:`eval.multi`) does — ``multiuav.parallel_env(<scenario>, n_uavs=N, band_policy=<policy>,
threshold=<T>)`` reset with the seeds 2 000 000 + i — and gives each UAV's exact single-UAV
optimum from its start to its destination, alone in the city
(:func:`multiuav.optimum.single_uav_reference`, MODEL §14): the interference and time sharing
of the other UAVs are ignored by definition, so the UAVs of any N are draws of the same
distribution; the default, N = 1, is the study's N = 1 cell (one UAV per episode).

Per policy: ``failure_pct`` (Σ expected failures / Σ expected steps over the UAVs, pooled as
``failure_pct`` elsewhere), ``mission_steps`` (expected moves of the arriving episodes),
``arrival`` (mean probability of arriving within K), ``switches`` and ``return`` (means per
UAV), each with ``<key>_ci``, a 95 % bootstrap interval over UAVs
(:func:`eval.metrics.bootstrap_ci`); ``uavs`` (how many), ``solve`` (plans, planner seconds,
plans capped at K, step-cost seconds) and, in ``--out`` files, the per-UAV rows. The step costs
are cached on disk like the optimum's; the plans (one per distinct destination, ≈ 5–9 s each
on ``paper-multi``) are not.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

import multiuav
from eval.optimum import parse_overrides, summarise_optimum
from eval.tasks import EVAL_SEED_BASE
from multiuav.fileio import atomic_write_text, cli_errors
from multiuav.metrics import failure_pct
from multiuav.optimum import OBJECTIVES
from multiuav.optimum.costs import DEFAULT_NODES
from multiuav.optimum.reference import REFERENCE_POLICIES, single_uav_reference
from multiuav.sim.band_rules import SMART

__all__ = ["draw_episodes", "main", "reference_summary"]


def _mission(r: dict[str, np.ndarray]) -> float:
    total = r["arrival"].sum()
    return float(r["arrived_steps"].sum() / total) if total > 0 else float("nan")


#: summary key -> metric of the per-UAV records (each UAV's exact expectations)
_METRICS = {
    "failure_pct": lambda r: failure_pct(r["failures"], r["steps"]),
    "mission_steps": _mission,
    "arrival": lambda r: float(r["arrival"].mean()),
    "switches": lambda r: float(r["switches"].mean()),
    "return": lambda r: float(r["expected_return"].mean()),
}


def draw_episodes(scenario: str = "paper-multi", n_uavs: int = 1, seeds: Sequence[int] = range(
        EVAL_SEED_BASE, EVAL_SEED_BASE + 50), band_policy: str = SMART,
        threshold: str | None = "T3", overrides: dict | None = None, cache_dir=None):
    """The UAVs of the evaluation episodes: ``(scenario, rows)``, one row per (seed, UAV) with
    ``episode_seed``, ``agent``, ``start_m`` and ``destination_m`` ((x, y, h) in metres), as
    the env's ``reset(seed=s)`` draws them (the draws do not depend on the band policy)."""
    env = multiuav.parallel_env(scenario, n_uavs=n_uavs, band_policy=band_policy,
                                threshold=threshold, cache_dir=cache_dir, **(overrides or {}))
    rows = []
    for seed in seeds:
        env.reset(seed=int(seed))
        starts, dests = (env.sim.to_metres(a) for a in (env.state.pos, env.state.dest))
        rows += [{"episode_seed": int(seed), "agent": agent, "start_m": starts[u].tolist(),
                  "destination_m": dests[u].tolist()}
                 for u, agent in enumerate(env.possible_agents)]
    return env.scenario, rows


def reference_summary(reference, n_boot: int = 1000) -> dict:
    """The metrics of the module docstring, each with ``<key>_ci`` (bootstrap over UAVs)."""
    out = summarise_optimum(reference.records(), n_boot, _METRICS)
    out["uavs"] = out.pop("episodes")
    return out


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.multi_reference",
        description="The exact single-UAV optimum of each UAV of the multi-UAV study's "
                    "evaluation episodes (each UAV alone in the city: the other UAVs' "
                    "interference and time sharing are ignored).",
        epilog="smart: the agent switches (deterministic path); optimal: the failure-aware "
               "oracle picks the band, the plan the moves (evaluated exactly over the "
               "oracle's random band). % failures pooled over UAVs, 95 %% bootstrap CIs over "
               "UAVs. Step costs cached in $MULTIUAV_CACHE_DIR (default ~/.cache/multiuav); "
               "plans are not cached.")
    parser.add_argument("--scenario", default="paper-multi",
                        help="scenario preset (default paper-multi)")
    parser.add_argument("--threshold", default="T3", help="threshold set (default T3)")
    parser.add_argument("--n-uavs", type=int, default=1,
                        help="UAVs per episode whose starts and destinations are taken "
                             "(default 1: the study's N = 1 cell)")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes")
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE,
                        help="first evaluation seed (default 2000000)")
    parser.add_argument("--policy", nargs="+", choices=REFERENCE_POLICIES,
                        default=list(REFERENCE_POLICIES), help="band policies (default all)")
    parser.add_argument("--objective", choices=OBJECTIVES, default="reward",
                        help="what the optimum minimises (default reward, the paper's)")
    parser.add_argument("--overrides", default="{}",
                        help="nested scenario overrides as JSON")
    parser.add_argument("--nodes", type=int, default=DEFAULT_NODES,
                        help=f"quadrature nodes per integral (default {DEFAULT_NODES})")
    parser.add_argument("--cache-dir", default=None, help="cache folder for maps and costs")
    parser.add_argument("--n-boot", type=int, default=1000, help="bootstrap resamples")
    parser.add_argument("--out", default=None,
                        help="write the result (summary and per-UAV rows) as JSON here")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if args.n_uavs < 1:
        parser.error("--n-uavs must be >= 1")
    overrides = parse_overrides(parser, args.overrides)
    seeds = range(args.seed_base, args.seed_base + args.episodes)
    result = {"scenario": args.scenario, "threshold": args.threshold, "n_uavs": args.n_uavs,
              "episodes": args.episodes, "seed_base": args.seed_base,
              "objective": args.objective, "policies": {}}
    per_uav = []
    for policy in dict.fromkeys(args.policy):
        scenario, rows = draw_episodes(args.scenario, args.n_uavs, seeds, policy,
                                       args.threshold, overrides, args.cache_dir)
        ref = single_uav_reference(scenario, [r["start_m"] for r in rows],
                                   [r["destination_m"] for r in rows], policy, args.objective,
                                   nodes=args.nodes, cache_dir=args.cache_dir,
                                   progress=not args.no_progress)
        result["threshold"] = scenario.threshold
        result["policies"][policy] = {**reference_summary(ref, args.n_boot),
                                      "solve": {k: v for k, v in ref.info.items()
                                                if k not in ("policy", "objective",
                                                             "threshold")}}
        per_uav += [{"policy": policy, **row, **rec}
                    for row, rec in zip(rows, ref.records(), strict=True)]
    if args.out:
        atomic_write_text(args.out, json.dumps({**result, "per_uav": per_uav}, indent=1,
                                               default=float) + "\n")
    if args.json:
        print(json.dumps(result, default=float))
        return 0
    print(f"single-UAV exact optimum ({args.objective}) of each UAV, {args.scenario} "
          f"{result['threshold']}, N = {args.n_uavs}, {args.episodes} episodes from seed "
          f"{args.seed_base} (each UAV alone; 95 % bootstrap CIs over UAVs)")
    for policy, s in result["policies"].items():
        low, high = s["failure_pct_ci"]
        mlow, mhigh = s["mission_steps_ci"]
        print(f"  {policy:<8} % failures {s['failure_pct']:.1f} [{low:.1f}, {high:.1f}], "
              f"mission steps {s['mission_steps']:.1f} [{mlow:.1f}, {mhigh:.1f}], "
              f"arrival {s['arrival']:.3f}, switches {s['switches']:.1f}  "
              f"({s['uavs']} UAVs, {s['solve']['plans']} plans, "
              f"{s['solve']['plan_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
