"""File-system errors (read-only folder, no space left, not a folder) reach the user as
``error: <path>: <what>`` with exit status 2, naming the file, never as a traceback."""

from __future__ import annotations

import errno
import json

import pytest

import multiuav.fileio as fileio

SHORT = {"name": "short", "scenario": "tiny", "total_timesteps": 800, "learning_starts": 200,
         "eval_every": 400, "n_eval_episodes": 2, "n_copies": 2, "buffer_size": 2000}


def _config(tmp_path, data: dict) -> str:
    path = tmp_path / "config.json"
    path.write_text(json.dumps(data))
    return str(path)


def test_no_space_while_sb3_writes_names_the_file_and_the_run_resumes(tmp_path, monkeypatch,
                                                                       capsys):
    import stable_baselines3.common.off_policy_algorithm as opa

    from train.__main__ import main
    from train.rundir import run_problem

    def full_disk(path, obj, verbose=0):  # SB3's save_to_pkl writing into a file object
        with open(path, "wb") as fh:
            fh.write(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")

    config = _config(tmp_path, SHORT)
    runs = str(tmp_path / "runs")
    monkeypatch.setattr(opa, "save_to_pkl", full_disk)
    assert main(["--config", config, "--runs-dir", runs, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "error: " in err and "replay_buffer.pkl: No space left on device" in err
    assert "Traceback" not in err
    monkeypatch.undo()
    assert main(["--config", config, "--runs-dir", runs, "--no-progress", "--resume"]) == 0
    assert run_problem(tmp_path / "runs" / "short") is None


@pytest.fixture
def read_only(monkeypatch):
    """Every atomic write fails as on a read-only file system."""

    def refuse(dir=None, prefix="", suffix="", **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", f"{dir}/{prefix}{suffix}")

    monkeypatch.setattr(fileio.tempfile, "mkstemp", refuse)


def test_train_dyna_on_a_read_only_folder(tmp_path, read_only, capsys):
    from train.dyna.__main__ import main

    assert main(["--config", "dyna/tiny_smart", "--runs-dir", str(tmp_path),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "dyna.json" in err and "Read-only file system" in err


def test_train_on_a_read_only_folder(tmp_path, read_only, capsys):
    from train.__main__ import main

    assert main(["--config", _config(tmp_path, SHORT), "--runs-dir", str(tmp_path / "runs"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Read-only file system" in err
    assert "config.json" in err


def test_a_grid_cache_on_a_read_only_folder(tmp_path, read_only, capsys):
    from eval.grid import main

    assert main(["--backend", "serial", "--cells", "2", "--cache", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "error: " in err and "Read-only file system" in err and str(tmp_path) in err


def test_a_grid_out_folder_that_is_a_file(tmp_path, capsys):
    from eval.reproduce import main

    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["--profile", "smoke", "--scenario", "tiny", "--out", str(blocker / "out"),
                 "--cache", str(tmp_path / "cache"), "--workers", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"error: {blocker}" in err and "Not a directory" in err
