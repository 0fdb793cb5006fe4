"""The multi-UAV study: ``python -m eval.multi [--quick | --full]`` (MODEL §8).

On ``paper-multi`` (the paper city, a random start *and* destination per UAV) at threshold T3:

* **scaling**: parameter-shared Double DQN (smart / blind / optimal) trained at each
  N ∈ {1, 2, 4, 8, 16}, evaluated at its own N under both coupling modes of MODEL §8
  (``network_band``, the default it is trained in, and ``full_buffer``);
* **no-learning references**: the shortest lattice path with each band rule (blind, optimal,
  sub6 only, mmWave only) at every N and coupling;
* **transfer**: the models trained at N = 4 evaluated at every N;
* **neighbour features**: smart trained with the nearest UAVs' relative positions and bands and
  its last rate (``neighbours`` + ``rate``) vs without, at N ∈ {4, 8, 16}.

Observation sets (``multiuav.envs.codec``): ``base`` = position, band (smart only),
destination, offset; ``neighbours`` = base + rate + the 2 nearest flying UAVs (Δx, Δy, Δh, band,
present). Every result row carries its set in the ``method`` column (``smart+nbr``).

Per N: % radio failures, switches per episode, arrival rate, mean rate, Jain's fairness index of
the UAVs' mean rates (per episode, then averaged), the share of time on mmWave, and the
time-sharing load (UAVs per busy cell, from the traced episodes; per UAV: the mean number of UAVs
sharing its cell). Writes figures (metric vs N with 95 % CIs), ``summary.csv`` / ``summary.md``,
``cell_load.csv`` and ``manifest.json`` into ``--out``. Cells are cached like the reproduction's
(:mod:`eval.grid`), and the same command runs on Ray with ``--backend ray --address ...``.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import textwrap
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.grid import Cell, GridFailed, add_grid_arguments
from eval.metrics import (
    bootstrap_ci,
    cell_loads,
    episode_table,
    fmt_ci,
    group_by,
    summary_table,
)
from eval.tasks import EVAL_SEED_BASE, run_cells, run_manifest, write_csv
from multiuav.config import NetworkConfig
from multiuav.extras import missing_extra_message
from multiuav.fileio import atomic_write_text, cli_errors, save_figure
from multiuav.sim.band_rules import BLIND, OPTIMAL, PAPER_POLICIES, SMART, band_rule
from train.config import TrainConfig

__all__ = ["FEATURE_SETS", "STUDY_PROFILES", "StudyProfile", "build_cells", "main", "study"]

FEATURE_SETS = {
    "base": ["position", "band", "destination", "offset"],
    "neighbours": ["position", "band", "destination", "offset", "rate", "neighbours"],
}
COUPLINGS = NetworkConfig.COUPLINGS
SCRIPTED = (BLIND, OPTIMAL, "sub6", "mmwave")


@dataclass(frozen=True)
class StudyProfile:
    name: str
    n_values: tuple[int, ...]
    seeds: int
    timesteps: int
    eval_episodes: int
    trace_episodes: int
    transfer_from: int
    ablation_n: tuple[int, ...]
    scaled_n: tuple[int, ...] = ()  # also train with timesteps x N / transfer_from
    n_boot: int = 1000
    scenario: str = "paper-multi"
    threshold: str = "T3"

    @property
    def label(self) -> str:
        return (f"multi-UAV study ({self.name}): {self.scenario} {self.threshold}, "
                f"{self.seeds} seeds x {self.timesteps:,} slot-steps, "
                f"{self.eval_episodes} evaluation episodes per N")


STUDY_PROFILES = {
    "full": StudyProfile("full", (1, 2, 4, 8, 16), seeds=2, timesteps=150_000,
                         eval_episodes=100, trace_episodes=10, transfer_from=4,
                         ablation_n=(4, 8, 16), scaled_n=(8, 16)),
    "quick": StudyProfile("quick", (1, 4, 16), seeds=1, timesteps=40_000, eval_episodes=30,
                          trace_episodes=5, transfer_from=4, ablation_n=(4,)),
    "smoke": StudyProfile("smoke", (1, 2, 4), seeds=1, timesteps=400, eval_episodes=3,
                          trace_episodes=2, transfer_from=2, ablation_n=(2,), scaled_n=(4,),
                          n_boot=100, scenario="tiny"),
}


def _copies(n: int) -> int:
    """Env copies so that one vector step is >= 4 slot-steps."""
    return max(1, 4 // n)


def _features(name: str, band_policy: str) -> list[str]:
    observes_band = band_rule(band_policy).observes_band
    return [f for f in FEATURE_SETS[name] if f != "band" or observes_band]


def build_cells(p: StudyProfile) -> list[Cell]:
    base = TrainConfig.from_file("paper-multi_smart_n4")
    cells = []

    def evals(n: int, trained_n: int, seeds_base: int = EVAL_SEED_BASE) -> list[dict]:
        out = [{"name": f"n{n}_{c}", "n_uavs": n,
                "overrides": {"network": {"coupling": c}},
                "seeds": [seeds_base, p.eval_episodes], "trace": p.trace_episodes}
               for c in COUPLINGS]
        if n == trained_n == p.transfer_from:
            out += [{"name": f"n{m}_network_band", "n_uavs": m,
                     "overrides": {"network": {"coupling": "network_band"}},
                     "seeds": [seeds_base, p.eval_episodes], "trace": p.trace_episodes}
                    for m in p.n_values if m != n]
        return out

    def train_cell(method: str, band_policy: str, n: int, feature_set: str, seed: int,
                   factor: int = 1, target_factor: int = 1):
        steps = p.timesteps * factor
        config = base.replace(
            target_update_interval=base.target_update_interval * target_factor,
            name=f"multi_{method}_n{n}_s{seed}".replace(" ", "_").replace(",", ""),
            scenario=p.scenario,
            band_policy=band_policy, threshold=p.threshold, n_uavs=n, n_copies=_copies(n),
            obs_features=_features(feature_set, band_policy), seed=seed,
            total_timesteps=steps, eval_every=min(50_000 * factor, steps), n_eval_episodes=50,
            learning_starts=min(base.learning_starts, steps // 2))
        spec = {"train": config.to_dict(), "method": method, "evals": evals(n, n)}
        return Cell("eval.tasks:train_eval", spec, f"train {method} N={n} seed {seed}")

    for n in p.n_values:
        for method in PAPER_POLICIES:
            for seed in range(p.seeds):
                cells.append(train_cell(method, method, n, "base", seed))
        if n in p.ablation_n:
            for seed in range(p.seeds):
                cells.append(train_cell("smart+nbr", SMART, n, "neighbours", seed))
        if n in p.scaled_n:  # as many gradient updates as at N = transfer_from
            factor = max(1, n // p.transfer_from)
            for method in PAPER_POLICIES:
                for seed in range(p.seeds):
                    cells.append(train_cell(f"{method} ({factor}x steps)", method, n, "base",
                                            seed, factor))
                    # The target period is counted in slot-steps: at N UAVs per vector step it
                    # spans N / transfer_from times fewer gradient updates; scale it back.
                    cells.append(train_cell(f"{method} ({factor}x steps, {factor}x target)",
                                            method, n, "base", seed, factor, factor))
        for rule in SCRIPTED:
            for coupling in COUPLINGS:
                spec = {"scenario": p.scenario, "band_policy": rule, "threshold": p.threshold,
                        "n_uavs": n, "obs_features": _features("base", rule),
                        "overrides": {"network": {"coupling": coupling}},
                        "seeds": [EVAL_SEED_BASE, p.eval_episodes],
                        "trace": p.trace_episodes, "eval": f"n{n}_{coupling}",
                        "method": f"shortest path + {rule}"}
                cells.append(Cell("eval.tasks:scripted_eval", spec,
                                  f"scripted {rule} N={n} {coupling}"))
    return cells


# --------------------------------------------------------------------------- analysis


def _same_n(rows: list[dict]) -> list[dict]:
    """Rows of policies evaluated at the N they were trained at (and all scripted rows)."""
    return [r for r in rows if r["trained_n_uavs"] in (None, r["n_uavs"])]


def fairness_rows(episodes: list[dict], n_boot: int, by: Sequence[str]) -> list[dict]:
    """Mean Jain index per group (per-episode index, bootstrap over seeds and episodes)."""
    out = []
    for values, rows in group_by(episodes, by).items():
        est = bootstrap_ci(episode_table(rows), lambda c: float(np.mean(c["jain"])),
                           n_boot=n_boot)
        out.append({**dict(zip(by, values, strict=True)), "jain": est.value,
                    "jain_low": est.low, "jain_high": est.high})
    return out


def load_rows(steps: list[dict], by: Sequence[str]) -> list[dict]:
    """Per-cell load (:func:`eval.metrics.cell_loads`) of each group of step records."""
    return [{**dict(zip(by, values, strict=True)), **cell}
            for values, rows in group_by(steps, by).items() for cell in cell_loads(rows)]


def _n_of(step: dict) -> int:
    """N of a step record, from its evaluation name ``n<N>_<coupling>``."""
    return int(str(step["eval"]).split("_")[0][1:])


def _transfer_lines(summary: list[dict], transfer_from: int) -> list[dict]:
    """Per learned method: trained at each N vs trained at ``transfer_from`` (network_band)."""
    out = []
    for r in summary:
        if r["coupling"] != "network_band" or r["method"] not in PAPER_POLICIES:
            continue
        if r["trained_n_uavs"] == r["n_uavs"]:
            out.append({**r, "method": f"{r['method']} (trained at each N)"})
        if r["trained_n_uavs"] == transfer_from:
            out.append({**r, "method": f"{r['method']} (trained at N = {transfer_from})"})
    return out


def _budget_lines(summary: list[dict], p: StudyProfile) -> list[dict]:
    """Per learned method at its own N: the study's budget (the same slot-steps at every N), the
    same number of gradient updates as at N = transfer_from (``(kx steps)`` runs), and also the
    same target period in gradient updates (``(kx steps, kx target)``); below ``scaled_n`` all
    three are the same runs."""
    names = {"": f"{p.timesteps:,} slot-steps at every N",
             "steps)": "equal gradient updates",
             "target)": "equal gradient updates and target period"}
    out = []
    for r in _same_n(summary):
        if r["coupling"] != "network_band":
            continue
        method, _, scaled = r["method"].partition(" (")
        if method not in PAPER_POLICIES:
            continue
        kind = "" if not scaled else ("target)" if scaled.endswith("target)") else "steps)")
        kinds = [kind] if kind or r["n_uavs"] in p.scaled_n else list(names)
        out += [{**r, "method": f"{method}, {names[k]}"} for k in kinds]
    return out


def _markdown(summary: list[dict], p: StudyProfile) -> str:
    head = ("| method | trained N | N | coupling | % failures | switches | arrival | "
            "mean rate (Mbit/s) | Jain | mmWave share | UAVs / cell |")
    lines = [f"{p.label}; 95 % bootstrap CIs.", "", head, "|" + "---|" * 11]

    for r in sorted(summary, key=lambda r: (r["coupling"], r["method"], r["n_uavs"],
                                            repr(r["trained_n_uavs"]))):
        lines.append(f"| {r['method']} | {r['trained_n_uavs'] or '-'} | {r['n_uavs']} | "
                     f"{r['coupling']} | {fmt_ci(r, 'failure_pct')} | {fmt_ci(r, 'switches')} | "
                     f"{fmt_ci(r, 'arrival_rate', 2)} | {fmt_ci(r, 'mean_rate_bps', 2, 1e-6)} | "
                     f"{fmt_ci(r, 'jain', 3)} | {fmt_ci(r, 'time_share_mmwave', 2)} | "
                     f"{fmt_ci(r, 'mean_cell_load', 2)} |")
    return "\n".join(lines) + "\n"


PANELS = (("failure_pct", "% radio failures"), ("switches", "band switches / episode"),
          ("arrival_rate", "arrival rate"), ("mean_rate_bps", "mean rate (Mbit/s)"),
          ("jain", "Jain's index of UAV mean rates"), ("time_share_mmwave", "time on mmWave"),
          ("mean_cell_load", "UAVs sharing a UAV's cell"))


def fig_metrics_vs_n(summary: list[dict], methods: Sequence[str], title: str):
    """One panel per metric, a line with 95 % CI error bars per method (x: N, log scale)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    ns = sorted({r["n_uavs"] for r in summary})
    for ax, (metric, name) in zip(axes.flat, PANELS, strict=False):
        scale = 1e-6 if metric == "mean_rate_bps" else 1.0
        for method in methods:
            rows = sorted((r for r in summary if r["method"] == method and metric in r
                           and not np.isnan(r[metric])), key=lambda r: r["n_uavs"])
            if not rows:
                continue
            x = [r["n_uavs"] for r in rows]
            y = np.array([r[metric] for r in rows]) * scale
            err = np.array([[r[metric] - r[f"{metric}_low"] for r in rows],
                            [r[f"{metric}_high"] - r[metric] for r in rows]]) * scale
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=method)
        ax.set_xscale("log", base=2)
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.minorticks_off()
        ax.set(title=name, xlabel="UAVs N", ylabel=name)
        ax.grid(alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    axes.flat[-1].axis("off")
    axes.flat[-1].legend(handles, labels, loc="center", fontsize=9, title="policy")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def fig_cell_load(loads: list[dict], title: str):
    """Mean UAVs per busy cell (bars) for each N, one group per (DU, sector)."""
    import matplotlib.pyplot as plt

    ns = sorted({r["n_uavs"] for r in loads})
    cells = sorted({(r["du"], r["sector"]) for r in loads})
    fig, ax = plt.subplots(figsize=(11, 4), layout="constrained")
    width = 0.8 / max(len(ns), 1)
    x = np.arange(len(cells))
    for i, n in enumerate(ns):
        by_cell = {(r["du"], r["sector"]): r["mean_load"] for r in loads if r["n_uavs"] == n}
        ax.bar(x + (i - (len(ns) - 1) / 2) * width, [by_cell.get(c, 0.0) for c in cells],
               width, label=f"N = {n}")
    ax.set_xticks(x, [f"DU{d}/s{s}" for d, s in cells], rotation=90, fontsize=7)
    ax.set(title=title, xlabel="cell (DU / sector)", ylabel="mean UAVs served when busy")
    ax.grid(alpha=0.3, axis="y")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8)
    return fig


