"""``python -m train.compare A B``: are two run folders the same run? Wall-clock time left out.

    python -m train.compare runs/a runs/b

What is compared, file by file (a file that only one folder has is a difference):

* the configs (``config.json``, ``dyna.json``, ``cu.json``, ``tabular.json``) and
  ``scenario.json``, as JSON, naming each field that differs;
* ``eval.csv``, ``onpolicy.csv`` and ``progress.csv`` row by row, without the columns that hold
  wall-clock or CPU time (:data:`CLOCK_COLUMNS`, and ``time/*`` of ``progress.csv``);
* ``model.zip`` and ``best_model.zip`` entry by entry (the weights, the optimizer state, SB3's
  ``data``), without ``start_time`` in ``data`` (files written before it was left out);
* ``radio_map_estimate.npz`` array by array.

Not compared: ``meta.json`` (its ``started`` is the start time, its ``git_commit`` the code's
version), TensorBoard event files (wall time in every event), ``manifest.json`` (it records the
files above) and ``checkpoints/``. Exit status: 0 the same run, 1 different, 2 bad input.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from multiuav.fileio import cli_errors
from train.rundir import changed_fields

__all__ = ["CLOCK_COLUMNS", "compare_runs", "main"]

#: Columns of a run's CSV files that hold wall-clock or CPU time.
CLOCK_COLUMNS = ("wall_s", "cpu_s")
_JSON = ("config.json", "dyna.json", "cu.json", "tabular.json", "scenario.json")
_CSV = ("eval.csv", "onpolicy.csv", "progress.csv")
_ZIP = ("model.zip", "best_model.zip")
_NPZ = ("radio_map_estimate.npz",)


def _json_diff(a: Path, b: Path) -> str | None:
    x, y = json.loads(a.read_text()), json.loads(b.read_text())
    if x == y:
        return None
    if isinstance(x, dict) and isinstance(y, dict):
        return changed_fields(x, y)
    return "the contents differ"


def _rows(path: Path) -> list[dict]:
    with path.open() as fh:
        return [{k: v for k, v in row.items()
                 if k not in CLOCK_COLUMNS and not k.startswith("time/")}
                for row in csv.DictReader(fh)]


def _csv_diff(a: Path, b: Path) -> str | None:
    x, y = _rows(a), _rows(b)
    if x == y:
        return None
    if len(x) != len(y):
        return f"{len(x)} rows != {len(y)} rows"
    for i, (r, s) in enumerate(zip(x, y, strict=True)):
        if r != s:
            keys = sorted(k for k in set(r) | set(s) if r.get(k) != s.get(k))
            return f"row {i + 1} differs in {', '.join(keys)}"
    return None


def _zip_diff(a: Path, b: Path) -> str | None:
    with zipfile.ZipFile(a) as x, zipfile.ZipFile(b) as y:
        names = sorted(set(x.namelist()) | set(y.namelist()))
        differ = []
        for name in names:
            if name not in x.namelist() or name not in y.namelist():
                differ.append(f"{name} (in one only)")
                continue
            p, q = x.read(name), y.read(name)
            if name == "data":
                p, q = json.loads(p), json.loads(q)
                p.pop("start_time", None)
                q.pop("start_time", None)
            if p != q:
                differ.append(name)
    return f"entries {', '.join(differ)} differ" if differ else None


def _npz_diff(a: Path, b: Path) -> str | None:
    with open(a, "rb") as fa, open(b, "rb") as fb, np.load(fa) as x, np.load(fb) as y:
        names = sorted(set(x.files) | set(y.files))
        differ = [n for n in names if n not in x.files or n not in y.files
                  or not np.array_equal(x[n], y[n])]
    return f"arrays {', '.join(differ)} differ" if differ else None


def compare_runs(a: str | Path, b: str | Path) -> list[str]:
    """One line per difference between the run folders ``a`` and ``b`` ([] : the same run)."""
    a, b = Path(a), Path(b)
    for folder in (a, b):
        if not folder.is_dir():
            raise ValueError(f"{folder}: not a run folder")
    out = []
    for names, diff in ((_JSON, _json_diff), (_CSV, _csv_diff), (_ZIP, _zip_diff),
                        (_NPZ, _npz_diff)):
        for name in names:
            here, there = (a / name).is_file(), (b / name).is_file()
            if not here and not there:
                continue
            if here != there:
                out.append(f"{name}: only in {a if here else b}")
                continue
            try:
                problem = diff(a / name, b / name)
            except (ValueError, KeyError, zipfile.BadZipFile, csv.Error) as exc:
                problem = f"cannot be compared ({type(exc).__name__}: {exc})"
            if problem is not None:
                out.append(f"{name}: {problem}")
    return out


@cli_errors
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.compare",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("a", help="a run folder")
    parser.add_argument("b", help="another run folder")
    args = parser.parse_args(argv)
    try:
        differences = compare_runs(args.a, args.b)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not differences:
        print(f"{args.a} and {args.b}: identical runs (wall-clock time left out)")
        return 0
    print(f"{args.a} and {args.b} differ:")
    for line in differences:
        print(f"  {line}")
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
