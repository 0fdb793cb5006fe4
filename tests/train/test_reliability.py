"""Nothing lost under kill -9, Ctrl-C, a second process or a corrupt checkpoint.

The fault-injection test kills a real ``python -m train`` with SIGKILL at named points of its
checkpoint writes (``MULTIUAV_CHECKPOINT_FAULT``), resumes it, and compares the final model
parameters and ``eval.csv`` with those of an uninterrupted run: they must be identical.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from multiuav.fileio import FileLock, LockedError
from train.__main__ import main
from train.checkpoint import CheckpointWarning, RunDir
from train.config import TrainConfig
from train.double_dqn import DoubleDQN
from train.run import train

ROOT = Path(__file__).resolve().parents[2]
SHORT = {"scenario": "tiny", "total_timesteps": 1200, "learning_starts": 200,
         "eval_every": 400, "n_eval_episodes": 2, "n_copies": 2, "buffer_size": 2000}


def short(name: str, **extra) -> TrainConfig:
    return TrainConfig(name=name, **{**SHORT, **extra})


def params(run_dir: Path) -> dict:
    return DoubleDQN.load(run_dir / "model.zip", device="cpu").policy.state_dict()


def same_params(a: Path, b: Path) -> bool:
    pa, pb = params(a), params(b)
    return pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)


def evals(run_dir: Path) -> list[dict]:
    """eval.csv without the wall-clock column."""
    with (run_dir / "eval.csv").open() as fh:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(fh)]


def cli(config: TrainConfig, runs: Path, *extra: str, fault: str | None = None,
        **popen) -> subprocess.Popen:
    path = runs / f"{config.name}.json"
    path.write_text(json.dumps(config.to_dict()))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("MULTIUAV_CHECKPOINT_FAULT", None)
    if fault:
        env["MULTIUAV_CHECKPOINT_FAULT"] = fault
    return subprocess.Popen([sys.executable, "-m", "train", "--config", str(path), "--runs-dir",
                             str(runs), *extra], cwd=ROOT, env=env, stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, **popen)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run."""
    return train(short("ref"), runs_dir=tmp_path_factory.mktemp("ref"), progress=False)


# files@1: killed while writing the first checkpoint (the run starts again from nothing);
# files@2: in the middle of the second checkpoint's files; rename@2: complete but unpublished
# folder; published@2: published, the run folder's copies not yet refreshed; manifest@3: in the
# final checkpoint, after the training finished.
@pytest.mark.parametrize("fault", ["files@1", "files@2", "rename@2", "published@2",
                                   "manifest@3"])
def test_kill_during_checkpoint_then_resume_reproduces_the_run(tmp_path, reference, fault):
    config = short("killed")
    proc = cli(config, tmp_path, "--no-progress", fault=fault)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, err
    run_dir = tmp_path / "killed"
    partial = list((run_dir / "checkpoints").glob("*.tmp-*"))
    assert partial or fault == "published@2"
    train(config, runs_dir=tmp_path, resume=True, progress=False)
    assert same_params(reference, run_dir)
    assert evals(reference) == evals(run_dir)
    assert [int(float(r["timesteps"])) for r in evals(run_dir)] == [400, 800, 1200]
    # progress.csv: the same rows as the uninterrupted run's (none lost, none twice)
    ref_rows = (reference / "progress.csv").read_text().splitlines()
    rows = (run_dir / "progress.csv").read_text().splitlines()
    assert len(rows) == len(ref_rows)
    assert set(rows[0].split(",")) == set(ref_rows[0].split(","))  # SB3 orders keys as a set
    # nothing partial is left behind
    assert not [p for p in run_dir.rglob("*") if ".tmp-" in p.name]
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["000000000800",
                                                                          "000000001200"]

@pytest.mark.parametrize("extra", [{}, {"prioritized_replay": True, "n_steps": 3}])
def test_batched_backend_resumes_exactly(tmp_path, extra):
    """The batched env backend's state (every row's episode, RNGs, copy seeds) is in the
    checkpoint too, and so are prioritised replay's priorities and generator: killed
    mid-checkpoint and resumed, it ends as the uninterrupted run."""
    config = short("batched", env_backend="batched", **extra)
    ref = train(config, runs_dir=tmp_path / "ref", progress=False)
    proc = cli(config, tmp_path, "--no-progress", fault="files@2")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, err
    train(config, runs_dir=tmp_path, resume=True, progress=False)
    assert same_params(ref, tmp_path / "batched")
    assert evals(ref) == evals(tmp_path / "batched")


def test_ctrl_c_writes_a_checkpoint_and_prints_the_resume_command(tmp_path, reference):
    config = short("interrupted")
    proc = cli(config, tmp_path)  # with the progress bar, like a user
    run = RunDir(tmp_path / "interrupted")
    deadline = time.monotonic() + 120
    while run.latest(clean=False) is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "resume with: python -m train --config" in err and "--resume" in err
    step = run.latest(clean=False).step
    assert 400 <= step < 1200
    assert main(["--config", str(tmp_path / "interrupted.json"), "--runs-dir", str(tmp_path),
                 "--resume", "--no-progress"]) == 0
    assert same_params(reference, run.path)
    assert evals(reference) == evals(run.path)


def test_resume_of_a_finished_run_says_so(reference, capsys):
    config = short("ref")
    assert main(["--config", str(_write(config, reference.parent)), "--runs-dir",
                 str(reference.parent), "--resume"]) == 0
    out = capsys.readouterr()
    assert "is already finished (1200 of 1200 steps)" in out.err
    assert "final  step 1200" in out.out and "best" in out.out
    assert str(reference / "model.zip") in out.out
    assert main(["--config", str(_write(config, reference.parent)), "--runs-dir",
                 str(reference.parent), "--resume", "--no-progress"]) == 0
    assert "is already finished" in capsys.readouterr().err  # said without the bar too


