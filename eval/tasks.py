"""The grid's cell functions: evaluate a scripted baseline, or train a model and evaluate it.

Both write ``episodes.csv`` (one row per episode and agent:
:class:`multiuav.evaluation.EpisodeRecord`
plus ``method``, ``eval``, ``trained_n_uavs`` and ``coupling``) and ``steps.csv`` (the traced
episodes step by step) and return a small JSON summary (see :mod:`eval.grid`).

Spec of ``scripted_eval``::

    {"scenario": "paper", "overrides": {}, "band_policy": BLIND, "threshold": "T1",
     "n_uavs": 1, "obs_features": null, "seeds": [2000000, 100], "trace": 1, "method": "..."}

Spec of ``train_eval``::

    {"train": <TrainConfig dict>, "method": SMART,
     "evals": [{"name": "n4", "n_uavs": 4, "overrides": {}, "seeds": [2000000, 100],
                "trace": 1}]}

Spec of ``dyna_eval`` (the model-based learner, :mod:`train.dyna`)::

    {"dyna": <DynaConfig dict>, "method": "smart (model-based)",
     "evals": [{"name": "default", "seeds": [2000000, 100], "trace": 1}]}

Trained models are evaluated as they are at the end of training (``model.zip``; or, with
``"checkpoint": "best"`` in the spec, ``best_model.zip``), greedily, on the evaluation seeds of
the spec — by default 2 000 000 + i, disjoint from the seeds the training loop evaluates on
(1 000 000 + i, which pick ``best_model.zip``), so no model is selected on the episodes it is
scored on.
"""

from __future__ import annotations

import csv
import io
import os
import platform
import sys
import time
from pathlib import Path

import multiuav
from eval.grid import GridFailed, load_cell, run_grid
from eval.optimum import evaluate_optimum, method_name
from multiuav.config import BAND_NAMES, merge_overrides
from multiuav.evaluation import EpisodeRecord, rollout
from multiuav.fileio import atomic_write_text
from multiuav.physics.radiomap import cache_path, get_radio_map, radio_map_key
from multiuav.policies import ShortestPathPolicy
from multiuav.seeding import TRAINING_SEED_MIN
from multiuav.sim.band_rules import BLIND, SMART
from train.config import TrainConfig
from train.envs import make_env_fn
from train.policy import TrainedPolicy
from train.rundir import RUN_MANIFEST

__all__ = ["EVAL_SEED_BASE", "bound_eval", "collect", "dyna_eval", "optimum_eval", "read_csv",
           "run_cells", "run_manifest", "scripted_eval", "selfcheck_cell", "train_eval",
           "write_csv"]

EVAL_SEED_BASE = 2_000_000


def write_csv(path: Path, rows: list[dict]) -> None:
    """Atomic CSV of dict rows (the header is the first row's keys)."""
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def _parse(value: str):
    if value == "":
        return None
    if value in ("True", "False"):
        return value == "True"
    for cast in (int, float):
        try:
            return cast(value)
        except ValueError:
            pass
    return value


def read_csv(path: str | Path) -> list[dict]:
    """Rows written by :func:`write_csv`, typed back (ints, floats, bools; "" → None)."""
    with open(path, newline="") as fh:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _seeds(spec_seeds) -> range:
    base, n = (int(v) for v in spec_seeds)
    if n < 1 or base < 0 or base + n > TRAINING_SEED_MIN:
        raise ValueError(f"evaluation seeds [base, n] must give 1..2**32 seeds below "
                         f"TRAINING_SEED_MIN = 2**32, got {spec_seeds!r}")
    return range(base, base + n)


def _records(episodes, steps, scenario, method: str, eval_name: str, trained_n_uavs,
             trace_seeds=(), training_seed=None) -> tuple[list, list]:
    """Episode and step rows with the columns every cell adds (method, eval, threshold,
    trained_n_uavs, coupling); steps only of the ``trace_seeds`` episodes."""
    extra = {"method": method, "eval": eval_name, "threshold": scenario.threshold,
             "trained_n_uavs": trained_n_uavs, "coupling": scenario.network.coupling}
    rows = [{**r.as_dict(), **extra} for r in episodes]
    trace_seeds = set(trace_seeds)
    traced = [{**s.as_dict(), **extra, "training_seed": training_seed} for s in steps
              if s.episode_seed in trace_seeds]
    return rows, traced


