"""Experiment grids: independent cells run serially, in local processes or on Ray, cached by key.

A grid is a list of :class:`Cell` s. A cell names a *cell function* by its import path
(``"eval.tasks:scripted_eval"``) and carries a JSON spec; the function is called as
``fn(spec, out_dir)``, writes its outputs into ``out_dir`` and returns a JSON-able dict whose
``"files"`` entry lists the output files to keep. ``out_dir`` is the same folder on every attempt
(so a retried or re-run cell can resume from checkpoints it left there) and is removed once the
cell succeeded. The cell's **key** is a hash of the function
name, the spec, the multiuav version and :data:`GRID_FORMAT`, so a cell is recomputed exactly when
something that produced it changed. Results live in ``<cache_dir>/<key>/`` — ``result.json``
(written last: its presence means done; ``file_records`` in it gives each listed file's size and
sha256) and the listed files — whichever backend computed them. A cached cell whose files are
missing or do not match their records is recomputed with a warning that names the cell (cells
cached before the records existed are checked for presence only); so is a ``result.json``
that does not fit the schema of :func:`record_problem`.

Grids may share a cache. The driver holds a lock (:class:`multiuav.fileio.FileLock`) on
``<cache_dir>/<key>.lock`` from the moment it takes a cell until the cell is stored (or has
failed), so two drivers never compute one cell at once: a cell that another process holds is
set aside, with a message, while the driver goes on with the others, and once that process lets
go it is taken from the cache (or computed, if the other process failed on it). A cell held for
longer than ``wait_s`` (default :data:`WAIT_S`, or ``MULTIUAV_GRID_WAIT_S`` seconds) fails with
a message that names the holder. A worker also holds a lock on ``<work_dir>/<key>.lock`` while it
computes (a Ray node's scratch folder).

* ``serial``: in this process, one after the other;
* ``local`` (default): a pool of ``workers`` spawned processes on this machine;
* ``ray``: one Ray task per cell on the cluster at ``address`` (``None``: start a local Ray
  instance with ``workers`` CPUs). Workers compute in a scratch folder of their own node and send
  the listed files back; the driver writes them into its cache, so no shared file system is
  needed. (A cell function may keep bulky state such as a training run's replay buffer in
  ``spec["state_dir"]``-style folders of its own; those stay on the node that computed them.)

A cell that raises (or whose worker dies) is retried ``retries`` times (default once) and then
reported as failed in the returned list and in the summary — never dropped. A cell that fails
with a file-system error of :data:`FS_ERRNOS` (read-only, no space) is not retried: the driver
raises that ``OSError``, so the command stops with ``error: <path>: <what>``. The progress bar shows
done / running / failed / cached. Results do not depend on the backend, the number of workers or
the order cells finish in: every cell is seeded by its spec alone.
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import importlib
import json
import os
import shutil
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import multiuav
from multiuav.fileio import (
    FileLock,
    LockedError,
    atomic_write_bytes,
    atomic_write_text,
    check_files,
    cli_errors,
    remove_stale_temps,
)
from multiuav.sim.band_rules import BLIND, OPTIMAL

__all__ = [
    "BACKENDS",
    "GRID_FORMAT",
    "Cell",
    "CellResult",
    "GridFailed",
    "cell_key",
    "load_cell",
    "record_problem",
    "run_grid",
]

#: File-system errors that stop a grid at once (retrying cannot help): read-only, no space,
#: over quota, no permission. The driver raises them as the worker saw them.
FS_ERRNOS = frozenset({errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM})
#: Seconds a driver waits for a cell that another process holds (``MULTIUAV_GRID_WAIT_S``).
WAIT_S = 6 * 3600.0
#: Seconds between two looks at a held cell.
POLL_S = 0.5

#: Bumped whenever code changes what a cell computes. 2: ``optimal`` is the failure-aware oracle
#: (its cached trainings and scripted cells of format 1 were of the max-rate rule), numeric infos.
#: 3: the float32 fading stream (float32 gains drawn as products of uniforms): every episode's
#: draws for a seed changed.
GRID_FORMAT = 3
BACKENDS = ("serial", "local", "ray")
RESULT_FILE = "result.json"


@dataclass(frozen=True)
class Cell:
    """One independent run: ``fn`` (``"module:function"``) applied to ``spec``."""

    fn: str
    spec: dict
    label: str = ""
    hint_s: float = 0.0
    """Expected seconds of the cell on the project's 2-core machine (0: unknown), for the ETA
    of a kind not timed yet (not part of the key)."""

    def __post_init__(self) -> None:
        if ":" not in self.fn:
            raise ValueError(f"cell function must be 'module:function', got {self.fn!r}")
        try:
            json.dumps(self.spec, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"cell spec of {self.label or self.fn} is not plain JSON: {exc}"
                             ) from None

    @property
    def key(self) -> str:
        return cell_key(self.fn, self.spec)


def cell_key(fn: str, spec: dict) -> str:
    payload = {"fn": fn, "spec": spec, "multiuav": multiuav.__version__, "format": GRID_FORMAT}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass
class CellResult:
    cell: Cell
    status: str  # "cached", "done" or "failed"
    result: dict | None = None
    error: str | None = None
    attempts: int = 0
    wall_s: float = 0.0
    directory: Path | None = None

    @property
    def ok(self) -> bool:
        return self.status != "failed"


class GridFailed(RuntimeError):
    """Raised by callers that need every cell: lists the failed cells with their errors."""

    def __init__(self, failed: Sequence[CellResult]) -> None:
        self.failed = list(failed)
        lines = [f"{len(self.failed)} grid cell(s) failed after retrying:"]
        for r in self.failed:
            last = (r.error or "").strip().splitlines()[-1:] or ["?"]
            lines.append(f"  {r.cell.label or r.cell.key}: {last[0]} (attempts: {r.attempts})")
        super().__init__("\n".join(lines))


# --------------------------------------------------------------------------- the cache


_WARNED: set[tuple[str, str]] = set()  # (cell folder, problem) already reported


def record_problem(result, cell: Cell) -> str | None:
    """What is wrong with the shape of a cell's ``result.json`` (None: it fits the schema): a
    JSON object whose ``key`` and ``fn`` are the cell's, ``files`` a list of distinct file
    names and ``file_records`` (when present: cells cached before the records existed have
    none) one ``{"size": int, "sha256": hex}`` record for each of them, no more, no less."""
    if not isinstance(result, dict):
        return f"result.json holds a {type(result).__name__}, not an object"
    if result.get("key", cell.key) != cell.key or result.get("fn", cell.fn) != cell.fn:
        return "result.json belongs to another cell (key or fn differ)"
    files = result.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) and f and "/" not in f
                                              and f not in (".", "..") for f in files):
        return f"its files entry must be a list of file names, got {files!r}"
    if len(set(files)) != len(files):
        return f"its files entry names a file twice: {files!r}"
    records = result.get("file_records")
    if records is None:
        return None
    if not isinstance(records, dict):
        return f"its file_records must be a mapping, got {type(records).__name__}"
    if set(records) != set(files):
        return (f"its files {sorted(files)} and file_records {sorted(records)} name different "
                "files")
    for name, record in records.items():
        if not (isinstance(record, dict) and isinstance(record.get("size"), int)
                and isinstance(record.get("sha256"), str) and len(record["sha256"]) == 64):
            return f"its record of {name} is not {{size, sha256}}: {record!r}"
    return None


def load_cell(cache_dir: str | os.PathLike, cell: Cell) -> dict | None:
    """The cached result of ``cell`` or None; a corrupt cell folder (a ``result.json`` that
    does not fit :func:`record_problem`'s schema, or files that do not match their records) is
    reported, once per process, and ignored (so the cell is recomputed)."""
    directory = Path(cache_dir) / cell.key
    path = directory / RESULT_FILE
    if not path.is_file():
        return None
    try:
        result = json.loads(path.read_text())
        problem = record_problem(result, cell)
        if problem is not None:
            raise ValueError(problem)
        records = result.get("file_records")
        if records is None:  # cached before the records existed
            records = {}
            missing = [f for f in result["files"] if not (directory / f).is_file()]
            if missing:
                raise ValueError(f"missing files {missing}")
        problems = check_files(directory, records)
        if problems:
            raise ValueError("; ".join(problems))
    except (OSError, ValueError) as exc:
        if (str(directory), str(exc)) not in _WARNED:
            _WARNED.add((str(directory), str(exc)))
            print(f"warning: cache cell {cell.label or cell.key} ({directory}) is corrupt "
                  f"({exc}); recomputing it", file=sys.stderr)
        return None
    return result


def _store(cache_dir: Path, cell: Cell, payload: dict) -> Path:
    """Write a worker's files then ``result.json`` (last, atomically) into the cache."""
    directory = cache_dir / cell.key
    directory.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(directory)
    for name, data in payload["files"].items():
        atomic_write_bytes(directory / name, data)
    records = {name: {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
               for name, data in payload["files"].items()}
    result = {**payload["result"], "key": cell.key, "fn": cell.fn, "label": cell.label,
              "spec": cell.spec, "file_records": records}
    atomic_write_text(directory / RESULT_FILE, json.dumps(result, indent=1))
    return directory


# --------------------------------------------------------------------------- execution


def _resolve(fn: str) -> Callable:
    module, _, name = fn.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import cell function {fn!r}: {exc}") from None


def execute_cell(fn: str, spec: dict, work_dir: str) -> dict:
    """Run one cell in a worker; never raises. Returns ``{"ok", "result", "files", "error",
    "wall_s"}`` with the listed output files' bytes."""
    started = time.perf_counter()
    lock = None
    try:
        out = Path(work_dir)
        out.mkdir(parents=True, exist_ok=True)
        lock = FileLock(f"{out}.lock", f"grid cell {out.name} (folder {out})").acquire()
        result = _resolve(fn)(dict(spec), out)
        if not isinstance(result, dict):
            raise TypeError(f"cell function {fn} returned {type(result).__name__}, not a dict")
        files = {name: (out / name).read_bytes() for name in result.get("files", [])}
        json.dumps(result, allow_nan=True)  # must be JSON-able
        shutil.rmtree(out, ignore_errors=True)
        return {"ok": True, "result": result, "files": files, "error": None,
                "wall_s": time.perf_counter() - started}
    except BaseException as exc:  # reported to the driver, never swallowed
        if isinstance(exc, KeyboardInterrupt):
            raise
        out = {"ok": False, "result": None, "files": {}, "error": traceback.format_exc(),
               "wall_s": time.perf_counter() - started}
        if isinstance(exc, OSError) and exc.errno in FS_ERRNOS:
            out["os_error"] = [exc.errno, exc.strerror, exc.filename]
        return out
    finally:
        if lock is not None:
            lock.release()


def _die_with_parent() -> None:
    """Worker initializer: on Linux, get SIGTERM when the driver dies (no orphaned workers
    training on after a killed run); elsewhere nothing."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def cell_weight(cell: Cell) -> float:
    """Relative work of a cell within its kind (its cell function), for the ETA: the training
    budget (``spec["train"]["total_timesteps"]``, ``spec["dyna"]["measurements"]``) for
    training cells, else 1."""
    for part, budget in (("train", "total_timesteps"), ("dyna", "measurements")):
        spec = cell.spec.get(part)
        if isinstance(spec, dict) and isinstance(spec.get(budget), int | float):
            return max(float(spec[budget]), 1.0)
    return 1.0


class _Progress:
    """The grid's progress bar: cells to compute (cached ones are counted apart, so they never
    distort the rate), running / failed / cached, and an ETA from the cells that finished.

    ETA: seconds per unit of :func:`cell_weight`, learned per cell function from the finished
    cells, summed over the cells left (running ones less the time they have run) and divided by
    the workers in use. A cell of a kind with no finished cell yet counts with its
    :attr:`Cell.hint_s` scaled by how the finished cells' times compare with their hints (a
    loaded machine makes every kind slower); without a hint it is counted apart ("+ n cells of
    a kind not timed yet"). :func:`run_grid` starts one cell of each kind first, so every kind
    is timed early. Before the first cell finishes it reads "ETA after the first cell".
    """

    def __init__(self, cells: Sequence[Cell], todo: Sequence[int], cached: int, enabled: bool,
                 desc: str, workers: int) -> None:
        self.cells, self.workers = cells, workers
        self.left = set(todo)
        self.counts = {"running": 0, "failed": 0, "cached": cached}
        self.started_at: dict[int, float] = {}
        self.spent: dict[str, list] = {}  # fn -> [wall s, weight, count] of finished cells
        self.hinted = [0.0, 0.0]  # finished cells with a hint: [wall s, hinted s]
        self.bar = None
        self.enabled = enabled
        if enabled:
            from tqdm.auto import tqdm

            print(f"{desc}: {len(cells)} cells, {cached} cached, {len(todo)} to compute"
                  + (f" on {workers} worker(s)" if todo else ""), file=sys.stderr, flush=True)
            if todo:
                self.bar = tqdm(total=len(todo), desc=desc, unit="cell", dynamic_ncols=True,
                                bar_format="{desc}: {n_fmt}/{total_fmt} cells |{bar}| "
                                           "{elapsed} elapsed{postfix}")
                self._show()

    def eta_s(self, now: float | None = None) -> tuple[float, int] | None:
        """``(seconds of wall time left for the cells of timed kinds, number of cells left whose
        kind has no finished cell yet)``; None before the first cell finished."""
        if not self.left:
            return 0.0, 0
        if not self.spent:
            return None
        now = time.perf_counter() if now is None else now
        total, unseen = 0.0, 0
        hinted = self.hinted
        factor = hinted[0] / hinted[1] if hinted[1] > 0 else 1.0  # measured / hinted
        for i in self.left:
            cell = self.cells[i]
            seen = self.spent.get(cell.fn)
            if seen is None:
                if cell.hint_s <= 0:
                    unseen += 1
                    continue
                need = cell.hint_s * factor
            else:
                need = seen[0] / seen[1] * cell_weight(cell)
            if i in self.started_at:
                need = max(need - (now - self.started_at[i]), 0.0)
            total += need
        return total / max(1, min(self.workers, len(self.left))), unseen

    def _show(self) -> None:
        if self.bar is None:
            return
        eta = self.eta_s()
        if eta is None:
            text = "ETA after the first cell"
        else:
            seconds, unseen = eta
            text = f"ETA {int(seconds // 60)} min {int(seconds % 60):02d} s"
            if unseen:
                text = f"{text} + {unseen} cells of a kind not timed yet"
        counts = ", ".join(f"{k} {v}" for k, v in self.counts.items())
        self.bar.set_postfix_str(f"{text}; {counts}", refresh=True)

    def tick(self) -> None:
        """Refresh the clock and the ETA while cells run (called about once a second)."""
        self._show()

    def started(self, i: int) -> None:
        self.started_at[i] = time.perf_counter()
        self.counts["running"] += 1
        self._show()

    def taken(self, i: int) -> None:
        """Cell ``i`` came from the cache after all (another process computed it)."""
        self.left.discard(i)
        self.counts["cached"] += 1
        if self.bar is not None:
            self.bar.update(1)
        self._show()

    def retry(self, i: int) -> None:
        self.started_at.pop(i, None)
        self.counts["running"] -= 1
        self._show()

    def finished(self, i: int, status: str, wall_s: float) -> None:
        self.left.discard(i)
        began = self.started_at.pop(i, None)
        self.counts["running"] -= 1
        if status == "failed":
            self.counts["failed"] += 1
        else:
            cell = self.cells[i]
            wall = wall_s if wall_s > 0 else (time.perf_counter() - began if began else 0.0)
            seen = self.spent.setdefault(cell.fn, [0.0, 0.0, 0])
            seen[0] += wall
            seen[1] += cell_weight(cell)
            seen[2] += 1
            if cell.hint_s > 0:
                self.hinted[0] += wall
                self.hinted[1] += cell.hint_s
        if self.bar is not None:
            self.bar.update(1)
        self._show()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Claims:
    """The cells still to compute and the driver's locks on them (``<cache>/<key>.lock``).

    :meth:`next` gives the next cell this driver may compute (its lock now held), or None when
    every cell left is held by another process. A cell found in the cache once its lock is
    held (another driver stored it meanwhile) goes to ``on_cached``; one held by another process
    for longer than ``wait_s`` to ``on_timeout``."""

    def __init__(self, cache: Path, cells, todo, wait_s: float, on_cached, on_timeout,
                 say) -> None:
        self.cache, self.cells, self.wait_s = cache, cells, wait_s
        self.queue = list(todo)
        self.locks: dict[int, FileLock] = {}
        self.waiting_since: dict[int, float] = {}
        self.on_cached, self.on_timeout, self.say = on_cached, on_timeout, say

    def __bool__(self) -> bool:
        return bool(self.queue)

    def next(self) -> int | None:
        for i in list(self.queue):
            if i in self.locks:  # a retry: this driver holds the cell already
                self.queue.remove(i)
                return i
            cell = self.cells[i]
            lock = FileLock(self.cache / f"{cell.key}.lock",
                            f"grid cell {cell.label or cell.key}")
            try:
                lock.acquire()
            except LockedError as exc:
                now = time.monotonic()
                since = self.waiting_since.setdefault(i, now)
                if since == now:
                    self.say(f"grid: {exc}; computing the other cells meanwhile, then waiting "
                             f"for it (up to {self.wait_s:g} s)")
                elif now - since > self.wait_s:
                    self.queue.remove(i)
                    self.on_timeout(i, f"waited {self.wait_s:g} s for another process to "
                                       f"finish the cell: {exc}")
                continue
            self.queue.remove(i)
            cached = load_cell(self.cache, cell)  # stored by another driver meanwhile?
            if cached is not None:
                lock.release()
                self.on_cached(i, cached)
                continue
            self.locks[i] = lock
            return i
        return None

    def again(self, i: int) -> None:
        """Queue cell ``i`` (its lock kept) for another attempt, first."""
        self.queue.insert(0, i)

    def release(self, i: int) -> None:
        lock = self.locks.pop(i, None)
        if lock is not None:
            lock.release()

    def release_all(self) -> None:
        for i in list(self.locks):
            self.release(i)


def add_grid_arguments(parser, workers_default: int | None = None) -> None:
    """The options every grid driver shares: ``--backend``, ``--workers``, ``--address``,
    ``--no-progress`` (with their help texts)."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local: --workers processes on this machine (default); serial: "
                             "in this process; ray: one Ray task per cell")
    parser.add_argument("--workers", type=int, default=workers_default,
                        help="cells run at once (default: "
                             + ("the CPU count" if workers_default is None else
                                str(workers_default)) + ")")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address, with --backend ray (default: start a local "
                             "Ray instance)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar or progress messages")


