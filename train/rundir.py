"""The run folder of :func:`train.run.train`: where it is, what it holds, whether a run in it may
be continued, and its summary.

``runs/<name>/`` holds ``config.json`` (the TrainConfig), ``scenario.json``, ``meta.json``
(:func:`run_meta`: package version, git commit, library versions), ``model.zip`` (latest
checkpoint's model), ``best_model.zip`` (best greedy evaluation so far), ``eval.csv`` (every
evaluation, columns :data:`EVAL_FIELDS`), ``progress.csv`` and TensorBoard event files
(:mod:`train.logs`), ``checkpoints/<step>/`` (:mod:`train.checkpoint`: the two newest complete
checkpoints; :data:`PUBLISHED` are copied from the newest into the folder) and ``.lock`` while a
process trains in it (:meth:`train.checkpoint.RunDir.lock`). Every file is written atomically.

**The run-folder protocol**, shared by every learner (``train``, ``train.dyna``, ``train.cu``,
``train.tabular``): the folder is locked while a process trains in it; ``manifest.json``
(:data:`RUN_MANIFEST`) is written last, when the run has finished, and records the size and
sha256 of each of the run's files (:func:`finish_run`); a folder without it holds an
unfinished run (still training, killed, or written before the manifest existed). Evaluation
tools refuse an unfinished or altered run (:func:`check_finished`) unless told
``--allow-unfinished``, and then say so. An unfinished run is resumed (``train --resume``) or
restarted from the start (the model-based learners, :func:`prepare_learner_folder`) under its
name; a config that differs from the folder's is refused, with what differs.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import multiuav
from multiuav.fileio import (
    LockedError,
    atomic_write_text,
    check_files,
    file_record,
    remove_stale_temps,
)
from train.checkpoint import Checkpoint, RunDir, read_eval_csv
from train.config import TrainConfig

__all__ = ["EVAL_FIELDS", "PUBLISHED", "RUN_MANIFEST", "UnfinishedRunError", "changed_fields",
           "check_finished", "finish_run", "prepare_learner_folder", "prepare_run_folder",
           "run_directory", "run_meta", "run_problem", "saved_differences", "summary",
           "train_in_folder"]

#: The files of a checkpoint that are copied into the run folder after each checkpoint.
PUBLISHED = ("model.zip", "best_model.zip", "eval.csv")
#: The columns of a run's ``eval.csv``.
EVAL_FIELDS = ("timesteps", "arrival_rate", "failure_pct", "switches", "mean_steps",
               "episode_return", "n_agent_episodes", "wall_s", "exploration_rate")
#: What an attempt without a complete checkpoint may have left (a fresh start removes it).
_STALE = ("progress.csv", "eval.csv", "model.zip", "best_model.zip", "replay_buffer.pkl",
          "meta.json")
#: The files of a finished ``train`` run that its manifest records.
TRAIN_FILES = ("config.json", "scenario.json", "model.zip", "best_model.zip", "eval.csv")
#: Written last into a finished run folder: its files' sizes and sha256.
RUN_MANIFEST = "manifest.json"
RUN_MANIFEST_FORMAT = 1


class UnfinishedRunError(ValueError):
    """A run folder whose run has not finished (or whose files changed since) was to be
    scored; the message names the folder and what is wrong."""


def finish_run(run_dir: str | os.PathLike, kind: str, files: tuple[str, ...]) -> None:
    """Mark the run in ``run_dir`` finished: write :data:`RUN_MANIFEST` (last, atomically)
    with the size and sha256 of each of ``files`` that exists. ``kind``: the learner."""
    run_dir = Path(run_dir)
    records = {name: file_record(run_dir / name) for name in files
               if (run_dir / name).is_file()}
    manifest = {"format": RUN_MANIFEST_FORMAT, "kind": kind, "finished": True,
                "files": records}
    atomic_write_text(run_dir / RUN_MANIFEST, json.dumps(manifest, indent=1))


def run_problem(run_dir: str | os.PathLike) -> str | None:
    """Why the run in ``run_dir`` cannot be scored as finished, or None: no manifest (not
    finished), an unreadable one, or files that differ from what it recorded."""
    run_dir = Path(run_dir)
    path = run_dir / RUN_MANIFEST
    if not path.is_file():
        return (f"the run has not finished (no {RUN_MANIFEST}: it is still training, was "
                "killed, or was written by an older multiuav)")
    try:
        manifest = json.loads(path.read_text())
        if not isinstance(manifest, dict) or manifest.get("format") != RUN_MANIFEST_FORMAT \
                or manifest.get("finished") is not True:
            raise ValueError("not a run manifest of this multiuav")
        records = manifest["files"]
        if not isinstance(records, dict) or not all(isinstance(r, dict)
                                                    for r in records.values()):
            raise ValueError("its files entry is not a mapping of file records")
    except (OSError, ValueError, KeyError) as exc:
        return f"its {RUN_MANIFEST} is unreadable ({exc})"
    problems = check_files(run_dir, records)
    if problems:
        return "its files changed since it finished (" + "; ".join(problems) + ")"
    return None


def check_finished(run_dir: str | os.PathLike, allow_unfinished: bool = False) -> str | None:
    """Refuse to score an unfinished (or altered) run: :class:`UnfinishedRunError` naming the
    folder and :func:`run_problem`. With ``allow_unfinished`` return a warning line instead
    (printed to stderr here; tools put it beside their numbers), or None for a finished run."""
    problem = run_problem(run_dir)
    if problem is None:
        return None
    if not allow_unfinished:
        raise UnfinishedRunError(f"{run_dir}: {problem}; finish it, or pass "
                                 "--allow-unfinished to score it as it is")
    warning = f"{run_dir}: scored UNFINISHED: {problem}"
    print(f"warning: {warning}", file=sys.stderr)
    return warning


def _read_json(path: Path) -> tuple[Any, str | None]:
    """``(value, None)`` of a JSON file, or ``(None, why it cannot be used)``."""
    try:
        return json.loads(path.read_text()), None
    except OSError as exc:
        return None, f"its {path.name} cannot be read ({exc.strerror or exc})"
    except ValueError as exc:
        return None, f"its {path.name} is not valid JSON ({exc})"


def _differs(path: Path, want: str, differs: str | None = None) -> str | None:
    """How the JSON file ``path`` differs from the JSON text ``want`` (None: the same; an
    unreadable file is a difference). ``differs``: the message for different contents (default:
    the fields that differ)."""
    saved, problem = _read_json(path)
    if problem is not None:
        return problem
    new = json.loads(want)
    if saved == new:
        return None
    if differs is not None:
        return differs
    if isinstance(saved, dict) and isinstance(new, dict):
        return f"its {path.name} differs from the given config ({changed_fields(saved, new)})"
    return f"its {path.name} differs from the given config"


def changed_fields(old: dict, new: dict) -> str:
    """``"field: old -> new, ..."`` for every top-level field of two JSON objects that
    differs (a field one of them lacks is None there)."""
    keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    return ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys)


def train_in_folder(runs_dir: str | os.PathLike, name: str, kind: str, config_file: str,
                    config_text: str, outputs: tuple[str, ...], force: bool,
                    body: Callable[[Path], Path]) -> Path:
    """Run a model-based learner under the run-folder protocol: lock ``<runs_dir>/<name>``
    (:class:`~multiuav.fileio.LockedError` becomes a ValueError naming the holder), prepare it
    (:func:`prepare_learner_folder`, ``config_file`` holding ``config_text``), call
    ``body(run_dir)``, then :func:`finish_run`. Bad input that ``body`` finds before its first
    evaluation (a ValueError, no ``eval.csv`` yet) leaves no run behind."""
    run = RunDir(run_directory(runs_dir, name))
    try:
        run.lock()
    except LockedError as exc:
        raise ValueError(str(exc)) from None
    try:
        prepare_learner_folder(run, config_file, config_text, outputs, force)
        try:
            run_dir = body(run.path)
        except ValueError:
            if not (run.path / "eval.csv").exists():
                for output in (config_file, *outputs):
                    (run.path / output).unlink(missing_ok=True)
            raise
        finish_run(run_dir, kind, (config_file, *outputs))
        return run_dir
    finally:
        run.release()


def prepare_learner_folder(run: RunDir, config_file: str, config_text: str,
                           outputs: tuple[str, ...], force: bool = False) -> None:
    """Make the locked run folder of a model-based learner (no checkpoints: a killed run is
    trained again from the start) ready, then write ``config_file`` (the JSON text
    ``config_text`` that defines the run: ``dyna.json``, ...).

    A finished run is refused (choose another name); an unfinished one is restarted when its
    ``config_file`` holds ``config_text`` (or with ``force``), else refused with what differs.
    ``outputs``: what a restart removes."""
    run_dir = run.path
    if (run_dir / RUN_MANIFEST).is_file():
        raise ValueError(f"run directory {run_dir} already holds a finished run; choose "
                         "another --name (or delete the folder to train it again)")
    if any((run_dir / name).exists() for name in (config_file, *outputs)):
        difference = _differs(run_dir / config_file, config_text)
        if difference is not None and not force:
            raise ValueError(f"run directory {run_dir} holds an unfinished run of another "
                             f"config: {difference} (choose another --name, or --force to "
                             "restart it with this config)")
        remove_stale_temps(run_dir)
        for name in outputs:
            (run_dir / name).unlink(missing_ok=True)
        print(f"restarting the unfinished run in {run_dir} from the start", file=sys.stderr)
    atomic_write_text(run_dir / config_file, config_text)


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
    """How the run folder's config, scenario and package version differ from this run's. A
    file that cannot be read or parsed is a difference too (it cannot show the run's
    settings), so it never turns the check off."""
    out = []
    if (run_dir / "config.json").exists():
        out.append(_differs(run_dir / "config.json", json.dumps(config.to_dict())))
    if (run_dir / "scenario.json").exists():
        out.append(_differs(run_dir / "scenario.json", scenario_json,
                            "its scenario.json differs from the scenario the config gives now "
                            "(a preset or the scenario code changed)"))
    if (run_dir / "meta.json").exists():
        meta, problem = _read_json(run_dir / "meta.json")
        version = meta.get("multiuav") if isinstance(meta, dict) else None
        if problem is not None:
            out.append(problem)
        elif version is None:
            out.append("its meta.json names no multiuav version")
        elif version != multiuav.__version__:
            out.append(f"it was trained with multiuav {version}, this is {multiuav.__version__}")
    return [d for d in out if d is not None]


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
    (run_dir / RUN_MANIFEST).unlink(missing_ok=True)  # finished again when training ends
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
