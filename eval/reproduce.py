"""Reproduce the paper's figures and claims: ``python -m eval.reproduce [--quick | --full]``.

The reproduction is a grid (:mod:`eval.grid`) of independent cells:

* the nine trainings (smart / blind / optimal × T1 / T2 / T3) × ``seeds`` training seeds, each
  evaluated greedily at the end on the evaluation seeds (:mod:`eval.tasks`);
* the no-learning references: the shortest lattice path flown with each band rule (blind,
  optimal, max_rate, sub6 only, mmWave only) at every threshold;
* with ``Profile.dyna`` (profile ``quick``): the model-based learner (:mod:`train.dyna`) of those
  band policies, one training seed, evaluated like the trainings (:func:`eval.tasks.dyna_eval`);
* with ``Profile.optima`` (profiles ``quick``, ``full``, ``investigate``): the exact one-UAV
  optimum of smart / blind / optimal (MODEL §14, :mod:`eval.optimum`) on the same evaluation
  episodes, and the optimality gap (learned − optimum, paired) as ``gap_*`` columns of the summary.

Every cell is cached under a key of what produced it, so re-running recomputes nothing that is
done and an interrupted run resumes (a training cell resumes from its last checkpoint). From the
records it writes into ``--out``: ``fig1a`` … ``fig2b`` and trajectory figures (PNG, each with
the CSV behind it), ``summary.csv`` / ``summary.md`` (every metric with a 95 % CI per method and
threshold), ``claims.md`` (each claim of MODEL §12 with its verdict and numbers), all records
(``episodes.csv``, ``steps.csv``) and ``manifest.json`` (profile, command, machine, wall time).

Profiles: ``quick`` (the default, what ``make run`` runs): 1 training seed × 50 000 slot-steps
(on the batched env backend: the same transitions, faster), the model-based learner at T3
(:data:`QUICK_DYNA`), 100 evaluation episodes — about 8 minutes on 2 cores, *reduced budgets*,
labelled as such on every figure; ``full`` (``make reproduce``): 3 seeds × 200 000 slot-steps
(the budget at which all nine paper configurations reach 100 % greedy arrival), 200 evaluation
episodes.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shlex
import sys
import textwrap
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from eval import figures
from eval.claims import RULE, Claim, ClaimData
from eval.claims import claims as measure_claims
from eval.grid import Cell, GridFailed, add_grid_arguments
from eval.metrics import (
    Estimate,
    add_gap_columns,
    fmt_ci,
    summary_table,
)
from eval.tasks import EVAL_SEED_BASE, run_cells, run_manifest, write_csv
from multiuav.config import PAPER_THRESHOLDS
from multiuav.extras import missing_extra_message
from multiuav.fileio import atomic_write_text, cli_errors, save_figure
from multiuav.physics.scene import scene_of
from multiuav.scenarios import get_scenario
from multiuav.sim.band_rules import BLIND, OPTIMAL, PAPER_POLICIES, SMART
from train.config import TrainConfig
from train.dyna.config import DynaConfig

__all__ = ["PROFILES", "Profile", "build_cells", "claims", "main", "reproduce"]

METHODS = PAPER_POLICIES
SCRIPTED = (BLIND, OPTIMAL, "max_rate", "sub6", "mmwave")
BOUND = "shortest path + per-step best band (bound)"  # eval.tasks.bound_eval
#: The model-based learner's method names (eval.tasks.dyna_eval).
MODEL_BASED = {p: f"{p} (model-based)" for p in METHODS}
#: Learned method -> its exact one-UAV optimum (eval.tasks.optimum_eval), for the gap columns.
OPTIMUM_OF = {SMART: "smart optimum", BLIND: "blind optimum", OPTIMAL: "optimal optimum",
              **{MODEL_BASED[p]: f"{p} optimum" for p in METHODS}}
# Variants of smart (method name -> changes to its training config), see REPRODUCTION.md.
INVESTIGATIONS = {
    "smart+rate": {"obs_features": ["position", "band", "rate"]},  # sees its last rate, as blind
    "smart 3x steps": {"timesteps_factor": 3, "thresholds": ["T3"]},  # 600 k slot-steps
    # The same, scored with the checkpoint the training loop picked on its own evaluation seeds
    # (1 000 000 + i; disjoint from the scoring seeds 2 000 000 + i): early stopping.
    "smart 3x steps, best checkpoint": {"timesteps_factor": 3, "thresholds": ["T3"],
                                        "checkpoint": "best"},
}


@dataclass(frozen=True)
class Profile:
    name: str
    seeds: int
    timesteps: int
    eval_episodes: int
    scripted_episodes: int
    eval_every: int
    n_boot: int = 2000
    reduced: bool = True
    investigations: tuple[str, ...] = ()
    optima: tuple[str, ...] = ()  # band policies whose exact optimum (MODEL §14) is a cell
    #: Band policies trained with the model-based learner (train.dyna, one training seed), at
    #: ``dyna_thresholds``, its shipped config ``dyna/paper_<policy>_<threshold>`` with
    #: ``dyna_settings[policy]`` changed (its budget).
    dyna: tuple[str, ...] = ()
    dyna_thresholds: tuple[str, ...] = ("T3",)
    #: The trainings' ``env_backend`` (None: the configs'). ``batched`` gives the same
    #: transitions as SuperSuit's bridge for the same seeds, 1.7x faster at 4 copies.
    env_backend: str | None = None
    dyna_settings: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        if not self.reduced:
            return f"{self.name}: {self.seeds} seeds x {self.timesteps:,} slot-steps"
        text = (f"{self.name.upper()} RUN, REDUCED BUDGET: {self.seeds} seeds x "
                f"{self.timesteps:,} slot-steps (paper scale: make reproduce)")
        if self.dyna:
            text += (f"; model-based learner {self.dyna_budgets()} measurements (full: make "
                     "reproduce-dyna)")
        return text

    def dyna_budgets(self) -> str:
        """The model-based learner's measurements per band policy, e.g. "smart 6,000,000"."""
        return ", ".join(f"{p} {self.dyna_settings.get(p, {}).get('measurements', 0):,}"
                         for p in self.dyna)


