"""The many-UAV study at the yardsticks: learned policies beside what N UAVs can reach together.

    python -m eval.multi_joint --runs results/cu results/ddqn-joint --out results/multi-joint/paper
    python -m eval.multi_joint --scenario paper-multi --runs results/cu results/ddqn-joint \
        --out results/multi-joint/paper-multi
    python -m eval.multi_joint --band-policy optimal --runs results/cu results/ddqn-joint \
        --out results/multi-joint/paper-optimal

``--band-policy`` (``smart``, the default, or ``optimal``: the failure-aware oracle picks the
band) sets the rule of the yardsticks and of the runs flown (runs of the other rule are left
out); the oracle has no ``reactive`` row, its ``cu rule`` is flown (below), and its method
names carry "(optimal)" in the table.

For each N and coupling (``network_band``, ``full_buffer``), on the study's evaluation episodes
(:func:`eval.multi_reference.draw_episodes`: ``multiuav.parallel_env(<scenario>, n_uavs=N)``
reset with the seeds 2 000 000 + i):

* the yardsticks of MODEL §15, exact in expectation for ``smart``: ``alone`` (each UAV's
  one-UAV optimum, the others ignored), ``selfish`` (every UAV on it, together) and
  ``coordinated`` (the joint plan on the team cost, :func:`multiuav.optimum.coordinated_plan`;
  plans cached on disk);
* every trained run found under ``--runs`` (a run directory: ``config.json`` + ``model.zip``)
  with that scenario and N, flown greedily on the same episodes in the env with that coupling
  (``method``: ``cu`` for the CU learner, ``ddqn`` for the pure parameter-shared DDQN, with
  ", trained full_buffer" for a run trained under that coupling; the default is
  ``network_band``);
* ``reactive`` (:func:`multiuav.optimum.reactive_plan`): every UAV on the cell loads it sees
  now, with the exact map — the decentralised rule the CU learner's targets are, without the
  learning;
* for a CU run also ``cu rule``: the run's final targets as a rule without the network, on the
  exact model (:mod:`train.cu.diagnostic`; where destinations vary, planned on the run's map
  for each episode's own destinations); for the oracle, whose band is random, the rule is
  flown in the env with that coupling on the same episodes (``cu rule, flown``);
* ``alone`` for the ``blind`` rule (the one-UAV exact optimum of blind, each UAV alone).

Writes ``summary.md`` (the table ``| scenario | coupling | N | method | learned % failures |
coordinated % failures | alone % failures | ratio | arrival |``, ratio = learned /
coordinated; the value of coordination, selfish − coordinated, and of band switching, smart −
blind at ``alone``, with 95 % bootstrap CIs over the episodes), ``rows.json`` (every number,
per episode), ``failures_vs_n.png`` (% failures against N, the yardsticks as lines, the
learned policies as points with their CIs) and ``learning_curves.png`` (each CU run's greedy %
failures at every evaluation of its training, against the yardsticks of its N) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import multiuav
from eval.metrics import bootstrap_ci, bootstrap_diff
from eval.multi_reference import draw_episodes
from eval.tasks import EVAL_SEED_BASE
from multiuav.config import NetworkConfig, Scenario
from multiuav.evaluation import rollout
from multiuav.fileio import atomic_write_text, cli_errors, save_figure
from multiuav.metrics import failure_pct
from multiuav.optimum import (
    JointModel,
    coordinated_plan,
    reactive_plan,
    selfish_plan,
    single_uav_reference,
)

__all__ = ["DEFAULT_EPISODES", "main", "study", "summary_markdown"]

COUPLINGS = NetworkConfig.COUPLINGS
#: The band rules the study has yardsticks for.
STUDY_RULES = ("smart", "optimal")
#: The yardstick rows, in table order (``reactive`` for ``smart`` only).
YARDSTICKS = ("alone", "selfish", "reactive", "coordinated")
TABLE_HEADER = ("| scenario | coupling | N | method | learned % failures | coordinated % failures "
                "| alone % failures | ratio | arrival |")
#: Evaluation episodes per N (the coordinated plan costs minutes at N = 16).
DEFAULT_EPISODES = {1: 8, 2: 8, 4: 8, 8: 4, 16: 2}


def _pct(pairs) -> float:
    """Pooled % failures of per-episode (failures, steps) pairs."""
    arr = np.asarray(pairs, dtype=float).reshape(-1, 2)
    return failure_pct(arr[:, 0], arr[:, 1])


def _episodes(pairs, seeds) -> list[dict]:
    """Per-episode (failures, steps) pairs as the records of :mod:`eval.metrics` (the other
    fields its ratio sums carry are not measured here: only ``failure_pct`` is read)."""
    return [{"episode_seed": int(seed), "failures": float(f), "steps": float(n),
             "switches": np.nan, "arrived": np.nan, "mean_rate_bps": np.nan}
            for seed, (f, n) in zip(seeds, pairs, strict=True)]


def _ci(pairs, seeds, n_boot: int) -> tuple[float, float]:
    """95 % bootstrap interval of the pooled % failures, episodes resampled."""
    est = bootstrap_ci(_episodes(pairs, seeds), "failure_pct", n_boot=n_boot)
    return est.low, est.high


def _diff(a, b, seeds, n_boot: int) -> tuple[float, float, float]:
    """Pooled % of a minus that of b over the same episodes, with the paired bootstrap CI."""
    est = bootstrap_diff(_episodes(a, seeds), _episodes(b, seeds), "failure_pct", n_boot=n_boot)
    return est.value, est.low, est.high


def _is_run(d: Path) -> bool:
    return (d / "config.json").is_file() and (d / "model.zip").is_file()


def _runs(paths: Sequence[str], log=print, allow_unfinished: bool = False) -> list[Path]:
    """The run folders named (or inside the folders named). An unfinished one named itself is
    an error unless ``allow_unfinished``; one found inside a folder is left out, with a line."""
    from train.rundir import check_finished, run_problem

    found = []
    for p in map(Path, paths):
        if _is_run(p):
            check_finished(p, allow_unfinished)
            found.append(p)
        elif p.is_dir():
            for d in sorted(d for d in p.iterdir() if _is_run(d)):
                problem = run_problem(d)
                if problem is None:
                    found.append(d)
                elif allow_unfinished:
                    log(f"warning: {d}: scored UNFINISHED: {problem}")
                    found.append(d)
                else:
                    log(f"{d}: {problem}; left out")
        else:
            raise ValueError(f"{p}: no run directory (config.json + model.zip) or folder of "
                             "them")
    return found


def _fly_run(run: Path, coupling: str, seeds: Sequence[int]) -> dict:
    from train.config import TrainConfig
    from train.envs import env_kwargs
    from train.policy import TrainedPolicy

    tc = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    kwargs = env_kwargs(tc)
    network = {**kwargs.get("network", {}), "coupling": coupling}
    kwargs = {**kwargs, "network": network}
    policy = TrainedPolicy.load(run, allow_unfinished=True)  # _runs decided
    records, _ = rollout(policy, lambda: multiuav.parallel_env(**kwargs), seeds, run.name)
    per = {}
    for r in records:
        f, s, a = per.get(r.episode_seed, (0.0, 0.0, 0.0))
        per[r.episode_seed] = (f + r.failures, s + r.steps, a + float(r.arrived))
    n = tc.n_uavs
    label = _label(run) + (" UNFINISHED" if policy.unfinished else "")
    return {"method": label, "run": str(run),
            "per_episode": [(per[s][0], per[s][1]) for s in seeds],
            "arrival": float(sum(per[s][2] for s in seeds) / (n * len(seeds)))}


def _cu_rule(run: Path, model, uavs, seeds, n_boot: int, rules: dict | None = None) -> dict:
    """The CU run's rule without its network, exact (:mod:`train.cu.diagnostic`). Where the
    destinations vary, the rule plans on the run's map for each episode's destinations;
    ``rules`` caches those plans across couplings (they do not depend on it)."""
    from train.cu.diagnostic import load_rule, rule_plan

    rules = {} if rules is None else rules
    varying = model.problem.dest_point is None
    mine = {seed: [u for u in uavs if u["episode_seed"] == seed] for seed in seeds}
    dests = {seed: model.flat_points([u["destination_m"] for u in mine[seed]], "destinations")
             for seed in seeds} if varying else dict.fromkeys(seeds)
    key = (str(run), tuple(seeds))
    if key not in rules:  # one map, one plan per destination of these episodes
        rules[key] = load_rule(run, model, np.concatenate(list(dests.values()))
                               if varying else None)
    per = []
    for seed in seeds:
        start = model.flat_points([u["start_m"] for u in mine[seed]], "starts")
        ex = rule_plan(model, rules[key], start, dests[seed]).expected
        per.append((float(ex["failures"].sum()), float(ex["steps"].sum()), ex["arrival"]))
    pairs = [(f, s) for f, s, _ in per]
    return {"method": _label(run, "cu rule"), "run": str(run), "learned_pct": _pct(pairs),
            "learned_ci": _ci(pairs, seeds, n_boot), "kind": "diagnostic",
            "arrival": float(np.mean(np.concatenate([a for _, _, a in per])))}


def _cu_rule_flown(run: Path, coupling: str, model, uavs, seeds, n_boot: int) -> dict:
    """The oracle CU run's rule without its network, flown greedily in the env with
    ``coupling`` on the episodes ``seeds`` (:func:`train.cu.diagnostic.fly_rule`)."""
    from train.config import TrainConfig
    from train.cu.diagnostic import fly_rule, load_rule
    from train.envs import env_kwargs

    varying = model.problem.dest_point is None
    dests = model.flat_points([u["destination_m"] for u in uavs if u["episode_seed"] in seeds],
                              "destinations") if varying else None
    cu = load_rule(run, model, dests)
    tc = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    kwargs = env_kwargs(tc)
    kwargs["network"] = {**kwargs.get("network", {}), "coupling": coupling}
    per = fly_rule(cu, multiuav.parallel_env(**kwargs), seeds)
    pairs = [(f, s) for f, s, _ in per]
    return {"method": _label(run, "cu rule, flown"), "run": str(run),
            "learned_pct": _pct(pairs), "learned_ci": _ci(pairs, seeds, n_boot),
            "kind": "diagnostic", "learned_episodes": pairs,
            "arrival": float(sum(a for _, _, a in per) / (tc.n_uavs * len(per)))}


def _run_facts(run: Path) -> tuple[str, int, str]:
    """A run's (scenario, N, band policy)."""
    cfg = json.loads((run / "config.json").read_text())
    return (cfg.get("scenario", "paper"), int(cfg.get("n_uavs", 1)),
            cfg.get("band_policy", "smart"))


