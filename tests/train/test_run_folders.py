"""The run-folder protocol of every learner: a lock, a manifest written last, resume or restart
under the same name, refusal of a differing config, evaluation tools that refuse an unfinished
run, and run artefacts that two identical runs write byte for byte."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from multiuav.fileio import FileLock
from tests.train.test_cu import QUICK_CU
from tests.train.test_dyna import QUICK_DYNA
from train.config import TrainConfig
from train.cu.config import CUConfig
from train.cu.loop import train_cu
from train.dyna.__main__ import main as dyna_main
from train.dyna.config import DynaConfig
from train.dyna.loop import train_dyna
from train.run import train

RUN_MANIFEST = "manifest.json"  # train.rundir.RUN_MANIFEST
SHORT = {"scenario": "tiny", "total_timesteps": 800, "learning_starts": 200,
         "eval_every": 400, "n_eval_episodes": 2, "n_copies": 2, "buffer_size": 2000}


def quick_dyna(name: str = "d") -> DynaConfig:
    return DynaConfig.from_file("dyna/tiny_smart").replace(
        name=name, **QUICK_DYNA, ddqn={"n_eval_episodes": 2, "batch_size": 32})


@pytest.fixture(scope="module")
def dyna_run(tmp_path_factory) -> Path:
    return train_dyna(quick_dyna(), runs_dir=tmp_path_factory.mktemp("dyna"), progress=False)


@pytest.fixture(scope="module")
def train_run(tmp_path_factory) -> Path:
    return train(TrainConfig(name="t", **SHORT), runs_dir=tmp_path_factory.mktemp("train"),
                 progress=False)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ------------------------------------------------------------------ the lock


def test_a_dyna_run_folder_is_locked_while_it_trains(tmp_path):
    holder = FileLock(tmp_path / "d" / ".lock").acquire()  # another process training "d"
    try:
        with pytest.raises(ValueError, match="in use by another process"):
            train_dyna(quick_dyna(), runs_dir=tmp_path, progress=False)
        assert not (tmp_path / "d" / "dyna.json").exists()  # nothing of the second run
    finally:
        holder.release()


def test_a_cu_run_folder_is_locked_while_it_trains(tmp_path):
    config = CUConfig.from_file("cu/tiny_smart_n3").replace(name="c", **QUICK_CU)
    with FileLock(tmp_path / "c" / ".lock"), pytest.raises(ValueError, match="in use by"):
        train_cu(config, runs_dir=tmp_path, progress=False)


def test_a_tabular_run_folder_is_locked_and_finished_by_its_manifest(tmp_path):
    from train.rundir import run_problem
    from train.tabular import run_tabular

    out = tmp_path / "tab"
    with FileLock(out / ".lock"), pytest.raises(ValueError, match="in use by another process"):
        run_tabular("tiny", "T3", 2048, n_flights=256, eval_every=2048, eval_episodes=2,
                    out=out)
    run_tabular("tiny", "T3", 2048, n_flights=256, eval_every=2048, eval_episodes=2, out=out)
    assert run_problem(out) is None
    with pytest.raises(ValueError, match="already holds a finished run"):
        run_tabular("tiny", "T3", 2048, n_flights=256, eval_every=2048, eval_episodes=2,
                    out=out)


# ------------------------------------------------------------------ the manifest


def test_every_learner_writes_its_manifest_last(dyna_run, train_run):
    from train.rundir import run_problem

    for run, kind in ((dyna_run, "dyna"), (train_run, "train")):
        manifest = json.loads((run / RUN_MANIFEST).read_text())
        assert manifest["kind"] == kind and manifest["finished"] is True
        assert "model.zip" in manifest["files"] and "eval.csv" in manifest["files"]
        assert run_problem(run) is None
    assert "radio_map_estimate.npz" in json.loads((dyna_run / RUN_MANIFEST).read_text())["files"]


def test_eval_tools_refuse_an_unfinished_run(dyna_run, tmp_path, capsys):
    from eval.against_optimum import main as against_optimum_main
    from train.policy import TrainedPolicy

    killed = tmp_path / "killed"
    shutil.copytree(dyna_run, killed)
    (killed / RUN_MANIFEST).unlink()  # a run killed after its first evaluation
    assert against_optimum_main([str(killed), "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert "has not finished" in err and "--allow-unfinished" in err
    with pytest.raises(ValueError, match="has not finished"):
        TrainedPolicy.load(killed)
    assert against_optimum_main([str(killed), "--episodes", "2", "--allow-unfinished"]) == 0
    out = capsys.readouterr()
    assert "UNFINISHED" in out.out and "scored UNFINISHED" in out.err


def test_a_run_altered_after_it_finished_is_refused(train_run, tmp_path):
    from train.rundir import check_finished

    copy = tmp_path / "altered"
    shutil.copytree(train_run, copy)
    with open(copy / "model.zip", "ab") as fh:  # a model replaced or edited after the run
        fh.write(b"edited")
    with pytest.raises(ValueError, match=r"model\.zip has"):
        check_finished(copy)
    (copy / RUN_MANIFEST).write_text("{not json")
    with pytest.raises(ValueError, match="unreadable"):
        check_finished(copy)


# ------------------------------------------------------------------ restart and refusal


def test_a_killed_dyna_run_restarts_under_its_name(dyna_run, tmp_path, capsys):
    from train.rundir import run_problem

    killed = tmp_path / "d"
    shutil.copytree(dyna_run, killed)
    (killed / RUN_MANIFEST).unlink()
    (killed / "radio_map_estimate.npz").unlink()  # killed before its map was written
    again = train_dyna(quick_dyna(), runs_dir=tmp_path, progress=False)
    assert "restarting the unfinished run" in capsys.readouterr().err
    assert run_problem(again) is None
    assert (again / "eval.csv").read_text().splitlines()[0] == \
        (dyna_run / "eval.csv").read_text().splitlines()[0]
    assert _sha(again / "model.zip") == _sha(dyna_run / "model.zip")  # the same run again


def test_an_unfinished_run_of_another_config_is_refused_unless_forced(dyna_run, tmp_path,
                                                                      capsys):
    killed = tmp_path / "d"
    shutil.copytree(dyna_run, killed)
    (killed / RUN_MANIFEST).unlink()
    config = quick_dyna().replace(ddqn={"seed": 5})
    with pytest.raises(ValueError, match=r"unfinished run of another config: its dyna.json "
                                         r"differs .*seed"):
        train_dyna(config, runs_dir=tmp_path, progress=False)
    (killed / "dyna.json").write_text("x")  # unreadable: refused too, never ignored
    with pytest.raises(ValueError, match=r"dyna.json is not valid JSON"):
        train_dyna(config, runs_dir=tmp_path, progress=False)
    path = tmp_path / "dyna.json"
    path.write_text(json.dumps(config.to_dict()))
    assert dyna_main(["--config", str(path), "--runs-dir", str(tmp_path), "--no-progress",
                      "--force"]) == 0
    assert json.loads((killed / "dyna.json").read_text())["ddqn"]["seed"] == 5


def test_an_unreadable_config_json_does_not_turn_the_resume_check_off(tmp_path):
    config = TrainConfig(name="short", **{**SHORT, "total_timesteps": 400})
    train(config, runs_dir=tmp_path, progress=False)
    (tmp_path / "short" / "config.json").write_text("x")
    with pytest.raises(ValueError, match=r"config.json is not valid JSON"):
        train(config.replace(learning_rate=0.01), runs_dir=tmp_path, resume=True,
              progress=False)
    assert (tmp_path / "short" / "config.json").read_text() == "x"  # not rewritten


def test_an_unreadable_meta_json_does_not_skip_the_version_check(tmp_path):
    config = TrainConfig(name="short", **{**SHORT, "total_timesteps": 400})
    train(config, runs_dir=tmp_path, progress=False)
    (tmp_path / "short" / "meta.json").write_text("{")
    with pytest.raises(ValueError, match=r"meta.json is not valid JSON"):
        train(config, runs_dir=tmp_path, resume=True, progress=False)


def test_a_truncated_scenario_json_is_called_unreadable(tmp_path):
    config = TrainConfig(name="short", **{**SHORT, "total_timesteps": 400})
    train(config, runs_dir=tmp_path, progress=False)
    path = tmp_path / "short" / "scenario.json"
    path.write_text(path.read_text()[:40])
    with pytest.raises(ValueError, match=r"scenario.json is not valid JSON") as info:
        train(config, runs_dir=tmp_path, resume=True, progress=False)
    assert "preset or the scenario code changed" not in str(info.value)


def test_a_config_whose_top_level_is_a_list_is_named(tmp_path):
    path = tmp_path / "list.json"
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"must be a JSON object of fields.*got a JSON list"):
        TrainConfig.from_file(path)
    with pytest.raises(ValueError, match=r"must be a JSON object of fields.*got a JSON list"):
        DynaConfig.from_file(path)


# ------------------------------------------------------------------ artefacts users compare


def test_two_identical_runs_write_byte_identical_models(train_run, tmp_path):
    again = train(TrainConfig(name="t", **SHORT), runs_dir=tmp_path, progress=False)
    for name in ("model.zip", "best_model.zip", "config.json", "scenario.json"):
        assert _sha(again / name) == _sha(train_run / name), name


def test_train_compare_ignores_wall_clock_and_names_differences(train_run, tmp_path, capsys):
    from train.compare import main as compare_main

    again = train(TrainConfig(name="t", **SHORT), runs_dir=tmp_path / "a", progress=False)
    assert compare_main([str(train_run), str(again)]) == 0
    assert "identical" in capsys.readouterr().out
    other = train(TrainConfig(name="t", **{**SHORT, "seed": 1}), runs_dir=tmp_path / "b",
                  progress=False)
    assert compare_main([str(train_run), str(other)]) == 1
    out = capsys.readouterr().out
    assert "model.zip" in out and "config.json" in out and "seed" in out