#: Seconds per cell on the 2-core machine (per slot-step for trainings, per gradient update for
#: the model-based learner), measured on ``paper``: the ETA's guess for a kind not timed yet.
HINT_S = {"train_eval": 5e-4, "scripted_eval": 3.0, "bound_eval": 2.0, "optimum_eval": 20.0,
          "dyna_eval": 0.012}
#: The model-based learner's budgets in ``make run``, per band policy: a fifth of smart's 30 M
#: measurements, a third of blind's and optimal's 3 M with half their updates per step (each
#: about 1.5 min on one core of the 2-core machine).
QUICK_DYNA = {
    SMART: {"measurements": 6_000_000, "replan_every": 2_000_000, "eval_every": 3_000_000,
            "polish_updates": 1_000},
    **{p: {"measurements": 1_000_000, "replan_every": 250_000, "eval_every": 500_000,
           "polish_updates": 800, "updates_per_step": 6} for p in (BLIND, OPTIMAL)},
}
#: ... and in the test suite's grid (seconds; the numbers mean nothing).
SMOKE_DYNA = {p: {"measurements": 1_280, "n_flights": 64, "eval_every": 640,
                  "replan_every": 640, "updates_per_step": 1, "polish_updates": 0,
                  "ddqn": {"n_eval_episodes": 2, "batch_size": 32, "net_arch": [32, 32]}}
              for p in METHODS}

PROFILES = {
    "quick": Profile("quick", seeds=1, timesteps=50_000, eval_episodes=100,
                     scripted_episodes=100, eval_every=50_000, optima=METHODS, dyna=METHODS,
                     dyna_settings=QUICK_DYNA, env_backend="batched", n_boot=1000),
    "full": Profile("full", seeds=3, timesteps=200_000, eval_episodes=200,
                    scripted_episodes=200, eval_every=25_000, reduced=False,
                    optima=METHODS),
    # The full run plus the trainings that look into why smart does not beat blind.
    "investigate": Profile("investigate", seeds=3, timesteps=200_000, eval_episodes=200,
                           scripted_episodes=200, eval_every=25_000, reduced=False,
                           investigations=tuple(INVESTIGATIONS), optima=METHODS),
    # For the test suite: every code path, seconds of work.
    "smoke": Profile("smoke", seeds=2, timesteps=600, eval_episodes=4, scripted_episodes=4,
                     eval_every=600, n_boot=200),
    # The smoke grid with the exact optima and their gap columns (tests).
    "smoke-optimum": Profile("smoke-optimum", seeds=1, timesteps=600, eval_episodes=4,
                             scripted_episodes=4, eval_every=600, n_boot=100, optima=METHODS,
                             dyna=METHODS, dyna_settings=SMOKE_DYNA),
}