def study(p: StudyProfile, out: str | os.PathLike, cache_dir: str | os.PathLike,
          backend: str = "local", workers: int | None = None, address: str | None = None,
          progress: bool = True, command: str = "eval.multi.study() (Python API)") -> dict:
    started = time.perf_counter()
    cells = build_cells(p)
    results, episodes, steps = run_cells(cells, cache_dir, f"multi-UAV study ({p.name})",
                                         backend=backend, workers=workers, address=address,
                                         progress=progress)
    grid_wall = time.perf_counter() - started
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "episodes.csv", episodes)

    by = ("method", "trained_n_uavs", "n_uavs", "coupling")
    summary = summary_table(episodes, p.n_boot, by=by, extra={
        "mean_cell_load": lambda c: float(np.mean(c["mean_cell_load"]))})
    for row, fair in zip(summary, fairness_rows(episodes, p.n_boot, by), strict=True):
        row.update({k: fair[k] for k in ("jain", "jain_low", "jain_high")})
    write_csv(out / "summary.csv", summary)
    atomic_write_text(out / "summary.md", _markdown(summary, p))
    own = _same_n([{**s, "n_uavs": _n_of(s)} for s in steps if s["coupling"] == "network_band"])
    loads = load_rows(own, ("method", "n_uavs")) if own else []
    write_csv(out / "cell_load.csv", loads)

    written = []

    def figure(fig, name, rows):
        save_figure(fig, out / f"{name}.png")
        write_csv(out / f"{name}.csv", rows)
        written.append(name)

    methods = [SMART, BLIND, OPTIMAL, "shortest path + blind", "shortest path + optimal",
               "shortest path + sub6", "shortest path + mmwave"]
    for coupling in COUPLINGS:
        rows = [r for r in _same_n(summary) if r["coupling"] == coupling]
        figure(fig_metrics_vs_n(rows, methods, f"{p.label}; coupling {coupling}; each policy "
                                "trained at the N it is evaluated at"),
               f"multi_vs_n_{coupling}", rows)
    lines = _transfer_lines(summary, p.transfer_from)
    figure(fig_metrics_vs_n(lines, sorted({r["method"] for r in lines}),
                            f"{p.label}: models trained at N = {p.transfer_from} vs at each N "
                            "(network_band coupling)"), "multi_transfer", lines)
    if p.scaled_n:
        lines = _budget_lines(summary, p)
        figure(fig_metrics_vs_n(lines, sorted({r["method"] for r in lines}),
                                f"{p.label}: the same slot-steps at every N vs the same number "
                                f"of gradient updates as at N = {p.transfer_from}"),
               "multi_budget", lines)
    abl = [r for r in _same_n(summary) if r["coupling"] == "network_band"
           and r["method"] in (SMART, "smart+nbr")]
    figure(fig_metrics_vs_n(abl, [SMART, "smart+nbr"], f"{p.label}: smart with neighbour "
                            "and rate features (smart+nbr) vs base features"),
           "multi_neighbours", abl)
    if loads:
        figure(fig_cell_load([r for r in loads if r["method"] == SMART] or loads,
                             f"{p.label}: time-sharing load per cell (smart, network_band)"),
               "multi_cell_load", loads)
    manifest = {
        "profile": p.__dict__, "label": p.label, "feature_sets": FEATURE_SETS,
        **run_manifest(results, command, backend, workers, started, grid_wall),
        "figures": written,
    }
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1, default=list))
    return manifest


