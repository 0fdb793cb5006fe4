"""The run folder of :func:`train.run.train`: where it is, what it holds, whether a run in it may
be continued, and its summary.

``runs/<name>/`` holds ``config.json`` (the TrainConfig), ``scenario.json``, ``meta.json``
(:func:`run_meta`: package version, git commit, library versions), ``model.zip`` (latest
checkpoint's model), ``best_model.zip`` (best greedy evaluation so far), ``eval.csv`` (every
evaluation, columns :data:`EVAL_FIELDS`), ``progress.csv`` and TensorBoard event files
(:mod:`train.logs`), ``checkpoints/<step>/`` (:mod:`train.checkpoint`: the two newest complete
checkpoints; :data:`PUBLISHED` are copied from the newest into the folder) and ``.lock`` while a
process trains in it (:meth:`train.checkpoint.RunDir.lock`). Every file is written atomically.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import multiuav
from multiuav.fileio import atomic_write_text
from train.checkpoint import Checkpoint, RunDir, read_eval_csv
from train.config import TrainConfig

__all__ = ["EVAL_FIELDS", "PUBLISHED", "prepare_run_folder", "run_directory", "run_meta",
           "saved_differences", "summary"]

#: The files of a checkpoint that are copied into the run folder after each checkpoint.
PUBLISHED = ("model.zip", "best_model.zip", "eval.csv")
#: The columns of a run's ``eval.csv``.
EVAL_FIELDS = ("timesteps", "arrival_rate", "failure_pct", "switches", "mean_steps",
               "episode_return", "n_agent_episodes", "wall_s", "exploration_rate")
#: What an attempt without a complete checkpoint may have left (a fresh start removes it).
_STALE = ("progress.csv", "eval.csv", "model.zip", "best_model.zip", "replay_buffer.pkl",
          "meta.json")


def run_directory(runs_dir: str | os.PathLike, name: str) -> Path:
    """``<runs_dir>/<name>``; a name that would leave ``runs_dir`` is rejected."""
    base = Path(runs_dir).resolve()
    path = (base / name).resolve()
    if path == base or base not in path.parents:
        raise ValueError(f"run name {name!r} must name a folder inside --runs-dir {runs_dir}")
    return Path(runs_dir) / name


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def run_meta() -> dict[str, Any]:
    """``meta.json``: package and library versions, git commit, start time."""
    # The train extra's versions, read when a run starts: this module imports without it.
    import stable_baselines3
    import supersuit
    import torch

    return {"multiuav": multiuav.__version__, "git_commit": _git_commit(),
            "python": platform.python_version(), "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "supersuit": getattr(supersuit, "__version__", "unknown"),
            "numpy": np.__version__, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def saved_differences(run_dir: Path, config: TrainConfig, scenario_json: str) -> list[str]:
    """How the run folder's config, scenario and package version differ from this run's."""
    out = []
    try:
        saved = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        saved = None
    if saved is not None and saved != config.to_dict():
        keys = sorted(k for k in set(saved) | set(config.to_dict())
                      if saved.get(k) != config.to_dict().get(k))
        out.append("its config.json differs from the given config ("
                   + ", ".join(f"{k}: {saved.get(k)!r} -> {config.to_dict().get(k)!r}"
                               for k in keys) + ")")
    try:
        if (run_dir / "scenario.json").read_text() != scenario_json:
            out.append("its scenario.json differs from the scenario the config gives now "
                       "(a preset or the scenario code changed)")
    except OSError:
        pass
    try:
        version = json.loads((run_dir / "meta.json").read_text()).get("multiuav")
    except (OSError, ValueError):
        version = multiuav.__version__
    if version != multiuav.__version__:
        out.append(f"it was trained with multiuav {version}, this is {multiuav.__version__}")
    return out


def prepare_run_folder(run: RunDir, config: TrainConfig, scenario_json: str, resume: bool,
                       force: bool) -> Checkpoint | None:
    """Make the locked run folder ready for ``config``; return its latest complete checkpoint
    (None: training starts from the beginning).

    A folder that holds a run is refused without ``resume``, and with it when
    :func:`saved_differences` finds any, unless ``force``. A fresh start removes what an
    attempt without checkpoint left (with a warning for its ``model.zip``). Then
    ``config.json`` and ``scenario.json`` are written, and ``meta.json`` on a fresh start, a
    forced resume or when it is missing."""
    run_dir = run.path
    checkpoint = run.latest()
    started_before = checkpoint is not None or any(
        (run_dir / name).is_file() for name in ("config.json", "model.zip"))
    if started_before and not resume:
        raise ValueError(f"run directory {run_dir} already holds a run; pass --resume to "
                         "continue it or choose another --name")
    if started_before:
        differences = saved_differences(run_dir, config, scenario_json)
        if differences and not force:
            raise ValueError(f"cannot resume {run_dir}: " + "; ".join(differences)
                             + " (use another --name, or --force to continue it anyway)")
    if checkpoint is None:  # a fresh start: remove what an attempt without checkpoint left
        if (run_dir / "model.zip").is_file():
            # stacklevel: the warning names the caller of train.run.train
            warnings.warn(f"run directory {run_dir} has a model.zip but no complete checkpoint "
                          "(killed before its first one, or an older run layout): training it "
                          "again from the start", stacklevel=4)
        for stale in _STALE:
            (run_dir / stale).unlink(missing_ok=True)
        for events in run_dir.glob("events.out.tfevents.*"):
            events.unlink()
    atomic_write_text(run_dir / "config.json", json.dumps(config.to_dict(), indent=1))
    atomic_write_text(run_dir / "scenario.json", scenario_json)
    if checkpoint is None or force or not (run_dir / "meta.json").exists():
        atomic_write_text(run_dir / "meta.json", json.dumps(run_meta(), indent=1))
    return checkpoint


def summary(run_dir: str | os.PathLike) -> str:
    """The final and the best greedy evaluation of a run and where their models are."""
    run_dir = Path(run_dir)
    rows = read_eval_csv(run_dir / "eval.csv")
    if not rows:
        return f"run {run_dir}: no evaluation yet"

    def line(row: dict) -> str:
        return (f"step {int(row['timesteps'])}: arrival {row['arrival_rate']:.3f}, radio "
                f"failures {row['failure_pct']:.2f} %, switches {row['switches']:.2f}, return "
                f"{row['episode_return']:.2f}")

    best = max(rows, key=lambda r: (r["arrival_rate"], r["episode_return"]))
    return "\n".join([f"run {run_dir} ({len(rows)} evaluations in {run_dir / 'eval.csv'})",
                      f"  final  {line(rows[-1])}  -> {run_dir / 'model.zip'}",
                      f"  best   {line(best)}  -> {run_dir / 'best_model.zip'}"])
