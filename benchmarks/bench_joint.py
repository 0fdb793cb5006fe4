"""Solve times of the N-UAV yardsticks (MODEL §15) on the multi-UAV study's episodes.

    python benchmarks/bench_joint.py [--n 2 4 8 16] [--seeds 2] [--coupling network_band
        full_buffer] [--objective reward] [--policy smart] [--scenario paper-multi]

Per N, the episodes 2 000 000 + i of ``paper-multi`` (or ``--scenario``; T3; starts and
destinations as ``eval.multi_reference.draw_episodes`` draws them). Each episode is solved
from cold (no plan cache on disk, empty memory caches; the one-UAV step costs are read from the
costs cache, a one-off ~15 s per scenario otherwise): first the ``alone`` plans (one K-capped
one-UAV solve per destination, shared by both couplings), then, per coupling, the selfish plan
and the coordinated search with its defaults (``coordinated_plan(use_disk=False)``). Prints
the median seconds per N of the alone plans, of the search per coupling and of their sum (the
time to solve), and the team cost and % failures of ``selfish`` and ``coordinated`` (exact for
smart, mean field for the oracle).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # eval/ lives beside the package

from eval.multi_reference import draw_episodes
from eval.tasks import EVAL_SEED_BASE
from multiuav.optimum import JointModel, coordinated_plan, selfish_plan
from multiuav.optimum.joint_alone import clear_memory_cache


def _pct(e: dict) -> float:
    return float(100.0 * e["failures"].sum() / e["steps"].sum())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[2, 4, 8, 16])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--coupling", nargs="+", default=["network_band", "full_buffer"])
    parser.add_argument("--objective", default="reward")
    parser.add_argument("--policy", default="smart")
    parser.add_argument("--scenario", default="paper-multi")
    parser.add_argument("--json", action="store_true", help="also print the rows as JSON")
    args = parser.parse_args(argv)
    rows = []
    for n in args.n:
        for i in range(args.seeds):
            seed = EVAL_SEED_BASE + i
            clear_memory_cache()
            started = time.perf_counter()
            alone_s = None
            for coupling in args.coupling:
                sc, drawn = draw_episodes(args.scenario, n, [seed], args.policy, "T3",
                                          {"network": {"coupling": coupling}})
                starts = [r["start_m"] for r in drawn]
                dests = [r["destination_m"] for r in drawn]
                model = JointModel(sc, args.objective, cache_plans=False)
                if alone_s is None:  # the one-UAV plans, once per episode
                    selfish_plan(sc, starts, dests, args.policy, args.objective, model=model,
                                 use_disk=False)
                    alone_s = time.perf_counter() - started
                model = JointModel(sc, args.objective, cache_plans=False)
                t0 = time.perf_counter()
                selfish = selfish_plan(sc, starts, dests, args.policy, args.objective,
                                       model=model, use_disk=False)
                coord = coordinated_plan(sc, starts, dests, args.policy, args.objective,
                                         model=model, use_disk=False)
                search_s = time.perf_counter() - t0
                rows.append({"n": n, "seed": seed, "coupling": coupling, "alone_s": alone_s,
                             "search_s": search_s, "total_s": alone_s + search_s,
                             "selfish_cost": selfish.team_cost, "coord_cost": coord.team_cost,
                             "alone_cost": float(selfish.info["alone"]["cost"].sum()),
                             "selfish_pct": _pct(selfish.expected),
                             "coord_pct": _pct(coord.expected),
                             "stopped": coord.info.get("stopped"),
                             "rounds": coord.info.get("rounds")})
                print(f"  N={n} seed {seed} {coupling}: alone {alone_s:.1f} s, search "
                      f"{search_s:.1f} s, team cost {selfish.team_cost:.2f} -> "
                      f"{coord.team_cost:.2f}, % failures {rows[-1]['selfish_pct']:.1f} -> "
                      f"{rows[-1]['coord_pct']:.1f} ({rows[-1]['stopped']}, "
                      f"{rows[-1]['rounds']} rounds)", flush=True)
    print(f"\nmedians over {args.seeds} episodes ({args.scenario}, {args.policy}, "
          f"{args.objective}):")
    print(f"{'N':>3} {'coupling':<13}{'alone s':>9}{'search s':>10}{'total s':>9}"
          f"{'selfish':>10}{'coord':>10}{'alone':>10}{'% fail s':>10}{'% fail c':>10}")
    for n in args.n:
        for coupling in args.coupling:
            sel = [r for r in rows if r["n"] == n and r["coupling"] == coupling]

            def med(key, sel=sel):
                return statistics.median(r[key] for r in sel)

            print(f"{n:>3} {coupling:<13}{med('alone_s'):>9.1f}{med('search_s'):>10.1f}"
                  f"{med('total_s'):>9.1f}{med('selfish_cost'):>10.2f}{med('coord_cost'):>10.2f}"
                  f"{med('alone_cost'):>10.2f}{med('selfish_pct'):>10.1f}"
                  f"{med('coord_pct'):>10.1f}")
    if args.json:
        print(json.dumps(rows, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
