"""How far the approximate two-UAV planners are from the exact joint optimum.

    python -m eval.joint_gap --coupling network_band full_buffer --objective failures reward

On the lattice of :func:`multiuav.optimum.joint_exact.joint_scenario` (9 × 9 × 1, fading off,
K = 20, 666 unordered start pairs, one shared destination) and per coupling and objective,
the exact joint optimum (:func:`~multiuav.optimum.joint_exact.joint_optimum_2uav`) is the
yardstick of:

* ``coordinated`` / ``selfish``: :func:`multiuav.optimum.joint.coordinated_plan` and
  :func:`multiuav.optimum.joint.selfish_plan` (when that module is there);
* ``alone_together``: each UAV's one-UAV optimal path (K-capped, alone), flown together;
* ``best_response_own`` / ``best_response_team``: plain best response from those paths, each
  UAV in turn taking its time-indexed best path given the other's (own episode cost, or team
  cost), a change kept only where it lowers that cost, until neither changes
  (:func:`~multiuav.optimum.joint_exact.best_response_2uav`, at most 50 rounds).

Every plan is costed in the DP's model (:func:`~multiuav.optimum.joint_exact.path_costs`).
Per method: ``share_optimal`` (team cost within 1e-9 of the optimum), ``mean_gap`` and
``max_gap`` (relative, (cost − optimum) / optimum), ``mean_abs_gap`` and ``max_abs_gap``
(cost − optimum; for ``failures`` about the expected extra failure steps); best response adds
``converged`` (share of pairs where it stopped). ``agreement``: the largest difference
between :func:`multiuav.optimum.joint_model.evaluate_joint`'s step costs and the DP's on the
same paths (the optimal ones and each planner's), and between a planner's own ``team_cost``
and the DP's cost of its paths; where one exceeds 1e-12 the first such paths are flown in the
env (``multiuav.parallel_env``) to say which model the env agrees with (``env_check``).
``--pairs N`` takes every (666 / N)-th pair only. ``--json`` prints one JSON object.

Measured (all 666 pairs; share of pairs optimal, mean / max *absolute* gap — for ``failures``
about the expected extra failure steps; the DP takes 0.1–0.2 s per case, the whole report about
5 min on one core). ``coordinated`` with its pair moves (joint re-plans of two UAVs in a window),
2026-12-20:

=================== ===================== ===================== =====================
network_band,       network_band,         full_buffer,          full_buffer,
failures            reward                failures              reward
=================== ===================== ===================== =====================
.955, .0001 / .006  .965, .008 / .68      .946, .042 / 1.00     .925, .033 / 1.18
=================== ===================== ===================== =====================

Before the pair moves coordinated reached the optimum in .363 / .369 / .821 / .821 of the
pairs; selfish .000 / .047 / .209 / .209; plain best response on the UAV's own cost .293 /
.210 / .632 / .607 and on the team cost .284 / .222 / .668 / .596 (relative gaps in the
report).

(Most ``failures`` optima are travel costs only, 0.015–0.03, so one extra failure step is a
relative gap of 30–70; the absolute gaps are in the report.) evaluate_joint agrees with the DP
on every path to 2.2e-16 per step (the order of the terms' sum), no env check was needed.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

import multiuav
from multiuav.config import NetworkConfig
from multiuav.fileio import cli_errors
from multiuav.optimum.joint_exact import (
    JointOptimum,
    alone_paths,
    best_response_2uav,
    joint_optimum_2uav,
    joint_scenario,
    path_costs,
)
from multiuav.sim.band_rules import OPTIMAL, SMART
from multiuav.sim.problem import Lattice

__all__ = ["env_step_costs", "gap_stats", "joint_gap", "main"]

COUPLINGS = NetworkConfig.COUPLINGS
OBJECTIVES = ("failures", "reward")
TOL = 1e-9


def gap_stats(cost: NDArray, optimum: NDArray) -> dict:
    """Share of pairs at the optimum (within 1e-9) and the relative / absolute gaps, (n,)."""
    gap = cost - optimum
    rel = gap / optimum
    return {"share_optimal": float(np.mean(np.abs(gap) <= TOL)),
            "mean_gap": float(rel.mean()), "max_gap": float(rel.max()),
            "mean_abs_gap": float(gap.mean()), "max_abs_gap": float(gap.max()),
            "min_gap": float(rel.min())}


def env_step_costs(scenario, points: NDArray, bands: NDArray, objective: str) -> NDArray:
    """(2, K) step costs of a joint path (flat ``points``, ``bands`` (2, K+1)) flown in the
    PettingZoo env (0 once an agent has left): −reward, or failure + 1e-3 per move and
    switch."""
    env = multiuav.parallel_env(scenario, n_uavs=2, band_policy=SMART)
    lat = Lattice.of(scenario)
    metres = lat.to_metres(lat.coords)
    env.reset(seed=0, options={
        "start": {f"uav_{u}": tuple(metres[points[u, 0]].tolist()) for u in range(2)},
        "band": {f"uav_{u}": ("sub6", "mmwave")[int(bands[u, 0])] for u in range(2)}})
    k_max = points.shape[1] - 1
    cost = np.zeros((2, k_max))
    for s in range(k_max):
        if not env.agents:
            break
        actions = {}
        for agent in env.agents:
            u = int(agent.rsplit("_", 1)[1])
            move = next(m for m in range(6) if lat.next_point[points[u, s], m] == points[u, s + 1])
            actions[agent] = move + 6 * int(bands[u, s + 1] != bands[u, s])
        _, rewards, _, _, infos = env.step(actions)
        for agent in actions:
            u = int(agent.rsplit("_", 1)[1])
            info = infos[agent]
            cost[u, s] = (-rewards[agent] if objective == "reward"
                          else info["failure"] + 1e-3 + 1e-3 * info["switched"])
    return cost


def _their_steps(model, points: NDArray, bands: NDArray, dest: int) -> NDArray:
    """(n, 2, K) step costs of evaluate_joint on each joint path."""
    from multiuav.optimum.joint_model import evaluate_joint

    out = [evaluate_joint(model, (p, b, np.full(2, dest)), per_step=True)["step_cost"]
           for p, b in zip(points, bands, strict=True)]
    return np.array(out)


def _agreement(opt: JointOptimum, model, points, bands, name: str, env_checks: list,
               team_cost: NDArray | None = None) -> dict:
    """Max |difference| of evaluate_joint's and the DP's step costs on the paths (and of the
    planner's ``team_cost``); the env flies the first disagreeing paths."""
    t = opt.tables
    mine_total, mine, _ = path_costs(t, points, bands)
    theirs = _their_steps(model, points, bands, t.dest)
    step_diff = np.abs(theirs - mine).max(axis=(1, 2))
    out = {"evaluate_joint_step_max_diff": float(step_diff.max())}
    bad = step_diff > 1e-12
    if team_cost is not None:
        cost_diff = np.abs(np.asarray(team_cost) - mine_total)
        out["team_cost_max_diff"] = float(cost_diff.max())
        bad |= cost_diff > 1e-12
    out["disagreeing_pairs"] = int(bad.sum())
    for i in np.flatnonzero(bad)[:3].tolist():
        env = env_step_costs(t.scenario, points[i], bands[i], t.objective)
        env_checks.append({"paths": name, "pair": opt.pairs[i].tolist(),
                           "dp_vs_env": float(np.abs(mine[i] - env).max()),
                           "evaluate_joint_vs_env": float(np.abs(theirs[i] - env).max())})
    return out


def _planner_paths(opt: JointOptimum, which: str, objective: str, pairs: NDArray, model):
    """The paths (n, 2, K+1), team costs (n,) and seconds of coordinated_plan / selfish_plan
    (their defaults, no disk cache, ``model`` reused)."""
    from multiuav.optimum import joint

    plan_of = getattr(joint, f"{which}_plan")
    t = opt.tables
    points, bands, costs, seconds = [], [], [], 0.0
    for pair in pairs:
        started = time.perf_counter()
        plan = plan_of(t.scenario, np.asarray(pair), np.full(2, t.dest), band_policy=SMART,
                       objective=objective, use_disk=False, model=model)
        seconds += time.perf_counter() - started
        pts, bds = np.asarray(plan.points), np.asarray(plan.bands)
        if pts.shape[1] < t.max_moves + 1:  # arrived early: pad with the last column
            pad = t.max_moves + 1 - pts.shape[1]
            pts = np.concatenate([pts, np.repeat(pts[:, -1:], pad, axis=1)], axis=1)
            bds = np.concatenate([bds, np.repeat(bds[:, -1:], pad, axis=1)], axis=1)
        points.append(pts)
        bands.append(bds)
        costs.append(float(plan.team_cost))
    return np.array(points), np.array(bands), np.array(costs), seconds


def have_planners() -> bool:
    """Whether :mod:`multiuav.optimum.joint` with coordinated_plan and selfish_plan exists."""
    if importlib.util.find_spec("multiuav.optimum.joint") is None:
        return False
    from multiuav.optimum import joint

    return all(hasattr(joint, f) for f in ("coordinated_plan", "selfish_plan"))


def joint_gap(coupling: str, objective: str, every: int = 1, planners: bool = True) -> dict:
    """The gap report of one coupling and objective (module docstring); ``every``: take every
    ``every``-th start pair. Without :mod:`multiuav.optimum.joint_model` the report has no
    ``agreement``; without :mod:`multiuav.optimum.joint` no ``coordinated`` / ``selfish``."""
    opt = joint_optimum_2uav(joint_scenario(coupling), objective)
    t = opt.tables
    idx = np.arange(0, len(opt.pairs), every)
    pairs, best = opt.pairs[idx], opt.value[idx]
    report: dict = {"coupling": coupling, "objective": objective, "pairs": int(idx.size),
                    "dp_seconds": opt.info["seconds"], "optimum_mean": float(best.mean()),
                    "methods": {}, "agreement": {}, "env_check": []}
    model = None
    if importlib.util.find_spec("multiuav.optimum.joint_model") is not None:
        from multiuav.optimum.joint_model import JointModel

        model = JointModel(t.scenario, objective, use_disk=False)
        paths = [opt.path(int(i)) for i in idx]
        report["agreement"][OPTIMAL] = _agreement(
            opt, model, np.array([p.points for p in paths]),
            np.array([p.bands for p in paths]), OPTIMAL, report["env_check"])
    alone_p, alone_b = alone_paths(opt, pairs)
    report["methods"]["alone_together"] = gap_stats(path_costs(t, alone_p, alone_b)[0], best)
    for cost in ("own", "team"):
        started = time.perf_counter()
        p, b, info = best_response_2uav(t, alone_p, alone_b, cost)
        stats = gap_stats(path_costs(t, p, b)[0], best)
        stats.update(converged=float(info["converged"].mean()),
                     max_rounds=int(info["rounds"].max()),
                     seconds=time.perf_counter() - started)
        report["methods"][f"best_response_{cost}"] = stats
    if planners and have_planners():
        for which in ("coordinated", "selfish"):
            p, b, team, seconds = _planner_paths(opt, which, objective, pairs, model)
            stats = gap_stats(path_costs(t, p, b)[0], best)
            stats["seconds"] = seconds
            report["methods"][which] = stats
            report["agreement"][which] = _agreement(opt, model, p, b, which,
                                                    report["env_check"], team)
    return report


def _print(report: dict) -> None:
    print(f"\n{report['coupling']} / {report['objective']}: {report['pairs']} pairs, "
          f"optimum mean {report['optimum_mean']:.4f}, DP {report['dp_seconds']:.2f} s")
    print(f"  {'method':<22}{'optimal':>9}{'mean gap':>11}{'max gap':>11}{'mean abs':>10}"
          f"{'max abs':>10}{'converged':>11}")
    for name, s in report["methods"].items():
        conv = f"{s['converged']:.3f}" if "converged" in s else ""
        print(f"  {name:<22}{s['share_optimal']:>9.3f}{s['mean_gap']:>11.4f}"
              f"{s['max_gap']:>11.4f}{s['mean_abs_gap']:>10.4f}{s['max_abs_gap']:>10.4f}"
              f"{conv:>11}")
    for name, a in report["agreement"].items():
        print(f"  agreement {name}: " + ", ".join(f"{k} {v:.3g}" for k, v in a.items()))
    for row in report["env_check"]:
        print(f"  env check {row}")


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.joint_gap", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--coupling", nargs="+", choices=COUPLINGS, default=list(COUPLINGS))
    parser.add_argument("--objective", nargs="+", choices=OBJECTIVES, default=list(OBJECTIVES))
    parser.add_argument("--pairs", type=int, default=None,
                        help="about this many start pairs (every 666 // N-th; default all)")
    parser.add_argument("--no-planners", action="store_true",
                        help="skip coordinated_plan / selfish_plan")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.pairs is not None and args.pairs < 1:
        parser.error("--pairs must be >= 1")
    every = 1 if args.pairs is None else max(1, 666 // args.pairs)
    reports = [joint_gap(c, o, every, not args.no_planners)
               for c in args.coupling for o in args.objective]
    if args.json:
        json.dump({"planners": have_planners(), "reports": reports}, sys.stdout, indent=1)
        print()
    else:
        if not have_planners():
            print("multiuav.optimum.joint (coordinated_plan, selfish_plan) is not there: "
                  "exact optimum, alone paths and best response only")
        for report in reports:
            _print(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
