"""A trained run against the exact optimum of the same task (one UAV, fixed destination).

    python -m eval.against_optimum runs/dyna_paper_smart_T3 [runs/...] [--episodes 200] [--json]
        [--table]

For each run folder (``python -m train`` or ``python -m train.dyna``): its final greedy
network (``train.policy.TrainedPolicy``) and the exact optimum of its band policy and
threshold (:func:`eval.optimum.evaluate_optimum`) are flown on the same evaluation seeds
2 000 000 + i (common random numbers), and the ratio of their % failures is printed with the
paired optimality gap (``eval.metrics.optimality_gap``: learned − optimum, 95 % CI).
For a smart run whose network sees (position, band) only, the exact metrics over every start
(``multiuav.optimum.evaluate_table``: arrival, expected % failures, no Monte Carlo) are added
for both, and ``exact_ratio`` is their ratio.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import multiuav
from eval.metrics import optimality_gap
from eval.optimum import EVAL_SEED_BASE, evaluate_optimum
from multiuav.evaluation import rollout
from multiuav.fileio import cli_errors
from multiuav.metrics import failure_pct
from multiuav.optimum import evaluate_table, policy_table, solve
from multiuav.sim.band_rules import SMART
from train.envs import make_env_fn
from train.policy import TrainedPolicy

__all__ = ["against_optimum", "main", "markdown_table", "training_record"]


def against_optimum(run_dir, episodes: int = 200, progress: bool = False,
                    allow_unfinished: bool = False) -> dict:
    """One run's comparison (the keys the module docstring lists). An unfinished run is
    refused (:func:`train.rundir.check_finished`) unless ``allow_unfinished``; then the row's
    ``unfinished`` says why."""

    policy = TrainedPolicy.load(run_dir, allow_unfinished=allow_unfinished)
    config = policy.config
    if config.n_uavs != 1:
        raise ValueError(f"{run_dir}: the exact optimum is for one UAV, the run has "
                         f"n_uavs = {config.n_uavs}")
    seeds = range(EVAL_SEED_BASE, EVAL_SEED_BASE + episodes)
    learned, _ = rollout(policy, make_env_fn(config), seeds, policy_name="learned")
    optimum, _, _ = evaluate_optimum(config.scenario, config.band_policy, config.threshold,
                                     seeds=seeds, overrides=config.scenario_overrides or None,
                                     progress=progress)

    def pct(records):
        return failure_pct(sum(r.failures for r in records), sum(r.steps for r in records))

    out = {"run": str(run_dir), "method": config.band_policy, "threshold": config.threshold,
           "seed": getattr(config, "seed", None), "episodes": episodes,
           "learned_failure_pct": pct(learned), "optimum_failure_pct": pct(optimum),
           "learned_arrival": sum(r.arrived for r in learned) / len(learned),
           "optimum_arrival": sum(r.arrived for r in optimum) / len(optimum)}
    out["ratio"] = out["learned_failure_pct"] / max(out["optimum_failure_pct"], 1e-12)
    if policy.unfinished:
        out["unfinished"] = policy.unfinished
    gap = optimality_gap(learned, optimum)
    out["gap_failure_pct"] = {"value": gap.value, "low": gap.low, "high": gap.high}
    features = tuple(config.obs_features or ("position", "band"))
    if config.band_policy == SMART and set(features) <= {"position", "band"}:
        scenario = multiuav.get_scenario(config.scenario, {**config.scenario_overrides,
                                                           "threshold": config.threshold})
        table = policy_table(policy, scenario, features)
        exact = evaluate_table(scenario, table)
        best = solve(scenario, SMART)
        if best.action.ndim == 2:  # a stationary optimum has a table too
            out["optimum_exact"] = evaluate_table(scenario, best.action)
        out["learned_exact"] = exact
        if "optimum_exact" in out:
            out["exact_ratio"] = exact["failure_pct"] / out["optimum_exact"]["failure_pct"]
    return out


def training_record(run_dir) -> dict:
    """What a run's ``eval.csv`` says of its training: ``wall_s`` (at the last evaluation),
    ``first_arrival`` (slot-steps of the first evaluation with arrival ≥ 0.99, None if none)
    and ``arrival_after`` (the lowest arrival from that evaluation on: < 0.99 is a collapse)."""
    from train.checkpoint import read_eval_csv
    from train.plot import first_at_level

    rows = read_eval_csv(Path(run_dir) / "eval.csv")
    if not rows:
        raise ValueError(f"{run_dir}: eval.csv has no evaluation")
    arrival = [r["arrival_rate"] for r in rows]
    first = first_at_level(arrival)
    return {"wall_s": rows[-1]["wall_s"], "evaluations": len(rows),
            "first_arrival": None if first is None else int(float(rows[first]["timesteps"])),
            "arrival_after": None if first is None else min(arrival[first:])}


def markdown_table(rows: list[dict]) -> str:
    """The runs of each (method, threshold) over their seeds: the agreed table (learned and
    optimum % failures averaged over the seeds' runs, their ratio), then one line per run with
    its training record (:func:`training_record`)."""
    order = {"smart": 0, "blind": 1, "optimal": 2}
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["method"], row["threshold"]), []).append(row)
    keys = sorted(groups, key=lambda k: (order.get(k[0], 9), k[0], k[1]))
    lines = ["| method | threshold | learned % failures | exact optimum % failures | ratio |",
             "|---|---|---|---|---|"]
    for key in keys:
        group = groups[key]
        learned = sum(r["learned_failure_pct"] for r in group) / len(group)
        optimum = sum(r["optimum_failure_pct"] for r in group) / len(group)
        lines.append(f"| {key[0]} | {key[1]} | {learned:.2f} | {optimum:.2f} | "
                     f"{learned / max(optimum, 1e-12):.2f} |")
    lines += ["", "| method | threshold | seed | learned % failures | ratio | arrival | "
              "first ≥ 0.99 at (slot-steps) | lowest arrival after | wall (min) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for key in keys:
        for r in sorted(groups[key], key=lambda r: r.get("seed", 0)):
            t = r.get("training", {})
            first = t.get("first_arrival")
            after = t.get("arrival_after")
            wall = t.get("wall_s")
            lines.append(
                f"| {key[0]} | {key[1]} | {r.get('seed', '')} | {r['learned_failure_pct']:.2f} "
                f"| {r['ratio']:.2f} | {r['learned_arrival']:.3f} | "
                f"{'never' if first is None else f'{first:,}'.replace(',', ' ')} | "
                f"{'—' if after is None else f'{after:.2f}'} | "
                f"{'—' if wall is None else f'{wall / 60:.1f}'} |")
    return "\n".join(lines)


def _line(row: dict) -> str:
    text = (f"{row['method']:>7} {row['threshold']}: learned "
            f"{row['learned_failure_pct']:6.2f} % (arrival {row['learned_arrival']:.3f}) vs "
            f"optimum {row['optimum_failure_pct']:6.2f} % "
            f"-> ratio {row['ratio']:.2f} (gap {row['gap_failure_pct']['value']:+.2f} "
            f"[{row['gap_failure_pct']['low']:+.2f}, {row['gap_failure_pct']['high']:+.2f}])")
    if "exact_ratio" in row:
        text += (f"; exact over {row['learned_exact']['n_starts']} starts: "
                 f"{row['learned_exact']['failure_pct']:.2f} % (arrival "
                 f"{row['learned_exact']['arrival']:.4f}) vs "
                 f"{row['optimum_exact']['failure_pct']:.2f} % -> {row['exact_ratio']:.2f}")
    if row.get("unfinished"):
        text += "  UNFINISHED RUN"
    return text + f"  [{row['run']}]"


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.against_optimum",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", help="run folders")
    parser.add_argument("--episodes", type=int, default=200,
                        help="evaluation episodes (seeds 2 000 000 + i), default 200")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--table", action="store_true",
                        help="at the end, a markdown table of the runs pooled over seeds per "
                             "method and threshold, and each run's training record")
    parser.add_argument("--allow-unfinished", action="store_true",
                        help="score a run that has not finished (no manifest.json), saying so")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    rows: list[dict] = []
    for run in args.runs:
        try:
            row = against_optimum(Path(run), args.episodes,
                                  allow_unfinished=args.allow_unfinished)
        except (ValueError, FileNotFoundError) as exc:
            print(f"error: {run}: {exc}", file=sys.stderr)
            return 2
        if args.table:
            row["training"] = training_record(run)
        rows.append(row)
        print(json.dumps(row) if args.json else _line(row), flush=True)
    if args.table:
        print()
        print(markdown_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
