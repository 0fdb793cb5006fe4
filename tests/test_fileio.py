"""multiuav.fileio: atomic writes with umask modes, stale temporary files, folder locks."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from multiuav.fileio import (
    FileLock,
    LockedError,
    atomic_write_text,
    check_files,
    file_record,
    remove_stale_temps,
)

DEAD_PID = 2**22 + 1  # above Linux's pid_max: no such process


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_writes_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == mode
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_only_temporary_files_of_dead_processes_are_removed(tmp_path):
    dead = tmp_path / f"model.zip.tmp-{DEAD_PID}-abc.zip"
    dead_dir = tmp_path / f"000000000400.tmp-{DEAD_PID}-xyz"
    live = tmp_path / f"model.zip.tmp-{os.getpid()}-abc.zip"
    plain = tmp_path / "model.zip"
    for path in (dead, live, plain):
        path.write_text("x")
    dead_dir.mkdir()
    (dead_dir / "state.pkl").write_text("x")
    assert sorted(remove_stale_temps(tmp_path)) == sorted([dead, dead_dir])
    assert live.exists() and plain.exists()
    assert remove_stale_temps(tmp_path / "missing") == []


def test_file_records_detect_changes(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("a,b\n1,2\n")
    records = {"a.csv": file_record(path)}
    assert check_files(tmp_path, records) == []
    path.write_text("a,b\n1,3\n")  # same size, other content
    assert check_files(tmp_path, records) == ["a.csv has another sha256 than recorded"]
    path.write_text("a,b\n")
    assert "a.csv has 4 bytes, expected 8" in check_files(tmp_path, records)
    path.unlink()
    assert check_files(tmp_path, records) == ["a.csv is missing"]


def test_lock_names_the_holder_and_a_killed_holder_never_blocks(tmp_path):
    lock_file = tmp_path / "run" / ".lock"
    with FileLock(lock_file, "run folder X") as held:
        assert held.held and lock_file.read_text().strip() == str(os.getpid())
        with pytest.raises(LockedError, match=rf"run folder X is in use .*pid {os.getpid()}"):
            FileLock(lock_file, "run folder X").acquire()
    assert not lock_file.exists()
    code = (f"from multiuav.fileio import FileLock; lock = FileLock({str(lock_file)!r})"
            ".acquire(); print('held', flush=True); import time; time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(LockedError, match=f"pid {holder.pid}"):
        FileLock(lock_file).acquire()
    holder.kill()  # SIGKILL: no cleanup; the file stays, the kernel drops the lock
    holder.wait()
    assert lock_file.exists()
    with FileLock(lock_file):
        assert lock_file.read_text().strip() == str(os.getpid())