STUDY_PURPOSE = {
    "full": "`make study`: the numbers MULTIUAV.md reports",
    "quick": "a first look in well under an hour: fewer N, one seed, short trainings",
    "smoke": "the test suite: every code path in seconds on `tiny`; the numbers mean nothing",
}


def profiles_help() -> str:
    """The ``--help`` epilog: every study profile, from :data:`STUDY_PROFILES`."""
    lines = ["profiles (--profile NAME; --quick and --full are short for two of them):"]
    for name, p in STUDY_PROFILES.items():
        scaled = (f"; also trained with the budget scaled by N / {p.transfer_from} at N = "
                  f"{', '.join(map(str, p.scaled_n))}" if p.scaled_n else "")
        lines.append(f"  {name}: {STUDY_PURPOSE.get(name, '')}")
        n_values = ", ".join(map(str, p.n_values))
        lines.append(f"      {p.scenario} at {p.threshold}, N in {{{n_values}}}; "
                     f"{p.seeds} training seeds x {p.timesteps:,} slot-steps; "
                     f"{p.eval_episodes} evaluation episodes per N ({p.trace_episodes} traced); "
                     f"transfer from N = {p.transfer_from}; neighbour features at N = "
                     f"{', '.join(map(str, p.ablation_n))}{scaled}; {p.n_boot} bootstrap "
                     "resamples per CI")
    lines += ["", "Outputs (--out): metric-vs-N figures (PNG + CSV), summary.csv / summary.md, "
              "cell_load.csv, episodes.csv, manifest.json. Cells are cached in --cache like "
              "eval.reproduce's."]
    return "\n".join(textwrap.fill(line, 100, subsequent_indent="      " if line[:1] == " "
                                   else "") if line else line for line in lines)


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.multi",
        description=__doc__.split("\n")[0] + " Trains and evaluates parameter-shared DDQN and "
        "the no-learning references with N UAVs sharing the DUs, under both couplings, with "
        "transfer across N and neighbour features (details: the module docstring, "
        "MULTIUAV.md).", epilog=profiles_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_const", dest="profile", const="quick",
                      help="the quick profile")
    mode.add_argument("--full", action="store_const", dest="profile", const="full",
                      help="the full profile (the default; what make study runs)")
    mode.add_argument("--profile", choices=list(STUDY_PROFILES), dest="profile",
                      help="any profile by name (listed below)")
    parser.add_argument("--out", help="output folder (default results/multi-<profile>)")
    parser.add_argument("--cache", default="results/cache",
                        help="grid cache folder, shared with eval.reproduce (default "
                             "%(default)s)")
    add_grid_arguments(parser)
    args = parser.parse_args(argv)
    profile = STUDY_PROFILES[args.profile or "full"]
    out = args.out or f"results/multi-{profile.name}"
    message = missing_extra_message("train", "python -m eval.multi (its cells train DDQN)")
    if message is not None:
        print(f"error: {message}", file=sys.stderr)
        return 2
    try:
        command = " ".join(["python -m eval.multi",
                            *map(shlex.quote, sys.argv[1:] if argv is None else argv)])
        manifest = study(profile, out, args.cache, args.backend, args.workers, args.address,
                         not args.no_progress, command=command)
    except (GridFailed, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(Path(out, "summary.md").read_text())
    print(f"{manifest['cells']} cells ({manifest['cells_cached']} cached), "
          f"{manifest['wall_s']:.0f} s wall; figures and tables in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