def _write(config: TrainConfig, folder: Path) -> Path:
    path = folder / f"{config.name}.json"
    path.write_text(json.dumps(config.to_dict()))
    return path


def test_second_process_is_refused_and_a_dead_holder_does_not_block(tmp_path):
    config = short("locked", total_timesteps=400)
    run_dir = tmp_path / "locked"
    with FileLock(run_dir / ".lock"), pytest.raises(LockedError, match=f"pid {os.getpid()}"):
        train(config, runs_dir=tmp_path, progress=False)
    # a holder killed with SIGKILL leaves the file; the kernel released its lock
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from multiuav.fileio import FileLock; "
        f"lock = FileLock({str(run_dir / '.lock')!r}).acquire(); print('held', flush=True); "
        "time.sleep(60)")], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(LockedError, match=f"pid {holder.pid}"):
        train(config, runs_dir=tmp_path, progress=False)
    holder.kill()
    holder.wait()
    assert (run_dir / ".lock").exists()
    train(config, runs_dir=tmp_path, progress=False)
    assert not (run_dir / ".lock").exists()


def test_cli_refuses_a_locked_run_with_the_pid(tmp_path, capsys):
    config = short("cli_locked", total_timesteps=400)
    with FileLock(tmp_path / "cli_locked" / ".lock"):
        assert main(["--config", str(_write(config, tmp_path)), "--runs-dir", str(tmp_path),
                     "--no-progress"]) == 2
    assert f"in use by another process (pid {os.getpid()}" in capsys.readouterr().err


def test_resume_refuses_changes_unless_forced(tmp_path):
    config = short("changed", total_timesteps=800)
    run_dir = train(config, runs_dir=tmp_path, progress=False)
    longer = config.replace(total_timesteps=1200)
    with pytest.raises(ValueError, match=r"total_timesteps: 800 -> 1200.*--force"):
        train(longer, runs_dir=tmp_path, resume=True, progress=False)
    scenario = json.loads((run_dir / "scenario.json").read_text())
    scenario["episode"]["max_moves"] += 1
    (run_dir / "scenario.json").write_text(json.dumps(scenario))
    with pytest.raises(ValueError, match=r"scenario\.json differs"):
        train(config, runs_dir=tmp_path, resume=True, progress=False)
    meta = json.loads((run_dir / "meta.json").read_text())
    (run_dir / "meta.json").write_text(json.dumps({**meta, "multiuav": "0.0.1"}))
    with pytest.raises(ValueError, match=r"trained with multiuav 0\.0\.1"):
        train(config, runs_dir=tmp_path, resume=True, progress=False)
    # forced: continues (and logs append: the earlier evaluations stay, none twice)
    train(longer, runs_dir=tmp_path, resume=True, force=True, progress=False)
    assert [int(float(r["timesteps"])) for r in evals(run_dir)] == [400, 800, 1200]
    assert json.loads((run_dir / "config.json").read_text())["total_timesteps"] == 1200
    assert len(list(run_dir.glob("events.out.tfevents.*"))) == 2  # one per session


def test_corrupt_or_partial_checkpoints_are_skipped(tmp_path):
    config = short("corrupt", total_timesteps=800)
    run_dir = train(config, runs_dir=tmp_path, progress=False)
    run = RunDir(run_dir)
    latest = run.latest()
    assert latest.step == 800
    buffer = latest.file("replay_buffer.pkl")
    buffer.write_bytes(buffer.read_bytes()[:-10])
    # a partial folder of a dead process (pid 2**22 + 1 is above Linux's pid_max)
    partial = run.checkpoints / f"000000001200.tmp-{2**22 + 1}-x"
    partial.mkdir()
    (partial / "model.zip").write_bytes(b"half")
    with pytest.warns(CheckpointWarning, match="replay_buffer.pkl has"):
        assert run.latest().step == 400
    assert not partial.exists() and not latest.path.exists()
    # the run continues from 400 and ends where it would have
    train(config.replace(total_timesteps=800), runs_dir=tmp_path, resume=True, progress=False)
    assert [int(float(r["timesteps"])) for r in evals(run_dir)] == [400, 800]


def test_a_run_without_checkpoint_restarts_and_names_cannot_escape(tmp_path):
    run_dir = tmp_path / "fresh"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps(short("fresh").to_dict()))
    (run_dir / "model.zip.tmp-99999999-abc.zip").write_bytes(b"left by kill -9")
    with pytest.raises(ValueError, match="already holds a run; pass --resume"):
        train(short("fresh", total_timesteps=400), runs_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="differs"):  # config.json says 1200 steps
        train(short("fresh", total_timesteps=400), runs_dir=tmp_path, resume=True,
              progress=False)
    (run_dir / "model.zip").write_bytes(b"an old layout's model")  # and no checkpoints/
    with pytest.warns(UserWarning, match="no complete checkpoint.*from the start"):
        train(short("fresh"), runs_dir=tmp_path, resume=True, progress=False)
    assert [int(float(r["timesteps"])) for r in evals(run_dir)] == [400, 800, 1200]
    assert not list(run_dir.glob("*.tmp-*"))
    with pytest.raises(ValueError, match="plain folder name"):
        short("../../x")


@pytest.mark.parametrize("setting,match", [
    ("learning_rate=abc", "learning_rate must be a finite number"),
    ("net_arch=5", "net_arch must be a list"),
    ("obs_features=[]", "obs_features must list at least one feature"),
    ("name=../escape", "plain folder name"),
])
def test_cli_bad_settings_are_named(tmp_path, capsys, setting, match):
    assert main(["--config", "tiny_smart", "--runs-dir", str(tmp_path), "--set", setting]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
