"""Run folders and their checkpoints: one checkpoint is one unit, published by one rename.

A checkpoint is a folder ``<run>/checkpoints/<step:012d>/`` holding everything a resumed run
needs to continue exactly as the uninterrupted one would have (``model.zip``, ``replay_buffer.pkl``,
``state.pkl`` — env copies with their random state, every counter and random generator —,
``eval.csv`` and ``best_model.zip``) and ``manifest.json``, which names every other file with its
size and sha256. It is written into ``checkpoints/<step>.tmp-<pid>-<random>/`` (files fsynced,
manifest last) and published by renaming that folder: a kill at any moment leaves either the
complete checkpoint or a temporary folder, which the next :meth:`RunDir.latest` removes (its
process is dead). A checkpoint whose files do not match its manifest (disk trouble, a hand
edit) is reported, removed, and the one before it is used.

Fault injection (tests): with ``MULTIUAV_CHECKPOINT_FAULT=<point>`` or ``<point>@<n>`` in the
environment, the process kills itself with SIGKILL at ``<point>`` of its ``n``-th checkpoint write
(default the first); points: :data:`FAULT_POINTS`.
"""

from __future__ import annotations

import csv
import json
import os
import pickle
import shutil
import signal
import tempfile
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from multiuav.fileio import (
    FileLock,
    atomic_write,
    atomic_write_text,
    check_files,
    file_mode,
    file_record,
    named_os_error,
    remove_stale_temps,
)

__all__ = ["FAULT_POINTS", "Checkpoint", "CheckpointWarning", "RunDir", "read_eval_csv",
           "write_eval_csv"]

CHECKPOINTS = "checkpoints"
MANIFEST = "manifest.json"
FORMAT = 1
FAULT_ENV = "MULTIUAV_CHECKPOINT_FAULT"
#: Where the fault hook can kill: before anything, after half of the files, after every file but
#: before the manifest, after the manifest but before the rename, after the rename (before the
#: run folder's top-level copies are refreshed), after everything.
FAULT_POINTS = ("begin", "files", "manifest", "rename", "published", "end")


def write_eval_csv(path: Path, rows: list[dict], fields: Sequence[str] | None = None) -> None:
    """A run's ``eval.csv`` (atomic): one row per evaluation, numbers as ``%.6g``; columns
    ``fields`` (default: the first row's keys). The one writer of every trainer's eval.csv
    (``train.run``, ``train.dyna``, ``train.tabular``)."""
    fields = list(fields if fields is not None else (rows[0] if rows else ()))
    lines = [",".join(fields)]
    lines += [",".join(f"{row[k]:.6g}" for k in fields) for row in rows]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_eval_csv(path: Path) -> list[dict]:
    """The rows of an ``eval.csv`` as floats ([] when there is none). Files written before the
    rename of ``mission_steps`` (all episodes) to ``mean_steps`` are read with the new name."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open() as fh:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    for row in rows:
        if "mission_steps" in row:
            row["mean_steps"] = row.pop("mission_steps")
    return rows


class CheckpointWarning(UserWarning):
    """A checkpoint was incomplete or corrupt and has been removed."""


_writes = 0  # checkpoint writes by this process (for the fault hook)


def _fault(point: str) -> None:
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    name, _, n = spec.partition("@")
    if name == point and _writes == int(n or 1):
        os.kill(os.getpid(), signal.SIGKILL)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint folder: ``step`` (SB3 ``num_timesteps``) and its manifest."""

    path: Path
    step: int
    manifest: dict

    def file(self, name: str) -> Path:
        return self.path / name

    def state(self) -> dict[str, Any]:
        """The unpickled ``state.pkl``."""
        with open(self.path / "state.pkl", "rb") as fh:
            return pickle.load(fh)