def collect(results, name: str) -> list[dict]:
    """The rows of file ``name`` (``episodes.csv``, ``steps.csv``) of every successful cell;
    every cell function of this module writes both, so a cell whose record lists no ``name``
    is an error (a hand-edited ``result.json``), never a cell silently left out."""
    rows = []
    for r in results:
        if r.ok:
            if name not in r.result.get("files", []):
                raise ValueError(f"grid cell {r.cell.label or r.cell.key}: its result.json in "
                                 f"{r.directory} lists no {name}; remove that folder to "
                                 "recompute the cell")
            try:
                rows += read_csv(r.directory / name)
            except (OSError, ValueError, TypeError, csv.Error) as exc:
                raise ValueError(f"grid cell {r.cell.label or r.cell.key}: cannot read {name} "
                                 f"in {r.directory} ({exc}); remove that folder to recompute "
                                 "the cell") from exc
    return rows


def _cell_scenario(spec: dict):
    """The scenario a cell's spec runs on (scripted cells: ``scenario`` / ``overrides``;
    training cells: the training config's ``scenario`` / ``scenario_overrides``)."""
    train = spec.get("train") if isinstance(spec.get("train"), dict) else {}
    name = spec.get("scenario", train.get("scenario", "paper"))
    overrides = spec.get("overrides", train.get("scenario_overrides", {}))
    return multiuav.get_scenario(name, overrides)


def warm_radio_maps(cells, cache_dir, progress: bool = True) -> None:
    """Build, in this process and before any worker starts, each radio map that the cells still
    to compute need and that is not on disk yet, saying so; the workers then load it instead of
    each building it at once. Radio maps depend on the physics only, so one map usually serves
    the whole grid."""

    seen = set()
    for cell in cells:
        if load_cell(cache_dir, cell) is not None:
            continue
        scenario = _cell_scenario(cell.spec)
        key = radio_map_key(scenario)
        if key in seen or cache_path(scenario).exists():
            seen.add(key)
            continue
        seen.add(key)
        if progress:
            print(f"radio map of {scenario.name!r} ({key[:12]}): not cached, building it "
                  "first (seconds; once per physics setting)", file=sys.stderr, flush=True)
        started = time.perf_counter()
        get_radio_map(scenario, progress=progress)
        if progress:
            print(f"radio map built in {time.perf_counter() - started:.1f} s", file=sys.stderr,
                  flush=True)


def run_cells(cells, cache_dir, desc: str, **grid_kwargs):
    """Run (or load) a grid of these cells; raise :class:`eval.grid.GridFailed` if any cell
    failed; return ``(results, episode rows, step rows)``. Radio maps the grid needs are built
    first (:func:`warm_radio_maps`)."""

    warm_radio_maps(cells, cache_dir, progress=grid_kwargs.get("progress", True))
    results = run_grid(cells, cache_dir, desc=desc, **grid_kwargs)
    failed = [r for r in results if not r.ok]
    if failed:
        raise GridFailed(failed)
    return results, collect(results, "episodes.csv"), collect(results, "steps.csv")


def run_manifest(results, command: str, backend: str, workers, started: float,
                 grid_wall: float) -> dict:
    """The manifest entries every driver records: command, machine, backend, cell counts,
    compute and wall times (``started``: ``time.perf_counter()`` at the driver's start)."""
    return {
        "command": command,
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count()},
        "backend": backend, "workers": workers, "cells": len(results),
        "cells_cached": sum(r.status == "cached" for r in results),
        "cells_computed": sum(r.status == "done" for r in results),
        "compute_s_of_computed_cells": sum(r.wall_s for r in results if r.status == "done"),
        "grid_wall_s": grid_wall, "wall_s": time.perf_counter() - started,
    }


