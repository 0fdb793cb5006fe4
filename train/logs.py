"""The SB3 logger of a run folder: ``progress.csv`` continued across resumes, and TensorBoard.

:func:`run_logger` gives the logger :func:`train.run.train` records into (episode return,
arrival rate, % radio failures, switches per episode of the recent training episodes; every
greedy evaluation; SB3's own loss, ε, ...): :class:`AppendingCSV` (``progress.csv``) and SB3's
TensorBoard output format, both in the run folder.
"""

from __future__ import annotations

import os
from pathlib import Path

from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, make_output_format

from multiuav.fileio import atomic_write_text

__all__ = ["AppendingCSV", "run_logger"]


class AppendingCSV(KVWriter):
    """SB3's CSV log (``progress.csv``) continued across resumes: the first ``keep_rows`` data
    rows of an existing file are kept (those the checkpoint had seen; later rows came from a
    process that was killed and are written again), new rows are appended. Keys as in SB3's
    ``CSVOutputFormat``: a new key widens the header and every earlier row. ``n_rows``: the data
    rows in the file (what a checkpoint keeps)."""

    def __init__(self, path: Path, keep_rows: int) -> None:
        lines = path.read_text().splitlines(keepends=True) if path.is_file() else []
        header, rows = (lines[0], lines[1:1 + keep_rows]) if lines and keep_rows else ("", [])
        rows = [r for r in rows if r.endswith("\n")]
        atomic_write_text(path, header + "".join(rows))
        self._format = CSVOutputFormat.__new__(CSVOutputFormat)
        self._format.file = open(path, "r+")  # noqa: SIM115 - closed by close()
        self._format.file.seek(0, os.SEEK_END)
        self._format.keys = header.rstrip("\n").split(",") if header else []
        self._format.separator, self._format.quotechar = ",", '"'
        self.n_rows = len(rows)

    def write(self, key_values, key_excluded, step: int = 0) -> None:
        self._format.write(key_values, key_excluded, step)
        self.n_rows += 1

    def close(self) -> None:
        self._format.close()


def run_logger(run_dir: Path, csv: AppendingCSV) -> Logger:
    """SB3's ``Logger`` writing to ``csv`` and to TensorBoard event files in ``run_dir``."""
    return Logger(str(run_dir), [csv, make_output_format("tensorboard", str(run_dir))])