class RunDir:
    """A training run folder (``runs/<name>``): its lock, checkpoints and published files."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.checkpoints = self.path / CHECKPOINTS
        self._lock = FileLock(self.path / ".lock", f"run folder {self.path}")

    def lock(self) -> FileLock:
        """Hold the run folder's lock (:class:`multiuav.fileio.FileLock`): a second process
        training into the same folder gets a :class:`~multiuav.fileio.LockedError`."""
        self.path.mkdir(parents=True, exist_ok=True)
        return self._lock.acquire()

    def release(self) -> None:
        self._lock.release()

    # ------------------------------------------------------------------ reading
    def latest(self, clean: bool = True) -> Checkpoint | None:
        """The newest complete checkpoint, or None. With ``clean`` (the caller holds the lock)
        temporary folders of dead processes and corrupt checkpoints are removed (a warning
        names each corrupt one) and temporary files beside the published copies too."""
        if clean:
            remove_stale_temps(self.checkpoints)
            remove_stale_temps(self.path)
        if not self.checkpoints.is_dir():
            return None
        candidates = sorted((p for p in self.checkpoints.iterdir()
                             if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))
        for path in reversed(candidates):
            problem = self._problem(path)
            if problem is None:
                return Checkpoint(path, int(path.name), json.loads((path / MANIFEST).read_text()))
            warnings.warn(f"checkpoint {path} is unusable ({problem}); "
                          + ("removing it and using the one before" if clean else "skipping it"),
                          CheckpointWarning, stacklevel=2)
            if clean:
                shutil.rmtree(path, ignore_errors=True)
        return None

    @staticmethod
    def _problem(path: Path) -> str | None:
        try:
            manifest = json.loads((path / MANIFEST).read_text())
            if manifest.get("format") != FORMAT or manifest.get("step") != int(path.name):
                return f"manifest of another format or step: {manifest.get('format')}"
            problems = check_files(path, manifest["files"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            return f"no readable manifest: {exc}"
        return "; ".join(problems) if problems else None

    # ------------------------------------------------------------------ writing
    def write(self, step: int, writers: dict[str, Callable[[str], object]],
              publish: tuple[str, ...] = (), keep: int = 2) -> Checkpoint:
        """Write a checkpoint at ``step``: ``writers[name](path)`` creates each file; then the
        manifest; then one rename publishes it. Afterwards the files named in ``publish`` are
        copied (atomically, one by one) to the run folder, and all but the newest ``keep``
        checkpoints are removed."""
        global _writes
        _writes += 1
        _fault("begin")
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=self.checkpoints,
                                    prefix=f"{step:012d}.tmp-{os.getpid()}-"))
        try:
            os.chmod(tmp, file_mode(directory=True) | 0o700)
            records = {}
            for i, (name, write) in enumerate(writers.items()):
                if i == len(writers) // 2:
                    _fault("files")
                with named_os_error(self.checkpoints / f"{step:012d}" / name):
                    write(str(tmp / name))  # SB3's writers name no file in their errors
                with open(tmp / name, "rb") as fh:
                    os.fsync(fh.fileno())
                os.chmod(tmp / name, file_mode())
                records[name] = file_record(tmp / name)
            _fault("manifest")
            manifest = {"format": FORMAT, "step": int(step), "files": records}
            atomic_write(tmp / MANIFEST, lambda p: Path(p).write_text(json.dumps(manifest,
                                                                                  indent=1)))
            _fsync_dir(tmp)
            _fault("rename")
            final = self.checkpoints / f"{step:012d}"
            if final.exists():  # only after a resume from an older one: replace it
                shutil.rmtree(final)
            os.rename(tmp, final)
            _fsync_dir(self.checkpoints)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        _fault("published")
        checkpoint = Checkpoint(final, int(step), manifest)
        self.publish(checkpoint, publish)
        for old in sorted((p for p in self.checkpoints.iterdir()
                           if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))[:-keep]:
            shutil.rmtree(old, ignore_errors=True)
        _fault("end")
        return checkpoint

    def publish(self, checkpoint: Checkpoint, names: tuple[str, ...]) -> None:
        """Copy ``names`` of ``checkpoint`` into the run folder (each atomically)."""
        for name in names:
            source = checkpoint.file(name)
            if source.is_file():
                atomic_write(self.path / name, lambda p, s=source: shutil.copyfile(s, p))