def scripted_eval(spec: dict, out_dir: Path) -> dict:
    """The shortest lattice path flown with ``spec["band_policy"]`` (no learning)."""

    started = time.perf_counter()
    features = spec.get("obs_features")
    overrides = spec.get("overrides", {})
    seeds = _seeds(spec.get("seeds", [EVAL_SEED_BASE, 100]))
    trace = int(spec.get("trace", 0))

    env = multiuav.parallel_env(spec.get("scenario", "paper"), n_uavs=int(spec.get("n_uavs", 1)),
                                band_policy=spec["band_policy"], threshold=spec.get("threshold"),
                                obs_features=tuple(features) if features else None, **overrides)
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    method = spec.get("method", f"shortest path, {spec['band_policy']}")
    episodes, steps = rollout(policy, lambda: env, seeds, policy_name=method, trace=trace > 0)
    rows, traced = _records(episodes, steps, env.scenario, method, spec.get("eval", "default"),
                            "", seeds[:trace])
    write_csv(out_dir / "episodes.csv", rows)
    write_csv(out_dir / "steps.csv", traced)
    return {"files": ["episodes.csv", "steps.csv"], "kind": "scripted", "method": method,
            "n_episode_rows": len(rows), "wall_s": time.perf_counter() - started}


def _fly_evals(policy, config: TrainConfig, evals, method: str, out_dir: Path) -> list[dict]:
    """Fly a trained ``policy`` greedily on every evaluation of a spec's ``evals`` (its
    ``n_uavs``, ``overrides``, ``seeds``, ``trace``; default: one on the training env) and write
    ``episodes.csv`` and ``steps.csv`` into ``out_dir``; return the episode rows."""
    rows, traced = [], []
    for ev in evals or [{"name": "default"}]:
        overrides = merge_overrides(config.scenario_overrides, ev.get("overrides", {}))
        eval_config = config.replace(n_uavs=int(ev.get("n_uavs", config.n_uavs)),
                                     scenario_overrides=overrides)
        env = make_env_fn(eval_config)()
        seeds = _seeds(ev.get("seeds", [EVAL_SEED_BASE, 100]))
        trace = int(ev.get("trace", 0))
        episodes, steps = rollout(policy, lambda env=env: env, seeds, policy_name=method,
                                  training_seed=config.seed, trace=trace > 0)
        r, t = _records(episodes, steps, env.scenario, method, ev.get("name", "default"),
                        config.n_uavs, seeds[:trace], config.seed)
        rows += r
        traced += t
    write_csv(out_dir / "episodes.csv", rows)
    write_csv(out_dir / "steps.csv", traced)
    return rows


def _keep(run_dir: Path, out_dir: Path, names: tuple[str, ...]) -> list[str]:
    """The files a training cell keeps: ``episodes.csv`` and ``steps.csv`` (:func:`_fly_evals`)
    and those of ``names`` the run folder holds, copied into ``out_dir``."""
    files = ["episodes.csv", "steps.csv"]
    for name in names:
        if (run_dir / name).is_file():
            (out_dir / name).write_bytes((run_dir / name).read_bytes())
            files.append(name)
    return files


def train_eval(spec: dict, out_dir: Path) -> dict:
    """Train ``spec["train"]`` (resuming a run left in ``out_dir``) and evaluate the final model
    on every entry of ``spec["evals"]``."""
    # train.run needs the train extra (torch, SB3): this module imports without it
    from train.run import train

    started = time.perf_counter()
    config = TrainConfig.from_dict(spec["train"])
    run_dir = train(config, runs_dir=out_dir / "runs", resume=True, progress=False)
    train_wall = time.perf_counter() - started
    policy = TrainedPolicy.load(run_dir, checkpoint=spec.get("checkpoint", "final"))
    method = spec.get("method", config.band_policy)
    rows = _fly_evals(policy, config, spec.get("evals"), method, out_dir)
    files = _keep(run_dir, out_dir, ("model.zip", "config.json", "scenario.json", "meta.json",
                                     "eval.csv"))
    return {"files": files, "kind": "train_eval", "method": method, "config": config.name,
            "seed": config.seed, "total_timesteps": config.total_timesteps,
            "n_episode_rows": len(rows), "train_wall_s": train_wall,
            "wall_s": time.perf_counter() - started}


