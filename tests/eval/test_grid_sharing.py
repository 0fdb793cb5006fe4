"""Grids that share a cache wait for a cell another process holds; a cell's record is checked
against its schema, and each corrupt cell is reported once."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from eval.grid import Cell, _store, run_grid
from eval.tasks import collect, run_cells
from multiuav.fileio import FileLock

ROOT = Path(__file__).resolve().parents[2]
NOOP = Cell("eval.grid:noop_cell", {"i": 1}, "noop 1")
SCRIPTED = Cell("eval.tasks:selfcheck_cell", {"seed": 3, "episodes": 2}, "scripted 3")


def test_a_cell_held_by_another_grid_is_waited_for_then_taken_from_the_cache(tmp_path, capsys):
    holder = FileLock(tmp_path / f"{NOOP.key}.lock").acquire()  # the other grid computes it

    def other_grid_finishes() -> None:
        time.sleep(1.0)
        _store(tmp_path, NOOP, {"result": {"files": [], "value": "from the other grid"},
                                "files": {}})
        holder.release()

    thread = threading.Thread(target=other_grid_finishes)
    thread.start()
    try:
        (result,) = run_grid([NOOP], tmp_path, backend="serial", progress=False, wait_s=60)
    finally:
        thread.join()
    assert result.status == "cached" and result.result["value"] == "from the other grid"
    err = capsys.readouterr().err
    assert f"in use by another process (pid {os.getpid()}" in err and "waiting" in err


@pytest.mark.parametrize("backend", ["serial", "local"])
def test_a_cell_held_too_long_fails_with_a_message_and_the_others_run(tmp_path, backend):
    other = Cell("eval.grid:noop_cell", {"i": 2}, "noop 2")
    with FileLock(tmp_path / f"{NOOP.key}.lock"):
        results = run_grid([NOOP, other], tmp_path, backend=backend, workers=2,
                           progress=False, wait_s=0.5)
    held, free = results
    assert free.status == "done"
    assert held.status == "failed" and "waited 0.5 s for another process" in held.error
    assert f"pid {os.getpid()}" in held.error
    (again,) = run_grid([NOOP], tmp_path, backend="serial", progress=False, wait_s=0.5)
    assert again.status == "done"  # the lock is free again: computed


def test_two_grid_processes_share_one_cache(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cache = tmp_path / "cache"
    command = [sys.executable, "-m", "eval.grid", "--cells", "6", "--workers", "1",
               "--cache", str(cache)]
    procs = [subprocess.Popen(command, env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert "6 cells ok, 0 failed" in out
    assert len(list(cache.glob("*/result.json"))) == 6
    assert not list(cache.glob("*.lock"))  # every lock let go


def test_a_cell_record_must_fit_its_schema():
    from eval.grid import record_problem

    good = {"key": NOOP.key, "fn": NOOP.fn, "files": ["a.csv"],
            "file_records": {"a.csv": {"size": 3, "sha256": "0" * 64}}}
    assert record_problem(good, NOOP) is None
    assert record_problem({**good, "file_records": None}, NOOP) is None  # an older cell
    for bad, says in (({**good, "files": 5}, "must be a list of file names"),
                      ({**good, "files": ["../x"]}, "must be a list of file names"),
                      ({**good, "files": ["a.csv", "a.csv"]}, "twice"),
                      ({**good, "files": []}, "name different files"),
                      ({**good, "file_records": {"a.csv": {"size": "3"}}}, "is not {size"),
                      ({**good, "key": "other"}, "another cell"),
                      ([1], "not an object")):
        assert says in record_problem(bad, NOOP), bad


def _edit_record(cell_dir: Path, **changes) -> None:
    path = cell_dir / "result.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


def test_a_record_whose_files_entry_is_not_a_list_is_recomputed_and_warned_once(tmp_path,
                                                                               capsys):
    results, rows, _ = run_cells([SCRIPTED], tmp_path, "t", backend="serial", progress=False)
    _edit_record(results[0].directory, files=5)
    again, rows_again, _ = run_cells([SCRIPTED], tmp_path, "t", backend="serial",
                                     progress=False)
    assert again[0].status == "done" and rows_again == rows
    err = capsys.readouterr().err
    assert err.count("is corrupt") == 1, err  # load_cell is called twice: warned once
    assert "must be a list of file names" in err


def test_a_record_without_episodes_csv_never_drops_that_cell_silently(tmp_path, capsys):
    results, _, _ = run_cells([SCRIPTED], tmp_path, "t", backend="serial", progress=False)
    record = json.loads((results[0].directory / "result.json").read_text())
    files = [f for f in record["files"] if f != "episodes.csv"]
    _edit_record(results[0].directory, files=files)  # the records still name it: corrupt
    again, _, _ = run_cells([SCRIPTED], tmp_path, "t", backend="serial", progress=False)
    assert again[0].status == "done"
    records = {k: v for k, v in record["file_records"].items() if k != "episodes.csv"}
    _edit_record(again[0].directory, files=files, file_records=records)  # both edited
    (cached,) = run_grid([SCRIPTED], tmp_path, backend="serial", progress=False)
    with pytest.raises(ValueError, match=r"lists no episodes.csv"):
        collect([cached], "episodes.csv")