def _trained_coupling(run: Path) -> str:
    """The coupling a run was trained under (its ``scenario.json``, which every trainer
    writes)."""
    try:
        return Scenario.from_json((run / "scenario.json").read_text()).network.coupling
    except (OSError, ValueError) as exc:
        raise ValueError(f"{run / 'scenario.json'}: unreadable ({exc})") from None


def _label(run: Path, cu_name: str = "cu") -> str:
    """``cu`` (or ``cu_name``) / ``ddqn``, with the training coupling where it is not
    ``network_band``."""
    name = cu_name if (run / "cu.json").is_file() else "ddqn"
    coupling = _trained_coupling(run)
    return name if coupling == "network_band" else f"{name}, trained {coupling}"


def study(scenario: str = "paper", n_values: Sequence[int] = (1, 2, 4, 8, 16),
          episodes: dict[int, int] | None = None, runs: Sequence[str] = (),
          couplings: Sequence[str] = COUPLINGS, threshold: str = "T3", n_boot: int = 2000,
          cache_dir=None, progress: bool = True, log=print,
          allow_unfinished: bool = False, band_policy: str = "smart") -> dict:
    """Every number of the module docstring as a dict (``rows``: one per coupling, N and
    method; ``values``: the value of coordination and of band switching per coupling and N).
    Unfinished runs: see :func:`_runs`; with ``allow_unfinished`` their method says
    UNFINISHED. ``band_policy``: the rule of the yardsticks and of the runs flown (``smart``
    or ``optimal``; ``reactive`` exists for ``smart`` only, the oracle's ``cu rule`` is
    flown)."""
    if band_policy not in STUDY_RULES:
        raise ValueError(f"band_policy must be one of {STUDY_RULES}, got {band_policy!r}")
    smart = band_policy == "smart"
    episodes = {**DEFAULT_EPISODES, **(episodes or {})}
    run_dirs = _runs(runs, log, allow_unfinished)
    rows, values = [], []
    rule_cache: dict = {}
    for coupling in couplings:
        for n in n_values:
            e = episodes.get(n, 2)
            seeds = list(range(EVAL_SEED_BASE, EVAL_SEED_BASE + e))
            sc, uavs = draw_episodes(scenario, n, seeds, band_policy, threshold,
                                     {"network": {"coupling": coupling}}, cache_dir)
            model = JointModel(sc, "reward", cache_dir=cache_dir)
            yard = {"alone": [], "selfish": [], "coordinated": [], "blind alone": []}
            if smart:
                yard["reactive"] = []
            info = []
            for seed in seeds:
                mine = [u for u in uavs if u["episode_seed"] == seed]
                starts = [u["start_m"] for u in mine]
                dests = [u["destination_m"] for u in mine]
                selfish = selfish_plan(sc, starts, dests, band_policy, model=model,
                                       cache_dir=cache_dir)
                coord = coordinated_plan(sc, starts, dests, band_policy, model=model,
                                         cache_dir=cache_dir, progress=progress)
                plans = {"selfish": selfish.expected, "coordinated": coord.expected}
                if smart:
                    plans["reactive"] = reactive_plan(sc, starts, dests, model=model,
                                                      cache_dir=cache_dir).expected
                alone = selfish.info["alone"]
                blind = single_uav_reference(sc, starts, dests, "blind", cache_dir=cache_dir,
                                             progress=False)
                for name, ex in (("alone", alone), *plans.items()):
                    yard[name].append((float(ex["failures"].sum()), float(ex["steps"].sum())))
                yard["blind alone"].append((float(blind.failures.sum()),
                                            float(blind.steps.sum())))
                info.append({"episode_seed": seed, "stopped": coord.info.get("stopped"),
                             "rounds": coord.info.get("rounds"),
                             "seconds": coord.info.get("seconds")})
            pct = {k: _pct(v) for k, v in yard.items()}
            base = {"scenario": scenario, "coupling": coupling, "n_uavs": n, "episodes": e,
                    "yardsticks": pct, "yardstick_episodes": yard, "coordinated_info": info}
            for name in (n_ for n_ in YARDSTICKS if n_ in yard):
                rows.append({**base, "method": name, "learned_pct": pct[name],
                             "learned_ci": _ci(yard[name], seeds, n_boot), "arrival": 1.0,
                             "kind": "yardstick"})
            for run in run_dirs:
                if _run_facts(run) != (scenario, n, band_policy):
                    continue
                if smart and (run / "cu.json").is_file():
                    rows.append({**base, **_cu_rule(run, model, uavs, seeds, n_boot,
                                                    rule_cache)})
                elif (run / "cu.json").is_file():
                    rows.append({**base, **_cu_rule_flown(run, coupling, model, uavs, seeds,
                                                          n_boot)})
                flown = _fly_run(run, coupling, seeds)
                got = _pct(flown["per_episode"])
                rows.append({**base, "method": flown["method"], "run": flown["run"],
                             "learned_pct": got,
                             "learned_ci": _ci(flown["per_episode"], seeds, n_boot),
                             "arrival": flown["arrival"], "kind": "learned",
                             "learned_episodes": flown["per_episode"]})
            values.append({"coupling": coupling, "n_uavs": n, "episodes": e,
                           "coordination": _diff(yard["selfish"], yard["coordinated"], seeds,
                                                 n_boot),
                           "band_switching": _diff(yard["alone"], yard["blind alone"], seeds,
                                                   n_boot)})
            log(f"{coupling} N={n}: " + ", ".join(f"{k} {v:.2f}" for k, v in pct.items())
                + "".join(f", {r['method']} {r['learned_pct']:.2f}" for r in rows
                          if r["coupling"] == coupling and r["n_uavs"] == n
                          and r["kind"] != "yardstick"))
    return {"scenario": scenario, "threshold": threshold, "band_policy": band_policy,
            "rows": rows, "values": values}


