"""The paper's Fig. 2a / 2b claims judged at the exact one-UAV optima (docs/MODEL.md §12, §14),
or on learned one-UAV policies.

    python -m eval.optimum_claims [--scenario paper] [--episodes 200]
    python -m eval.optimum_claims --runs runs/        # the learned runs of the nine tasks

Solves (or loads from the cache) the smart, blind and optimal optima at T1, T2, T3, flies each on
the evaluation seeds 2 000 000 + i and prints, as one JSON object, the paired differences the
claims are about (value, low, high of the 95 % paired bootstrap interval; failures in points,
switches per episode). With ``--runs DIR`` the same differences are computed for the final
greedy networks of ``DIR/<prefix><policy>_<threshold>`` (default prefix ``dyna_paper_``: the
run names of the shipped ``dyna/paper_*`` configs) instead, flown on the same seeds.
REPRODUCTION.md "Against the exact optima" reports its output.
"""

from __future__ import annotations

import argparse
import json
import sys

from eval.metrics import bootstrap_contrast, bootstrap_diff
from eval.optimum import evaluate_optimum
from eval.tasks import EVAL_SEED_BASE
from multiuav.evaluation import rollout
from multiuav.fileio import cli_errors
from multiuav.sim.band_rules import BLIND, OPTIMAL, PAPER_POLICIES, SMART
from train.envs import make_env_fn
from train.policy import TrainedPolicy

THRESHOLDS = ("T1", "T2", "T3")
POLICIES = PAPER_POLICIES


def claims_at_optimum(scenario: str = "paper", episodes: int = 200) -> dict:
    seeds = range(EVAL_SEED_BASE, EVAL_SEED_BASE + episodes)
    recs = {}
    for policy in POLICIES:
        for threshold in THRESHOLDS:
            records, _, _ = evaluate_optimum(scenario, policy, threshold, "reward", seeds)
            recs[policy, threshold] = records
            print(f"{policy} {threshold} flown", file=sys.stderr, flush=True)
    return claims_of(recs)


def claims_of_runs(runs_dir, episodes: int = 200, prefix: str = "dyna_paper_",
                   allow_unfinished: bool = False) -> dict:
    """The same differences for the trained runs ``runs_dir/<prefix><policy>_<threshold>``
    (each one UAV, its final greedy network), flown on the evaluation seeds. Unfinished runs
    are refused unless ``allow_unfinished`` (then the output's ``unfinished`` lists them)."""
    from pathlib import Path


    seeds = range(EVAL_SEED_BASE, EVAL_SEED_BASE + episodes)
    recs = {}
    unfinished = []
    for policy in POLICIES:
        for threshold in THRESHOLDS:
            run = Path(runs_dir) / f"{prefix}{policy}_{threshold}"
            if not (run / "model.zip").is_file():
                raise ValueError(f"no trained run {str(run)!r} (needs model.zip)")
            learned = TrainedPolicy.load(run, allow_unfinished=allow_unfinished)
            if learned.unfinished:
                unfinished.append(learned.unfinished)
            if (learned.config.band_policy, learned.config.threshold) != (policy, threshold):
                raise ValueError(f"{run}: trained {learned.config.band_policy} at "
                                 f"{learned.config.threshold}, expected {policy} at {threshold}")
            recs[policy, threshold], _ = rollout(learned, make_env_fn(learned.config), seeds,
                                                 policy_name=policy)
            print(f"{policy} {threshold} flown", file=sys.stderr, flush=True)
    out = claims_of(recs)
    if unfinished:
        out["unfinished"] = unfinished
    return out


def claims_of(recs: dict) -> dict:
    """The paired differences from records per (policy, threshold) on common episodes."""

    def est(e) -> list[float]:
        return [round(e.value, 2), round(e.low, 2), round(e.high, 2)]

    out = {}
    for t in THRESHOLDS:
        out[f"failures smart-blind {t}"] = est(bootstrap_diff(recs[SMART, t], recs[BLIND, t],
                                                              "failure_pct"))
        out[f"failures optimal-smart {t}"] = est(bootstrap_diff(recs[OPTIMAL, t],
                                                                recs[SMART, t], "failure_pct"))
        out[f"failures optimal-blind {t}"] = est(bootstrap_diff(recs[OPTIMAL, t],
                                                                recs[BLIND, t], "failure_pct"))
        out[f"switches smart-blind {t}"] = est(bootstrap_diff(recs[SMART, t], recs[BLIND, t],
                                                              "switches"))
    for policy in (SMART, BLIND):
        out[f"growth {policy} T1->T3"] = est(bootstrap_diff(recs[policy, "T3"], recs[policy, "T1"],
                                                            "failure_pct"))
    groups = [recs[SMART, "T3"], recs[SMART, "T1"], recs[BLIND, "T3"], recs[BLIND, "T1"]]
    out["growth smart-blind T1->T3"] = est(bootstrap_contrast(groups, [1, -1, -1, 1],
                                                              "failure_pct"))
    return out


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.optimum_claims",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="paper", help="a preset with a fixed destination")
    parser.add_argument("--episodes", type=int, default=200,
                        help="evaluation episodes (seeds 2 000 000 + i)")
    parser.add_argument("--runs", default=None,
                        help="judge the learned runs in this folder instead of the optima")
    parser.add_argument("--prefix", default="dyna_paper_",
                        help="run folder names are <prefix><policy>_<threshold> (with --runs)")
    parser.add_argument("--allow-unfinished", action="store_true",
                        help="with --runs: score runs that have not finished, saying so")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    try:
        out = (claims_of_runs(args.runs, args.episodes, args.prefix, args.allow_unfinished)
               if args.runs else
               claims_at_optimum(args.scenario, args.episodes))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