def method_name(policy: str, scripted: bool) -> str:
    return f"shortest path + {policy}" if scripted else policy


def build_cells(profile: Profile, scenario: str = "paper",
                thresholds: Sequence[str] = ("T1", "T2", "T3"),
                methods: Sequence[str] = METHODS) -> list[Cell]:
    """The reproduction grid: trainings (method × threshold × seed) and scripted references."""

    cells = []
    variants = [(m, m, {}) for m in methods]
    variants += [(name, SMART, INVESTIGATIONS[name]) for name in profile.investigations]
    for method, policy, variant in variants:
        change = dict(variant)
        factor = change.pop("timesteps_factor", 1)
        only = change.pop("thresholds", None)
        checkpoint = change.pop("checkpoint", None)
        for threshold in thresholds:
            if only is not None and threshold not in only:
                continue
            base = TrainConfig.from_file(f"paper_{policy}_{threshold}")
            for seed in range(profile.seeds):
                steps = profile.timesteps * factor
                slug = method.replace(" ", "_").replace("+", "_")
                config = base.replace(
                    name=f"{scenario}_{slug}_{threshold}_s{seed}", scenario=scenario,
                    seed=seed, total_timesteps=steps,
                    eval_every=min(profile.eval_every, steps),
                    learning_starts=min(base.learning_starts, steps // 2), **change)
                if profile.env_backend is not None:
                    config = config.replace(env_backend=profile.env_backend)
                spec = {"train": config.to_dict(), "method": method,
                        "evals": [{"name": "default", "seeds": [EVAL_SEED_BASE,
                                                                 profile.eval_episodes],
                                   "trace": 1}]}
                if checkpoint is not None:
                    spec["checkpoint"] = checkpoint
                cells.append(Cell("eval.tasks:train_eval", spec,
                                  f"train {method} {threshold} seed {seed}",
                                  hint_s=HINT_S["train_eval"] * steps))
    for policy in SCRIPTED:
        for threshold in thresholds:
            spec = {"scenario": scenario, "band_policy": policy, "threshold": threshold,
                    "seeds": [EVAL_SEED_BASE, profile.scripted_episodes], "trace": 1,
                    "method": method_name(policy, True)}
            cells.append(Cell("eval.tasks:scripted_eval", spec,
                              f"scripted {policy} {threshold}", hint_s=HINT_S["scripted_eval"]))
    for threshold in thresholds:
        spec = {"scenario": scenario, "threshold": threshold,
                "seeds": [EVAL_SEED_BASE, profile.scripted_episodes], "method": BOUND}
        cells.append(Cell("eval.tasks:bound_eval", spec, f"bound {threshold}",
                          hint_s=HINT_S["bound_eval"]))
    for policy in profile.dyna:
        for threshold in profile.dyna_thresholds:
            if threshold not in thresholds:
                continue
            settings = dict(profile.dyna_settings.get(policy, {}))
            ddqn = {"scenario": scenario, "seed": 0, **settings.pop("ddqn", {})}
            base = DynaConfig.from_file(f"dyna/paper_{policy}_{threshold}")
            config = base.replace(name=f"{scenario}_dyna_{policy}_{threshold}", **settings,
                                  ddqn=ddqn)
            spec = {"dyna": config.to_dict(), "method": MODEL_BASED[policy],
                    "evals": [{"name": "default", "seeds": [EVAL_SEED_BASE,
                                                             profile.eval_episodes],
                               "trace": 1}]}
            cells.append(Cell("eval.tasks:dyna_eval", spec, f"model-based {policy} {threshold}",
                              hint_s=HINT_S["dyna_eval"] * config.total_updates))
    for policy in profile.optima:  # on the learned methods' evaluation episodes (paired gap)
        for threshold in thresholds:
            spec = {"scenario": scenario, "policy": policy, "threshold": threshold,
                    "seeds": [EVAL_SEED_BASE, profile.eval_episodes], "trace": 1,
                    "method": OPTIMUM_OF[policy]}
            cells.append(Cell("eval.tasks:optimum_eval", spec, f"optimum {policy} {threshold}",
                              hint_s=HINT_S["optimum_eval"]))
    return cells


# --------------------------------------------------------------------------- tables


def gap_markdown(rows: list[dict]) -> str:
    """Each learned method against its exact optimum (empty when there are none): the ratio of
    their % radio failures and the gap (learned − optimum, in points and in return)."""
    optimum = {(r["method"], r["threshold"]): r for r in rows}
    rows = [r for r in rows if not np.isnan(r.get("gap_failure_pct", np.nan))]
    if not rows:
        return ""
    lines = ["", "Against the exact one-UAV optimum (MODEL §14), on the same evaluation episodes: "
             "ratio = learned % radio failures / the optimum's; gap = learned − optimum, paired, "
             "with 95 % bootstrap CIs. The return is the paper's (λ1, λ2, λ3 terms: time, rate, "
             "switch), without the training-only progress / arrival terms.",
             "",
             "| method | threshold | optimum | % radio failures: learned / optimum | ratio | "
             "gap (points) | gap return |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        ref = optimum.get((OPTIMUM_OF[r["method"]], r["threshold"]))
        pct, ref_pct = r["failure_pct"], ref["failure_pct"] if ref else np.nan
        ratio = pct / ref_pct if ref_pct > 0 else np.nan
        lines.append(f"| {r['method']} | {r['threshold']} | {OPTIMUM_OF[r['method']]} | "
                     f"{pct:.2f} / {ref_pct:.2f} | {ratio:.2f}× | "
                     f"{fmt_ci(r, 'gap_failure_pct')} | {fmt_ci(r, 'gap_return', 2)} |")
    return "\n".join(lines) + "\n"


def summary_markdown(rows: list[dict], label: str) -> str:
    head = ("| method | threshold | seeds × episodes | % radio failures | switches / episode | "
            "arrival | mission steps | mean rate (Mbit/s) | mmWave share |")
    lines = [f"Summary ({label}); 95 % bootstrap CIs over training seeds and episodes.", "",
             head, "|" + "---|" * 9]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['threshold']} | {r['training_seeds']} × {r['episodes']} | "
            f"{fmt_ci(r, 'failure_pct')} | {fmt_ci(r, 'switches')} | "
            f"{fmt_ci(r, 'arrival_rate', 2)} | {fmt_ci(r, 'mission_steps')} | "
            f"{fmt_ci(r, 'mean_rate_bps', 2, 1e-6)} | {fmt_ci(r, 'time_share_mmwave', 2)} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- claims


def claims(episodes: list[dict], steps: list[dict], n_boot: int = 2000,
           thresholds: Sequence[str] = ("T1", "T2", "T3")) -> list[Claim]:
    """Each claim of MODEL §12 (:data:`eval.claims.CLAIMS`) measured on this study's records."""
    reference = {*METHODS, *(method_name(p, True) for p in SCRIPTED), BOUND}
    return measure_claims(ClaimData(
        episodes, steps, thresholds, n_boot, scripted_name=lambda p: method_name(p, True),
        bound_method=BOUND, reference_methods=frozenset(reference)))


def _legend() -> list[str]:
    def rate(bps):
        return f"{bps / 1e6:g} Mbit/s" if bps >= 1e6 else f"{bps / 1e3:g} kbit/s"

    thresholds = "; ".join(f"{t.name} = {rate(t.sub6_bps)} (sub-6) / {rate(t.mmwave_bps)} "
                           "(mmWave)" for t in PAPER_THRESHOLDS)
    return [
        "- **What is tested**: the claims the paper (Fontanesi, Zhu, Ahmadi, VTC 2021-Fall) "
        "makes with its figures, as listed in docs/MODEL.md §12, on the `paper` scenario with "
        "one UAV.",
        f"- **Thresholds** (a step is a *radio failure* when its rate is below the threshold of "
        f"the band in use): {thresholds}.",
        "- **Methods**: `smart`: Double DQN that chooses each move and whether to switch band, "
        "observing position and band; `blind`: Double DQN that chooses the moves, the band "
        "switching in the step after each failure; `optimal`: Double DQN trajectory with the "
        "band picked each step by the oracle of docs/MODEL.md §10 (it knows both bands' "
        "instantaneous rates at the new position); `shortest path + <rule>`: no learning, the "
        "shortest lattice path flown with that band rule (`sub6` / `mmwave`: one band, never "
        "switching); `… (bound)`: the shortest path with, each step, a band that meets its "
        "threshold whenever one does (the fewest failures any band rule reaches on that path).",
        "- **Metrics**: % radio failures = failure steps / steps of an episode (in points when "
        "differenced); switches per episode; arrival = share of episodes reaching the "
        "destination.",
        f"- **Verdict rule**: {RULE}",
    ]


def claims_markdown(found: list[Claim], label: str) -> str:
    lines = [f"# Claims of the paper, measured ({label})", "", *_legend(), "",
             "| figure | claim | verdict | evidence (95 % CIs) |", "|---|---|---|---|"]
    lines += [f"| {c.figure} | {c.text} | **{c.verdict}** | {c.evidence} |" for c in found]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- figures


@dataclass(frozen=True)
class FigureData:
    """What the figures are drawn from: episode and step records, the summary rows (one per
    method and threshold, with CI columns), the scenario preset and the thresholds."""

    episodes: list[dict]
    steps: list[dict]
    summary: list[dict]
    scenario_name: str
    thresholds: Sequence[str]

    @functools.cached_property
    def by(self) -> dict[tuple[str, str], dict]:
        """The summary rows by (method, threshold)."""
        return {(r["method"], r["threshold"]): r for r in self.summary}


def _est(row: dict, metric: str) -> Estimate:
    return Estimate(row[metric], row[f"{metric}_low"], row[f"{metric}_high"], 0)


def _fig1a(d: FigureData):
    """Fig. 1a: the first traced scripted-blind episode at the lowest threshold."""

    thresholds = d.thresholds
    trace = [s for s in d.steps if s["method"] == method_name(BLIND, True)
             and s["threshold"] == thresholds[0]]
    if trace:
        first = (trace[0]["episode_seed"], trace[0]["agent"])
        trace = [s for s in trace if (s["episode_seed"], s["agent"]) == first]
        sc = get_scenario(d.scenario_name, {"threshold": thresholds[0]})
        sub6, mmw = sc.threshold_bps
        yield figures.fig1a_rates_along_trajectory(
            trace, {"sub6": sub6, "mmwave": mmw},
            title=f"Fig. 1a: both bands' rate along one trajectory (episode {first[0]}, "
                  f"thresholds {thresholds[0]})"), "fig1a_rates", trace


def _fig1b(d: FigureData):
    """Fig. 1b: % failures of the one-band rules against the threshold."""

    by = d.by
    table = {band: {t: _est(by[(method_name(band, True), t)], "failure_pct")
                    for t in d.thresholds if (method_name(band, True), t) in by}
             for band in ("sub6", "mmwave")}
    if all(table.values()):
        yield (figures.fig1b_single_band_failures(table), "fig1b_single_band",
               [r for r in d.summary if r["method"] in (method_name("sub6", True),
                                                         method_name("mmwave", True))])


def _fig2a(d: FigureData):
    """Fig. 2a: % failures of every method (learned, variants, references) per threshold."""

    by, thresholds = d.by, d.thresholds
    scripted = {method_name(p, True) for p in SCRIPTED} | {BOUND}
    variants = sorted({r["method"] for r in d.summary} - set(METHODS) - scripted)
    methods = [m for m in (*METHODS, *variants, method_name(BLIND, True),
                           method_name(OPTIMAL, True), BOUND)
               if all((m, t) in by for t in thresholds)]
    if methods:
        yield (figures.fig2a_failures_by_method(
            {m: {t: _est(by[(m, t)], "failure_pct") for t in thresholds} for m in methods}),
            "fig2a_failures", [r for r in d.summary if r["method"] in methods])


def _fig2b(d: FigureData):
    """Fig. 2b: CDF of switches per episode, smart and blind, lowest and highest threshold."""

    cdf_rows = [r for r in d.episodes if r["method"] in (SMART, BLIND)
                and r["threshold"] in (d.thresholds[0], d.thresholds[-1])]
    if cdf_rows:
        yield (figures.fig2b_switch_cdf(cdf_rows, group_by=("method", "threshold")),
               "fig2b_switch_cdf", cdf_rows)


def _trajectories(d: FigureData):
    """One traced episode of smart, blind and optimal per threshold over the city heights."""

    scenario = get_scenario(d.scenario_name)
    city = scene_of(scenario).city
    res = max(scenario.area.x_max_m / 500.0, 1.0)
    gx, gy = np.meshgrid(np.arange(0, scenario.area.x_max_m + res, res),
                         np.arange(0, scenario.area.y_max_m + res, res))
    heights = city.height_at(gx, gy)
    extent = [0.0, scenario.area.x_max_m, 0.0, scenario.area.y_max_m]
    for t in d.thresholds:
        chosen = []
        for method in PAPER_POLICIES:
            rows = [s for s in d.steps if s["method"] == method and s["threshold"] == t]
            if rows:
                key = (rows[0]["training_seed"], rows[0]["episode_seed"])
                chosen += [s for s in rows if (s["training_seed"], s["episode_seed"]) == key]
        if chosen:
            yield (figures.fig_trajectories(chosen, heights, extent, title=f"{t}"),
                   f"trajectories_{t}", chosen)


#: Every figure: a function of the :class:`FigureData` yielding (figure, name, rows) for each
#: file it draws (none when its records are missing), in the order they are written.
FIGURES = (_fig1a, _fig1b, _fig2a, _fig2b, _trajectories)


def write_figures(episodes: list[dict], steps: list[dict], summary: list[dict], out: Path,
                  label: str, scenario_name: str, thresholds: Sequence[str]) -> list[str]:
    """Draw every figure of :data:`FIGURES` into ``out`` (``<name>.png`` and the rows behind it
    as ``<name>.csv``); returns the names written."""
    data = FigureData(episodes, steps, summary, scenario_name, thresholds)
    written = []
    for draw in FIGURES:
        for fig, name, rows in draw(data):
            # Placed by the figure's constrained layout, above the axes titles; left-aligned so
            # that a legend outside the axes (upper right) never hides it.
            fig.suptitle(label, x=0.01, ha="left", fontsize=8,
                         color="firebrick" if "REDUCED" in label else "black")
            save_figure(fig, out / f"{name}.png")
            write_csv(out / f"{name}.csv", rows)
            written.append(name)
    return written


# --------------------------------------------------------------------------- driver


def reproduce(profile: Profile, out: str | os.PathLike, cache_dir: str | os.PathLike,
              scenario: str = "paper", backend: str = "local", workers: int | None = None,
              address: str | None = None, progress: bool = True,
              thresholds: Sequence[str] = ("T1", "T2", "T3"),
              command: str = "eval.reproduce.reproduce() (Python API)") -> dict:
    """Run (or load) the grid and write every figure and table; returns the manifest."""
    started = time.perf_counter()
    cells = build_cells(profile, scenario, thresholds)
    results, episodes, steps = run_cells(cells, cache_dir, f"reproduce ({profile.name})",
                                         backend=backend, workers=workers, address=address,
                                         progress=progress)
    grid_wall = time.perf_counter() - started
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "episodes.csv", episodes)
    write_csv(out / "steps.csv", steps)
    summary = summary_table(episodes, profile.n_boot)
    if profile.optima:
        summary = add_gap_columns(summary, episodes, OPTIMUM_OF, n_boot=profile.n_boot)
    write_csv(out / "summary.csv", summary)
    atomic_write_text(out / "summary.md", summary_markdown(summary, profile.label)
                      + gap_markdown(summary))
    found = claims(episodes, steps, profile.n_boot, thresholds)
    atomic_write_text(out / "claims.md", claims_markdown(found, profile.label))
    figures = write_figures(episodes, steps, summary, out, profile.label, scenario, thresholds)
    manifest = {
        "profile": profile.__dict__, "label": profile.label, "scenario": scenario,
        **run_manifest(results, command, backend, workers, started, grid_wall),
        "figures": figures, "claims": [c.__dict__ for c in found],
        "keys": {c.label: c.key for c in cells},
    }
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1))
    return manifest