def dyna_eval(spec: dict, out_dir: Path) -> dict:
    """Train the model-based learner ``spec["dyna"]`` (a killed attempt's unfinished run in
    ``out_dir`` is trained again from the start) and evaluate its final network like
    :func:`train_eval` (greedy, each evaluation's seeds)."""
    from train.dyna import DynaConfig, train_dyna

    started = time.perf_counter()
    config = DynaConfig.from_dict(spec["dyna"])
    run_dir = out_dir / "runs" / config.name
    if not (run_dir / RUN_MANIFEST).is_file():  # finished by an attempt that died afterwards
        run_dir = train_dyna(config, runs_dir=out_dir / "runs", progress=False)
    train_wall = time.perf_counter() - started
    tc = config.train_config()
    policy = TrainedPolicy.load(run_dir)
    method = spec.get("method", f"{tc.band_policy} (model-based)")
    rows = _fly_evals(policy, tc, spec.get("evals"), method, out_dir)
    files = _keep(run_dir, out_dir, ("dyna.json", "eval.csv"))
    return {"files": files, "kind": "dyna_eval", "method": method, "config": config.name,
            "seed": tc.seed, "measurements": config.measurements,
            "n_episode_rows": len(rows), "train_wall_s": train_wall,
            "wall_s": time.perf_counter() - started}


def bound_eval(spec: dict, out_dir: Path) -> dict:
    """A per-step lower bound on failures along the shortest path (one UAV only).

    Along each shortest-path trajectory the rates of both bands are known every step (with one
    UAV they do not depend on the band flown). A step fails for *every* band-switch method on
    that path exactly when both bands are below their thresholds, so that fraction is the least
    any band rule can reach there. The band rule ``first_fit`` (:mod:`multiuav.sim.band_rules`)
    reaches it with few switches: keep the current band while it meets its threshold, else take
    the other band if that one does; flown from sub-6. Spec as :func:`scripted_eval` (its
    ``band_policy`` is ignored).
    """

    started = time.perf_counter()
    if int(spec.get("n_uavs", 1)) != 1:
        raise ValueError("bound_eval is exact for one UAV only (with N > 1 the rates depend on "
                         "the other UAVs' bands)")
    env = multiuav.parallel_env(spec.get("scenario", "paper"), band_policy="first_fit",
                                threshold=spec.get("threshold"), **spec.get("overrides", {}))
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    mmwave = BAND_NAMES.index("mmwave")
    method = spec.get("method", "shortest path + per-step best band (bound)")
    key = f"{radio_map_key(env.scenario)[:12]}-{env.scenario.threshold}-bound"
    records = []
    for seed in _seeds(spec.get("seeds", [EVAL_SEED_BASE, 100])):
        obs, _ = env.reset(seed=seed, options={"band": {"uav_0": "sub6"}})
        steps, failures, switches, rate_sum, on_mmwave = 0, 0, 0, 0.0, 0
        while env.agents:
            actions, _ = policy.predict(obs["uav_0"][None])
            obs, _, _, _, infos = env.step({"uav_0": int(actions[0])})
            info = infos["uav_0"]
            switches += info["switched"]
            failures += info["failure"]
            rate_sum += info["rate_bps"]
            on_mmwave += info["band"] == mmwave
            steps += 1
        records.append(EpisodeRecord(
            scenario=env.scenario.name, scenario_key=key, policy=method, band_policy="bound",
            threshold=env.scenario.threshold, training_seed=None, episode_seed=seed,
            agent="uav_0", n_uavs=1, steps=steps, failures=failures, switches=switches,
            arrived=info["arrived"], episode_return=float("nan"), mean_rate_bps=rate_sum / steps,
            time_share_sub6=1 - on_mmwave / steps, time_share_mmwave=on_mmwave / steps,
            mean_cell_load=1.0))
    rows, _ = _records(records, [], env.scenario, method, spec.get("eval", "default"), "")
    write_csv(out_dir / "episodes.csv", rows)
    write_csv(out_dir / "steps.csv", [])
    return {"files": ["episodes.csv", "steps.csv"], "kind": "bound", "method": method,
            "n_episode_rows": len(rows), "wall_s": time.perf_counter() - started}


