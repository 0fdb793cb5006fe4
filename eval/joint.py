"""The N-UAV yardsticks of the multi-UAV study's episodes (MODEL §15), exact and flown.

    python -m eval.joint --n-uavs 4 --episodes 3 --coupling network_band full_buffer

draws the starts and destinations of the evaluation episodes exactly as the study does
(:func:`eval.multi_reference.draw_episodes`: ``multiuav.parallel_env(<scenario>, n_uavs=N)``
reset with the seeds 2 000 000 + i) and, per coupling and episode, builds

* ``alone``: each UAV's one-UAV exact optimum, alone in the city (a lower bound on every
  policy's expected cost of each UAV under ``full_buffer``, none under ``network_band``);
* ``selfish``: every UAV on its ``alone`` plan, all together
  (:func:`multiuav.optimum.selfish_plan`);
* ``coordinated``: the joint plan on the team cost (:func:`multiuav.optimum.coordinated_plan`);

reports their expected team cost and % radio failures (exact for ``smart``; mean field for
``optimal``, MODEL §15) and flies ``selfish`` and ``coordinated`` in the env through
:func:`multiuav.evaluation.rollout` (:class:`multiuav.optimum.JointPlanPolicy`), each episode
on ``--flights`` fading draws (:class:`multiuav.optimum.FixedEpisodes`, seeds 3 000 000 + j),
with 95 % bootstrap CIs over the flights. Plans are cached on disk
(``$MULTIUAV_CACHE_DIR``); ``--json`` prints one JSON object, ``--out`` writes it with the
per-episode rows.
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
from eval.multi_reference import draw_episodes
from eval.optimum import parse_overrides
from eval.tasks import EVAL_SEED_BASE
from multiuav.config import NetworkConfig
from multiuav.evaluation import rollout
from multiuav.fileio import atomic_write_text, cli_errors
from multiuav.optimum import (
    JOINT_FEATURES,
    OBJECTIVES,
    FixedEpisodes,
    JointModel,
    JointPlanPolicy,
    coordinated_plan,
    selfish_plan,
)
from multiuav.optimum.joint import JOINT_POLICIES

__all__ = ["FLIGHT_SEED_BASE", "joint_report", "main"]

COUPLINGS = NetworkConfig.COUPLINGS
#: First fading seed of the flights of each planned episode.
FLIGHT_SEED_BASE = 3_000_000


def _failure_pct(c: dict) -> float:
    return float(100.0 * c["failures"].sum() / c["steps"].sum())


def _fly(plan, flights: int, cache_dir) -> list:
    env = multiuav.parallel_env(plan.scenario, n_uavs=plan.n_uavs, band_policy=plan.band_policy,
                                obs_features=JOINT_FEATURES, cache_dir=cache_dir)
    records, _ = rollout(JointPlanPolicy(plan), lambda: FixedEpisodes.of(env, plan),
                         range(FLIGHT_SEED_BASE, FLIGHT_SEED_BASE + flights), "joint plan")
    return records


def joint_report(scenario: str = "paper-multi", n_uavs: int = 4, seeds: Sequence[int] = (
        EVAL_SEED_BASE,), couplings: Sequence[str] = COUPLINGS, band_policy: str = "smart",
        objective: str = "reward", threshold: str | None = "T3", flights: int = 20,
        overrides: dict | None = None, cache_dir=None, use_disk: bool = True,
        progress: bool = False, n_boot: int = 1000, **method) -> dict:
    """The report of the module docstring as a dict: per coupling, ``methods`` (alone,
    selfish, coordinated: ``team_cost`` mean per episode, ``failure_pct`` expected; flown:
    ``flown_failure_pct`` with ``_ci``, ``flown_switches``), ``episodes`` (per episode and
    method: team cost, expected failures, seconds, the search's stop and rounds)."""
    out = {"scenario": scenario, "n_uavs": n_uavs, "seeds": list(map(int, seeds)),
           "band_policy": band_policy, "objective": objective, "flights": flights,
           "couplings": {}}
    for coupling in couplings:
        extra = {**(overrides or {}), "network": {**(overrides or {}).get("network", {}),
                                                 "coupling": coupling}}
        sc, rows = draw_episodes(scenario, n_uavs, seeds, band_policy, threshold, extra,
                                 cache_dir)
        out["threshold"] = sc.threshold
        model = JointModel(sc, objective, cache_dir=cache_dir, use_disk=use_disk)
        per = {"alone": [], "selfish": [], "coordinated": []}
        flown = {"selfish": [], "coordinated": []}
        episodes = []
        for seed in seeds:
            mine = [r for r in rows if r["episode_seed"] == int(seed)]
            starts = [r["start_m"] for r in mine]
            dests = [r["destination_m"] for r in mine]
            started = time.perf_counter()
            selfish = selfish_plan(sc, starts, dests, band_policy, objective, model=model,
                                   cache_dir=cache_dir, use_disk=use_disk)
            t_selfish = time.perf_counter() - started
            started = time.perf_counter()
            coord = coordinated_plan(sc, starts, dests, band_policy, objective, model=model,
                                     cache_dir=cache_dir, use_disk=use_disk, progress=progress,
                                     **method)
            t_coord = time.perf_counter() - started
            per["alone"].append(selfish.info["alone"])
            per["selfish"].append(selfish.expected)
            per["coordinated"].append(coord.expected)
            episodes.append({"episode_seed": int(seed), "selfish_seconds": t_selfish,
                             "coordinated_seconds": t_coord,
                             "alone_team_cost": float(selfish.info["alone"]["cost"].sum()),
                             "selfish_team_cost": selfish.team_cost,
                             "coordinated_team_cost": coord.team_cost,
                             "stopped": coord.info.get("stopped"),
                             "rounds": coord.info.get("rounds"),
                             "cached": coord.info.get("cached")})
            if flights:
                flown["selfish"] += _fly(selfish, flights, cache_dir)
                flown["coordinated"] += _fly(coord, flights, cache_dir)
        methods = {}
        for name, expected in per.items():
            cat = {k: np.concatenate([e[k] for e in expected]) for k in ("failures", "steps",
                                                                         "cost", "switches")}
            row = {"team_cost": float(cat["cost"].sum() / len(seeds)),
                   "failure_pct": _failure_pct(cat),
                   "switches": float(cat["switches"].mean())}
            if flown.get(name):
                est = bootstrap_ci(flown[name], "failure_pct", n_boot=n_boot)
                row.update(flown_failure_pct=est.value, flown_failure_pct_ci=[est.low,
                                                                              est.high],
                           flown_switches=float(np.mean([r.switches for r in flown[name]])))
            methods[name] = row
        out["couplings"][coupling] = {"methods": methods, "episodes": episodes}
    return out


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.joint", description=__doc__.split("\n")[0],
        epilog="alone: each UAV's one-UAV optimum alone; selfish: every UAV on it, together; "
               "coordinated: the joint plan on the team cost (MODEL §15). Expected numbers "
               "are exact for smart, mean field for optimal; flown numbers come with 95 %% "
               "bootstrap CIs over the flights.")
    parser.add_argument("--scenario", default="paper-multi")
    parser.add_argument("--threshold", default="T3")
    parser.add_argument("--n-uavs", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE)
    parser.add_argument("--coupling", nargs="+", choices=COUPLINGS, default=list(COUPLINGS))
    parser.add_argument("--policy", choices=JOINT_POLICIES, default="smart")
    parser.add_argument("--objective", choices=OBJECTIVES, default="reward")
    parser.add_argument("--flights", type=int, default=20,
                        help="fading draws each planned episode is flown on (0: none)")
    parser.add_argument("--rounds", type=int, default=10, help="round cap of the search")
    parser.add_argument("--radius", type=int, default=2, help="corridor radius (moves)")
    parser.add_argument("--slack", type=int, default=4, help="corridor time slack (steps)")
    parser.add_argument("--overrides", default="{}", help="nested scenario overrides (JSON)")
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--no-disk", action="store_true", help="no plan cache")
    parser.add_argument("--n-boot", type=int, default=1000)
    parser.add_argument("--out", default=None, help="write the JSON result here")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.n_uavs < 1 or args.flights < 0:
        parser.error("--episodes and --n-uavs must be >= 1, --flights >= 0")
    seeds = range(args.seed_base, args.seed_base + args.episodes)
    result = joint_report(args.scenario, args.n_uavs, seeds, args.coupling, args.policy,
                          args.objective, args.threshold, args.flights,
                          parse_overrides(parser, args.overrides), args.cache_dir,
                          not args.no_disk, not args.no_progress, args.n_boot,
                          n_rounds=args.rounds, radius=args.radius, slack=args.slack)
    if args.out:
        atomic_write_text(args.out, json.dumps(result, indent=1, default=float) + "\n")
    if args.json:
        print(json.dumps(result, default=float))
        return 0
    print(f"N-UAV yardsticks ({args.policy}, objective {args.objective}), {args.scenario} "
          f"{result['threshold']}, N = {args.n_uavs}, {args.episodes} episodes from seed "
          f"{args.seed_base}, {args.flights} flights each")
    for coupling, rep in result["couplings"].items():
        print(f"  {coupling}:")
        for name, row in rep["methods"].items():
            flown = ""
            if "flown_failure_pct" in row:
                lo, hi = row["flown_failure_pct_ci"]
                flown = f", flown {row['flown_failure_pct']:.1f} [{lo:.1f}, {hi:.1f}]"
            print(f"    {name:<12} team cost {row['team_cost']:9.3f}, % failures "
                  f"{row['failure_pct']:5.1f}{flown}")
        secs = [e["coordinated_seconds"] for e in rep["episodes"]]
        print(f"    coordinated: {np.median(secs):.1f} s median per episode, stopped "
              f"{[e['stopped'] for e in rep['episodes']]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