def summary_markdown(result: dict) -> str:
    """The study's tables (module docstring) as Markdown."""
    rule = result.get("band_policy", "smart")
    suffix = "" if rule == "smart" else f" ({rule})"
    lines = [TABLE_HEADER, "|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        coord = r["yardsticks"]["coordinated"]
        lo, hi = r["learned_ci"]
        ci = "" if np.isnan(lo) else f" [{lo:.1f}, {hi:.1f}]"
        ratio = r["learned_pct"] / coord if coord > 0 else float("nan")
        lines.append(f"| {r['scenario']} | {r['coupling']} | {r['n_uavs']} | "
                     f"{r['method']}{suffix} | "
                     f"{r['learned_pct']:.2f}{ci} | {coord:.2f} | "
                     f"{r['yardsticks']['alone']:.2f} | {ratio:.2f} | {r['arrival']:.3f} |")
    lines += ["", "| coupling | N | episodes | coordination: selfish − coordinated (points) | "
              f"band switching: {rule} − blind, alone (points) |", "|---|---|---|---|---|"]
    for v in result["values"]:
        c, s = v["coordination"], v["band_switching"]
        lines.append(f"| {v['coupling']} | {v['n_uavs']} | {v['episodes']} | "
                     f"{c[0]:+.2f} [{c[1]:+.2f}, {c[2]:+.2f}] | "
                     f"{s[0]:+.2f} [{s[1]:+.2f}, {s[2]:+.2f}] |")
    return "\n".join(lines) + "\n"


def figure(result: dict, path: Path) -> None:
    """% failures against N per coupling: yardsticks as lines, learned runs as points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    couplings = sorted({r["coupling"] for r in result["rows"]}, key=COUPLINGS.index)
    fig, axes = plt.subplots(1, len(couplings), figsize=(5.5 * len(couplings), 4),
                             squeeze=False)
    for ax, coupling in zip(axes[0], couplings, strict=True):
        rows = [r for r in result["rows"] if r["coupling"] == coupling]
        for name, style in (("alone", ":"), ("selfish", "--"), ("reactive", "-."),
                            ("coordinated", "-")):
            pts = sorted((r["n_uavs"], r["learned_pct"]) for r in rows if r["method"] == name)
            if not pts:
                continue
            ax.plot(*zip(*pts, strict=True), style, color="k" if name == "coordinated"
                    else "grey", label=name)
        for i, method in enumerate(sorted({r["method"] for r in rows if r["kind"] == "learned"})):
            pts = sorted((r["n_uavs"], r["learned_pct"], *r["learned_ci"]) for r in rows
                         if r["method"] == method)
            n, y, lo, hi = (np.array(c, dtype=float) for c in zip(*pts, strict=True))
            err = np.vstack([y - np.where(np.isnan(lo), y, lo), np.where(np.isnan(hi), y, hi) - y])
            ax.errorbar(n * (1.04 + 0.04 * i), y, yerr=err, fmt="o", capsize=3,
                        label=f"learned: {method}")
        ax.set_xscale("log", base=2)
        ticks = sorted({r["n_uavs"] for r in rows})
        ax.set_xticks(ticks, [str(n) for n in ticks])
        ax.set_xlabel("N (UAVs)")
        ax.set_ylabel("% radio failures")
        ax.set_title(f"{result['scenario']} {result['threshold']} "
                     f"{result.get('band_policy', 'smart')}, {coupling}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, framealpha=0.6, loc="upper left")
    fig.tight_layout()
    save_figure(fig, path)  # closes it


def learning_curves(result: dict, path: Path) -> bool:
    """Each CU run's greedy % failures during training (its ``eval.csv``: the run's evaluation
    episodes) against the yardsticks of its N under the coupling it was trained in (the study's
    episodes): one panel per N. False (nothing written) without CU runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from train.checkpoint import read_eval_csv

    runs = sorted({(r["n_uavs"], r["run"]) for r in result["rows"] if r["kind"] == "learned"
                   and (Path(r["run"]) / "cu.json").is_file()})
    if not runs:
        return False
    trained = {run: _trained_coupling(Path(run)) for _, run in runs}
    ns = sorted({n for n, _ in runs})
    fig, axes = plt.subplots(1, len(ns), figsize=(3.6 * len(ns), 3.4), squeeze=False)
    for ax, n in zip(axes[0], ns, strict=True):
        for _, run in (x for x in runs if x[0] == n):
            rows = read_eval_csv(Path(run) / "eval.csv")
            ax.plot([r["timesteps"] / 1e6 for r in rows], [r["failure_pct"] for r in rows],
                    "o-", ms=3, label=f"{_label(Path(run))} (flown {trained[run]})")
        for name, style in (("selfish", "--"), ("reactive", "-."), ("coordinated", "-")):
            for coupling, colour in (("network_band", "k"), ("full_buffer", "tab:red")):
                got = [r["yardsticks"][name] for r in result["rows"] if r["n_uavs"] == n
                       and r["coupling"] == coupling and name in r["yardsticks"]]
                if got and any(trained[run] == coupling for m, run in runs if m == n):
                    ax.axhline(got[0], ls=style, color=colour, lw=1,
                               label=f"{name}, {coupling}")
        ax.set_title(f"N = {n}")
        ax.set_xlabel("slot-steps (millions)")
        ax.set_ylabel("% radio failures")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=6)
    fig.suptitle("CU learner during training (its evaluation episodes) against the yardsticks "
                 "(the study's episodes)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)  # closes it
    return True


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.multi_joint",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--threshold", default="T3")
    parser.add_argument("--band-policy", choices=STUDY_RULES, default="smart",
                        help="the rule of the yardsticks and of the runs flown")
    parser.add_argument("--n", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--episodes", type=int, nargs="+", default=None,
                        help="episodes per N, one per --n value (default: "
                             f"{DEFAULT_EPISODES})")
    parser.add_argument("--coupling", nargs="+", choices=COUPLINGS, default=list(COUPLINGS))
    parser.add_argument("--runs", nargs="*", default=[],
                        help="run directories, or folders of them, to fly beside the yardsticks")
    parser.add_argument("--out", default="results/multi-joint")
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--n-boot", type=int, default=2000)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--allow-unfinished", action="store_true",
                        help="fly runs that have not finished too (their rows say UNFINISHED)")
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.n):
        parser.error("--n values must be >= 1")
    episodes = None
    if args.episodes is not None:
        if len(args.episodes) != len(args.n) or min(args.episodes) < 1:
            parser.error("--episodes needs one count >= 1 per --n value")
        episodes = dict(zip(args.n, args.episodes, strict=True))
    try:
        result = study(args.scenario, args.n, episodes, args.runs, args.coupling,
                       args.threshold, args.n_boot, args.cache_dir, not args.no_progress,
                       log=lambda s: print(s, file=sys.stderr, flush=True),
                       allow_unfinished=args.allow_unfinished, band_policy=args.band_policy)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "rows.json", json.dumps(result, indent=1, default=float) + "\n")
    md = summary_markdown(result)
    atomic_write_text(out / "summary.md", md)
    figure(result, out / "failures_vs_n.png")
    curves = learning_curves(result, out / "learning_curves.png")
    print(md)
    print(f"written: {out / 'summary.md'}, {out / 'rows.json'}, {out / 'failures_vs_n.png'}"
          + (f", {out / 'learning_curves.png'}" if curves else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