def run_grid(  # noqa: C901 - the driver loop: cache, submit, retry, collect in one place
        cells: Sequence[Cell], cache_dir: str | os.PathLike, backend: str = "local",
        workers: int | None = None, address: str | None = None, retries: int = 1,
        progress: bool = True, desc: str = "grid", work_dir: str | os.PathLike | None = None,
        wait_s: float | None = None,
) -> list[CellResult]:
    """Run every cell not yet in ``cache_dir``; return one :class:`CellResult` per cell, in order.

    ``work_dir``: where workers compute (default ``<cache_dir>/work``; a Ray worker on another
    node uses the same path on its own disk). Failed cells come back with ``status="failed"`` and
    the traceback of their last attempt. ``wait_s``: how long a cell that another process holds
    is waited for (default ``MULTIUAV_GRID_WAIT_S`` or :data:`WAIT_S`).
    """
    if wait_s is None:
        try:
            wait_s = float(os.environ.get("MULTIUAV_GRID_WAIT_S", WAIT_S))
        except ValueError:
            raise ValueError("MULTIUAV_GRID_WAIT_S must be a number of seconds, got "
                             f"{os.environ['MULTIUAV_GRID_WAIT_S']!r}") from None
    if not wait_s >= 0:
        raise ValueError(f"wait_s must be >= 0 seconds, got {wait_s!r}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
    if workers is None:
        workers = max(1, min(len(cells), os.cpu_count() or 1))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address is only meaningful with the ray backend")
    keys = [c.key for c in cells]
    if len(set(keys)) != len(keys):
        raise ValueError("the grid holds the same cell twice (identical function and spec)")
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    work = Path(work_dir) if work_dir is not None else cache / "work"

    results: list[CellResult | None] = [None] * len(cells)
    todo = []
    for i, cell in enumerate(cells):
        cached = load_cell(cache, cell)
        if cached is not None:
            results[i] = CellResult(cell, "cached", cached, directory=cache / cell.key)
        else:
            todo.append(i)
    # One cell of each kind (cell function) first, so the ETA knows every kind's cost early,
    # then the longest expected first (Cell.hint_s), so no long cell is left for the end with
    # one worker busy (results never depend on the order: every cell is seeded by its spec).
    firsts = list({cells[i].fn: i for i in reversed(todo)}.values())[::-1]
    rest = sorted((i for i in todo if i not in set(firsts)), key=lambda i: -cells[i].hint_s)
    todo = firsts + rest
    bar = _Progress(cells, todo, len(cells) - len(todo), progress, desc,
                    1 if backend == "serial" else workers)
    attempts = dict.fromkeys(todo, 0)

    def settle(i: int, out: dict) -> bool:
        """Record one attempt's outcome; True when the cell needs another attempt."""
        attempts[i] += 1
        cell = cells[i]
        if out["ok"]:
            try:
                directory = _store(cache, cell, out)
            finally:
                claims.release(i)
            results[i] = CellResult(cell, "done", load_cell(cache, cell), None, attempts[i],
                                    out["wall_s"], directory)
            bar.finished(i, "done", out["wall_s"])
            return False
        if out.get("os_error"):  # the disk, not the cell: no retry, the driver stops
            claims.release(i)
            raise OSError(*out["os_error"])
        if attempts[i] <= retries:
            print(f"\ngrid: {cell.label or cell.key} failed (attempt {attempts[i]}), retrying:\n"
                  f"{out['error'].strip().splitlines()[-1]}", file=sys.stderr)
            claims.again(i)
            return True
        claims.release(i)
        results[i] = CellResult(cell, "failed", None, out["error"], attempts[i], out["wall_s"])
        bar.finished(i, "failed", out["wall_s"])
        return False

    def taken_from_cache(i: int, cached: dict) -> None:
        results[i] = CellResult(cells[i], "cached", cached, directory=cache / cells[i].key)
        bar.taken(i)

    def timed_out(i: int, error: str) -> None:
        results[i] = CellResult(cells[i], "failed", None, error, attempts[i], 0.0)
        bar.started(i)
        bar.finished(i, "failed", 0.0)

    claims = _Claims(cache, cells, todo, wait_s, taken_from_cache, timed_out,
                     lambda text: print(f"\n{text}", file=sys.stderr, flush=True))

    def scratch(i: int) -> str:
        # Stable per cell: a retry or a later run continues from what a killed attempt left
        # (training checkpoints); removed by the worker once the cell succeeded.
        return str(work / cells[i].key)

    try:
        if todo and (backend == "serial" or (backend == "local" and workers == 1)):
            _run_serial(cells, claims, settle, scratch, bar)
        elif todo and backend == "local":
            _run_local(cells, claims, settle, scratch, bar, workers)
        elif todo:
            _run_ray(cells, claims, settle, scratch, bar, workers, address)
    finally:
        claims.release_all()
        bar.close()
    failed = [r for r in results if r is not None and r.status == "failed"]
    if failed:
        print(f"grid: {len(failed)} of {len(cells)} cells FAILED after {retries + 1} attempts:",
              file=sys.stderr)
        for r in failed:
            print(f"--- {r.cell.label or r.cell.key} ---\n{r.error}", file=sys.stderr)
    return [r for r in results if r is not None]


def _run_serial(cells, claims, settle, scratch, bar) -> None:
    while claims:
        i = claims.next()
        if i is None:  # every cell left is held by another process
            time.sleep(POLL_S)
            bar.tick()
            continue
        bar.started(i)
        if settle(i, execute_cell(cells[i].fn, cells[i].spec, scratch(i))):
            bar.retry(i)  # queued first again (its lock kept): the next one taken


def _run_local(cells, claims, settle, scratch, bar, workers) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")  # no fork of a process holding threads
    while claims:
        # At most `workers` cells in flight, so "running" on the bar means running.
        with ProcessPoolExecutor(max_workers=min(workers, len(claims.queue)), mp_context=context,
                                 initializer=_die_with_parent) as pool:
            futures: dict = {}
            broken = False

            def submit(pool=pool, futures=futures) -> None:
                while claims and len(futures) < workers:
                    i = claims.next()
                    if i is None:
                        return
                    futures[pool.submit(execute_cell, cells[i].fn, cells[i].spec,
                                        scratch(i))] = i
                    bar.started(i)

            submit()
            while futures or (claims and not broken):
                if not futures:  # only cells that another process holds are left
                    time.sleep(POLL_S)
                    bar.tick()
                    submit()
                    continue
                finished, _ = wait(futures, timeout=1.0, return_when=FIRST_COMPLETED)
                bar.tick()
                for future in finished:
                    i = futures.pop(future)
                    try:
                        out = future.result()
                    except BrokenProcessPool:
                        broken = True
                        out = {"ok": False, "files": {}, "result": None, "wall_s": 0.0,
                               "error": "the worker process died (BrokenProcessPool: killed, "
                                        "out of memory or crashed)"}
                    if settle(i, out):
                        bar.retry(i)
                if not broken:  # a broken pool takes nothing more: a new one is started
                    submit()


def _run_ray(cells, claims, settle, scratch, bar, workers, address) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray backend needs Ray: pip install 'multiuav[ray]' "
                           "(or -c constraints.txt ray)") from None
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = workers
        else:
            kwargs["address"] = address
        ray.init(**kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_cell)
        slots = max(1, int(ray.cluster_resources().get("CPU", workers)))
        refs: dict = {}

        def submit() -> None:  # at most one cell per cluster CPU in flight
            while claims and len(refs) < slots:
                i = claims.next()
                if i is None:
                    return
                refs[remote.remote(cells[i].fn, cells[i].spec, scratch(i))] = i
                bar.started(i)

        submit()
        while refs or claims:
            if not refs:  # only cells that another process holds are left
                time.sleep(POLL_S)
                bar.tick()
                submit()
                continue
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            bar.tick()
            for ref in ready:
                i = refs.pop(ref)
                try:
                    out = ray.get(ref)
                except Exception as exc:  # worker died, node lost, ...
                    out = {"ok": False, "files": {}, "result": None, "wall_s": 0.0,
                           "error": f"Ray task failed: {type(exc).__name__}: {exc}"}
                if settle(i, out):
                    bar.retry(i)
            submit()
    finally:
        if started_here:
            ray.shutdown()