#: What each profile is for (``--help``).
PROFILE_PURPOSE = {
    "quick": "`make run`: every figure, table and claim in minutes; REDUCED BUDGET (labelled so "
             "on every output)",
    "full": "`make reproduce`: paper scale, the numbers REPRODUCTION.md reports",
    "investigate": "full + the smart variants that look into why smart does not beat blind "
                   f"({'; '.join(repr(name) for name in INVESTIGATIONS)})",
    "smoke": "the test suite: every code path in seconds; the numbers mean nothing",
    "smoke-optimum": "the test suite: the smoke grid with the exact optima and their gap "
                     "columns; the numbers mean nothing",
}


def profiles_help() -> str:
    """The ``--help`` epilog: every profile's purpose and budgets, from :data:`PROFILES`."""
    lines = ["profiles (--profile NAME; --quick and --full are short for two of them):"]
    for name, p in PROFILES.items():
        lines.append(f"  {name}: {PROFILE_PURPOSE.get(name, '')}")
        lines.append(f"      {p.seeds} training seeds x {p.timesteps:,} slot-steps per training "
                     f"(9 configurations: smart / blind / optimal x T1-T3), learning curve every "
                     f"{p.eval_every:,}; {p.eval_episodes} evaluation episodes per trained model, "
                     f"{p.scripted_episodes} per scripted reference; {p.n_boot} bootstrap "
                     "resamples per CI"
                     + (f"; the model-based learner (train.dyna) at "
                        f"{' / '.join(p.dyna_thresholds)}: {p.dyna_budgets()} measurements"
                        if p.dyna else ""))
    lines += ["", "Outputs (--out): fig1a ... fig2b and trajectory figures (PNG + the CSV "
              "behind each), summary.csv / summary.md, claims.md, episodes.csv, steps.csv, "
              "manifest.json. Cells are cached in --cache: a re-run recomputes nothing that is "
              "done, an interrupted training resumes."]
    return "\n".join(textwrap.fill(line, 100, subsequent_indent="      " if line[:1] == " "
                                   else "") if line else line for line in lines)


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.reproduce",
        description=__doc__.split("\n")[0] + " Trains the paper's nine configurations, "
        "evaluates them and the no-learning references on common evaluation episodes, and "
        "writes every figure of the paper, a summary table and a verdict on each claim.",
        epilog=profiles_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_const", dest="profile", const="quick",
                      help="the quick profile (the default; what make run runs)")
    mode.add_argument("--full", action="store_const", dest="profile", const="full",
                      help="the full profile, paper scale (what make reproduce runs)")
    mode.add_argument("--profile", choices=list(PROFILES), dest="profile",
                      help="any profile by name (listed below)")
    parser.add_argument("--seeds", type=int,
                        help="training seeds per configuration, instead of the profile's")
    parser.add_argument("--out", help="output folder (default results/reproduce-<profile>)")
    parser.add_argument("--cache", default="results/cache",
                        help="grid cache folder, shared by every profile and eval.multi "
                             "(default %(default)s)")
    parser.add_argument("--scenario", default="paper",
                        help="scenario preset to train and evaluate on (default %(default)s)")
    add_grid_arguments(parser)
    args = parser.parse_args(argv)
    profile = PROFILES[args.profile or "quick"]
    if args.seeds is not None:
        if args.seeds < 1:
            parser.error(f"--seeds must be >= 1, got {args.seeds}")
        profile = replace(profile, seeds=args.seeds)
    out = args.out or f"results/reproduce-{profile.name}"
    message = missing_extra_message("train", "python -m eval.reproduce (its cells train DDQN)")
    if message is not None:
        print(f"error: {message}", file=sys.stderr)
        return 2
    try:
        command = " ".join(["python -m eval.reproduce",
                            *map(shlex.quote, sys.argv[1:] if argv is None else argv)])
        manifest = reproduce(profile, out, args.cache, args.scenario, args.backend,
                             args.workers, args.address, not args.no_progress, command=command)
    except (GridFailed, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(Path(out, "summary.md").read_text())
    print(Path(out, "claims.md").read_text())
    print(f"{manifest['cells']} cells ({manifest['cells_cached']} cached), "
          f"{manifest['wall_s']:.0f} s wall; figures and tables in {out}/")
    if profile.reduced:
        full = PROFILES["full"]
        print(f"These are reduced budgets. The full runs: make reproduce (the paper's Double DQN, "
              f"{full.seeds} seeds x {full.timesteps:,} slot-steps), make reproduce-dyna (the "
              "model-based learner's shipped configs); their results are in REPRODUCTION.md.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