def optimum_eval(spec: dict, out_dir: Path) -> dict:
    """The exact one-UAV optimum of a band policy (MODEL §14, :mod:`eval.optimum`) flown on
    the evaluation seeds. Spec::

        {"scenario": "paper", "overrides": {}, "policy": SMART, "objective": "reward",
         "threshold": "T3", "seeds": [2000000, 100], "trace": 1, "method": "..."}

    ``method`` defaults to ``"<policy> optimum"`` (``" (failures)"`` appended for that
    objective); the solution is cached on disk (``multiuav.optimum.solve``)."""

    started = time.perf_counter()
    policy, objective = spec.get("policy", SMART), spec.get("objective", "reward")
    seeds = _seeds(spec.get("seeds", [EVAL_SEED_BASE, 100]))
    trace = int(spec.get("trace", 0))
    episodes, steps, info = evaluate_optimum(
        spec.get("scenario", "paper"), policy, spec.get("threshold"), objective, seeds,
        spec.get("overrides", {}), trace=trace > 0)
    method = spec.get("method", method_name(policy, objective))
    scenario = multiuav.get_scenario(spec.get("scenario", "paper"),
                                     merge_overrides(spec.get("overrides", {}),
                                                     {"threshold": episodes[0].threshold}))
    episodes = [type(r)(**{**r.as_dict(), "policy": method}) for r in episodes]
    steps = [type(s)(**{**s.as_dict(), "policy": method}) for s in steps]
    rows, traced = _records(episodes, steps, scenario, method, spec.get("eval", "default"), "",
                            seeds[:trace])
    write_csv(out_dir / "episodes.csv", rows)
    write_csv(out_dir / "steps.csv", traced)
    return {"files": ["episodes.csv", "steps.csv"], "kind": "optimum", "method": method,
            "n_episode_rows": len(rows), "expected_return": info["expected_return"],
            "solve": info["solve"], "wall_s": time.perf_counter() - started}


def selfcheck_cell(spec: dict, out_dir: Path) -> dict:
    """A cheap, deterministic cell for checking a backend (``python -m eval.grid`` runs it,
    :data:`eval.grid.SELFCHECK_CELL`): a scripted rollout on ``tiny``. ``spec["fail_first"]`` /
    ``spec["crash_first"]``: path of a marker file;
    the first attempt creates it and raises / kills its worker process (to exercise retries);
    ``spec["always_fail"]``: every attempt raises; ``spec["pid_file"]`` / ``spec["sleep_s"]``:
    write the worker's PID there / sleep first (to exercise locks and killed drivers)."""
    marker = spec.get("fail_first")
    if marker and not Path(marker).exists():
        Path(marker).write_text("failed once\n")
        raise RuntimeError(f"selfcheck: deliberate failure of the first attempt ({marker})")
    marker = spec.get("crash_first")
    if marker and not Path(marker).exists():
        Path(marker).write_text("crashed once\n")
        os._exit(3)  # the worker process dies without a word
    if spec.get("always_fail"):
        raise RuntimeError("selfcheck: deliberate failure")
    if spec.get("pid_file"):
        Path(spec["pid_file"]).write_text(str(os.getpid()))
    time.sleep(float(spec.get("sleep_s", 0.0)))
    return scripted_eval({"scenario": "tiny", "band_policy": spec.get("band_policy", BLIND),
                          "threshold": spec.get("threshold", "T1"),
                          "seeds": [spec.get("seed", 0), spec.get("episodes", 3)]}, out_dir)