# --------------------------------------------------------------------------- self-check cells


#: The cell ``python -m eval.grid`` runs to check a backend (the grid engine imports no cell
#: function: it resolves "module:function" names in the worker).
SELFCHECK_CELL = "eval.tasks:selfcheck_cell"


def noop_cell(spec: dict, out_dir: Path) -> dict:
    """Does nothing: measures the grid's own overhead per cell (benchmarks/bench_grid.py)."""
    return {"files": [], "value": spec.get("i")}


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.grid",
        description="Check a grid backend: run a small grid of scripted rollouts on 'tiny'.")
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--address", default=None, help="Ray cluster address (ray backend)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cells", type=int, default=8)
    parser.add_argument("--cache", default=None, help="cache folder (default: a temporary one)")
    args = parser.parse_args(argv)
    cells = [Cell(SELFCHECK_CELL, {"seed": 10 * k, "band_policy": bp},
                  f"selfcheck {bp} {k}")
             for k in range(args.cells // 2) for bp in (BLIND, OPTIMAL)]
    with tempfile.TemporaryDirectory() as tmp:
        cache = args.cache or tmp
        started = time.perf_counter()
        out = run_grid(cells, cache, backend=args.backend, workers=args.workers,
                       address=args.address, desc=f"selfcheck ({args.backend})")
        wall = time.perf_counter() - started
    failed = [r for r in out if not r.ok]
    print(f"{len(out) - len(failed)} cells ok, {len(failed)} failed, {wall:.2f} s wall "
          f"({args.backend}, {args.workers} workers)")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

