"""Atomic file writes, folder locks and the cleanup of what a killed process left behind.

* :func:`atomic_write`: write a temporary file beside the target, fsync, then ``os.replace``, so
  a crash or interrupt never leaves a half-written cache file, checkpoint, figure or result. The
  temporary file is named ``<name>.tmp-<pid>-<random><suffix>`` (it keeps the target's suffix:
  matplotlib picks the format from it, SB3 appends ``.zip`` to names without it), is removed on
  failure, and gets the mode an ordinary ``open`` would give (0o666 minus the umask; ``mkstemp``
  alone makes it 0600, which locks other users out of a shared cache).
* :func:`remove_stale_temps`: remove the temporary files of processes that no longer run (a
  ``kill -9`` during a write leaves one behind).
* :class:`FileLock`: an exclusive lock on a lock file (``fcntl.flock``) that names its holder's
  pid. The kernel releases it when the holder dies, however it dies, so a lock of a dead process
  never blocks anyone (a stale lock is simply taken over). POSIX only; elsewhere it locks nothing.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = [
    "FileLock",
    "LockedError",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_files",
    "file_mode",
    "file_record",
    "remove_stale_temps",
    "save_figure",
]

_TEMP = re.compile(r"\.tmp-(\d+)-[^/]*$")


def file_mode(directory: bool = False) -> int:
    """The mode ``open(path, "w")`` (``os.mkdir`` with ``directory``) gives a new file (folder):
    0o666 (0o777) minus the process umask."""
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if directory else 0o666) & ~umask


def atomic_write(path: str | os.PathLike, write: Callable[[str], object]) -> None:
    """Call ``write(tmp_path)`` to create the file, then move it onto ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.tmp-{os.getpid()}-",
                               suffix=path.suffix)
    os.close(fd)
    try:
        os.chmod(tmp, file_mode())
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def file_record(path: str | os.PathLike) -> dict:
    """``{"size": bytes, "sha256": hex digest}`` of a file (for manifests)."""
    import hashlib

    with open(path, "rb") as fh:
        digest = hashlib.file_digest(fh, "sha256").hexdigest()
    return {"size": os.path.getsize(path), "sha256": digest}


def check_files(directory: str | os.PathLike, records: dict[str, dict]) -> list[str]:
    """What is wrong with the files of ``records`` (name → :func:`file_record`) in
    ``directory``: one line per missing file or file of another size or hash; [] if none."""
    problems = []
    for name, want in records.items():
        path = Path(directory) / name
        if not path.is_file():
            problems.append(f"{name} is missing")
            continue
        size = path.stat().st_size
        if size != want.get("size"):
            problems.append(f"{name} has {size} bytes, expected {want.get('size')}")
        elif file_record(path)["sha256"] != want.get("sha256"):
            problems.append(f"{name} has another sha256 than recorded")
    return problems


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's) or cannot tell: keep its files
    return True


def remove_stale_temps(directory: str | os.PathLike, min_age_s: float = 0.0) -> list[Path]:
    """Remove the temporary files (:func:`atomic_write`) and folders (``*.tmp-<pid>-*``) in
    ``directory`` whose process is no longer running; return what was removed. Files of live
    processes (this one included) are kept; errors (another user's files) are ignored.
    ``min_age_s``: keep entries modified more recently (a folder shared between machines: a pid
    that is not running here may be running on another one)."""
    import shutil
    import time

    removed = []
    try:
        entries = list(Path(directory).iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _TEMP.search(entry.name)
        if match is None or _alive(int(match.group(1))):
            continue
        try:
            if min_age_s > 0 and time.time() - entry.lstat().st_mtime < min_age_s:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
        except OSError:
            pass
    return removed


class LockedError(RuntimeError):
    """Another running process holds the lock; the message names its pid."""


class FileLock:
    """Exclusive lock on ``path`` (created if needed) while a process works on a folder.

    ``acquire()`` (or ``with FileLock(path, what):``) never waits: if another process holds the
    lock it raises :class:`LockedError` naming ``what``, the holder's pid and the lock file. The
    holder's pid is written into the file. ``release()`` removes the file (while still holding
    the lock, so a process that opened it meanwhile notices and retries on the new file).
    """

    def __init__(self, path: str | os.PathLike, what: str | None = None) -> None:
        self.path = Path(path)
        self.what = what or f"{self.path.with_suffix('')}"
        self._fh = None

    def acquire(self) -> FileLock:
        try:
            import fcntl
        except ImportError:  # not POSIX: no locking
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            fh = open(self.path, "a+")  # noqa: SIM115 - held until release()
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                pid = fh.read().strip() or "unknown"
                fh.close()
                raise LockedError(
                    f"{self.what} is in use by another process (pid {pid}; lock file "
                    f"{self.path}); wait for it to finish or stop it") from None
            try:
                same = os.fstat(fh.fileno()).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                fh.seek(0)
                fh.truncate()
                fh.write(f"{os.getpid()}\n")
                fh.flush()
                self._fh = fh
                return self
            fh.close()  # the holder removed the file while we waited: lock the new one
        raise LockedError(f"could not lock {self.path}")

    def release(self) -> None:
        if self._fh is not None:
            self.path.unlink(missing_ok=True)
            self._fh.close()
            self._fh = None

    @property
    def held(self) -> bool:
        return self._fh is not None

    def __enter__(self) -> FileLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """Save a matplotlib figure atomically (format from the suffix) and close it."""
    import matplotlib.pyplot as plt

    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight"))
    finally:
        plt.close(fig)
