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
* :func:`save_npz` / :func:`load_npz`: the ``.npz`` caches (radio maps, optima, joint plans) with
  a JSON ``meta`` entry that holds the sha256 of every array's content; a file whose arrays do
  not match their digests (a hand edit, disk trouble), or whose index arrays leave their range,
  is refused with a ValueError, so the cache rebuilds it instead of using it.
* :func:`cli_errors`: what every command line tool does with a file-system error (read-only,
  no space, permission): ``error: <path>: <what>`` on stderr and exit status 2.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = [
    "FileLock",
    "LockedError",
    "array_digest",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_files",
    "cli_errors",
    "describe_os_error",
    "file_mode",
    "file_record",
    "load_npz",
    "named_os_error",
    "remove_stale_temps",
    "save_figure",
    "save_npz",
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
        with named_os_error(path):
            write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


class named_os_error:
    """``with named_os_error(path):`` an OSError raised without a file name inside (a library
    writing to a file object: SB3's ``save_to_pkl``, ``np.savez``) is raised again naming
    ``path``, so the error says which file could not be written."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = str(path)

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> bool:
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror or str(exc), self.path) from exc
        return False


def describe_os_error(exc: OSError) -> str:
    """``<path>: <what>`` for a file-system error (the file name, then the system's message)."""
    what = exc.strerror or str(exc)
    if exc.filename is None:
        return f"{what} (the file is not known)"
    where = str(exc.filename)
    if exc.filename2 is not None:
        where += f" -> {exc.filename2}"
    return f"{where}: {what}"


def cli_errors(main: Callable[..., int]) -> Callable[..., int]:
    """Decorate a command line tool's ``main``: a file-system error (``OSError``: read-only
    folder, no space left, no permission, a missing input file) is printed as
    ``error: <path>: <what>`` and the tool returns 2, instead of a traceback."""

    @functools.wraps(main)
    def wrapped(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except OSError as exc:
            if isinstance(exc, BrokenPipeError | ConnectionError):
                raise
            print(f"error: {describe_os_error(exc)}", file=sys.stderr)
            return 2

    return wrapped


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


def array_digest(array) -> str:
    """sha256 of an array's dtype, shape and content (C order)."""
    import numpy as np

    array = np.ascontiguousarray(array)
    digest = hashlib.sha256(f"{array.dtype.str}{array.shape}".encode())
    digest.update(memoryview(array).cast("B") if array.size else b"")
    return digest.hexdigest()


def save_npz(path: str | os.PathLike, arrays: dict, meta: dict, compressed: bool = False,
             default: Callable | None = None) -> None:
    """Write ``arrays`` and ``meta`` (JSON, with ``"digests"``: every array's
    :func:`array_digest`) into one ``.npz``, atomically. ``default``: ``json.dumps``'s."""
    import numpy as np

    meta = {**meta, "digests": {name: array_digest(a) for name, a in arrays.items()}}
    payload = {"meta": np.array(json.dumps(meta, sort_keys=True, default=default)), **arrays}
    save = np.savez_compressed if compressed else np.savez

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            save(fh, **payload)

    atomic_write(path, write)


def load_npz(path: str | os.PathLike,
             ranges: dict[str, int] | None = None) -> tuple[dict, dict]:
    """``(meta, arrays)`` of a :func:`save_npz` file. ValueError names what is wrong: not an
    ``.npz`` (truncated, another format), no ``meta``, no content digests (an older file), an
    array whose content does not match its digest, or an index array of ``ranges`` (name → n)
    with an entry outside 0 .. n − 1. The file is closed whatever happens."""
    import zipfile

    import numpy as np

    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise ValueError("no meta entry")
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in data.files if name != "meta"}
    except (EOFError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise ValueError(f"not a readable .npz ({type(exc).__name__}: {exc})") from None
    digests = meta.get("digests") if isinstance(meta, dict) else None
    if not isinstance(digests, dict):
        raise ValueError("no content digests (written by an older multiuav)")
    if sorted(digests) != sorted(arrays):
        raise ValueError(f"arrays {sorted(arrays)} but digests of {sorted(digests)}")
    for name, array in arrays.items():
        if digests[name] != array_digest(array):
            raise ValueError(f"array {name} does not match its content digest")
    for name, n in (ranges or {}).items():
        got = arrays.get(name)
        if got is not None and got.size and (got.min() < 0 or got.max() >= n):
            raise ValueError(f"array {name} holds {int(got.min())}..{int(got.max())}, "
                             f"outside 0..{n - 1}")
    return meta, arrays
