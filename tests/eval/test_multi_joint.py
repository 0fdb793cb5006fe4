"""``python -m eval.multi_joint``: learned runs beside the N-UAV yardsticks."""

from __future__ import annotations

import json

import pytest

from eval.multi_joint import TABLE_HEADER, main, study, summary_markdown
from train.cu import CUConfig, train_cu


@pytest.fixture(scope="module")
def cu_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    config = CUConfig.from_file("cu/tiny_smart_n3").replace(
        name="cu_tiny_n2", measurements=2000, n_flights=32, eval_every=2000,
        replan_every=1000, updates_per_step=1, polish_updates=2,
        ddqn={"n_uavs": 2, "n_eval_episodes": 2, "batch_size": 32})
    return train_cu(config, runs_dir=runs, progress=False)


def test_study_puts_the_learned_run_beside_the_yardsticks(cu_run):
    result = study("tiny", (1, 2), {1: 2, 2: 3}, [str(cu_run.parent)], n_boot=200,
                   progress=False, log=lambda s: None)
    rows = result["rows"]
    cu = [r for r in rows if r["method"] == "cu"]
    assert [(r["coupling"], r["n_uavs"]) for r in cu] == [("network_band", 2), ("full_buffer", 2)]
    for r in rows:
        y = r["yardsticks"]
        assert y["coordinated"] <= y["selfish"] + 1e-9 or r["n_uavs"] == 1
        if r["n_uavs"] == 1:  # one UAV: every yardstick is its one-UAV optimum
            assert y["alone"] == pytest.approx(y["coordinated"]) == pytest.approx(y["reactive"])
    assert 0.0 <= cu[0]["arrival"] <= 1.0 and len(cu[0]["learned_episodes"]) == 3
    md = summary_markdown(result)
    assert md.splitlines()[0] == TABLE_HEADER
    assert md.count("| tiny | ") == len(rows)
    assert "coordination: selfish − coordinated" in md


def test_command_writes_the_table_the_rows_and_the_figure(cu_run, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--scenario", "tiny", "--n", "2", "--episodes", "2", "--runs", str(cu_run),
                 "--coupling", "full_buffer", "--out", str(out), "--n-boot", "100",
                 "--no-progress"]) == 0
    assert (out / "failures_vs_n.png").stat().st_size > 0
    assert (out / "learning_curves.png").stat().st_size > 0
    rows = json.loads((out / "rows.json").read_text())["rows"]
    assert {r["method"] for r in rows} == {"alone", "selfish", "reactive", "coordinated", "cu",
                                           "cu rule"}
    assert TABLE_HEADER in capsys.readouterr().out


def test_the_oracle_study_flies_the_oracle_runs_beside_the_oracle_yardsticks(cu_run, tmp_path):
    config = CUConfig.from_file("cu/tiny_optimal_n3").replace(
        name="cu_tiny_optimal_n2", measurements=2000, n_flights=32, eval_every=2000,
        replan_every=1000, updates_per_step=1, polish_updates=2,
        ddqn={"n_uavs": 2, "n_eval_episodes": 2, "batch_size": 32})
    optimal_run = train_cu(config, runs_dir=tmp_path, progress=False)
    result = study("tiny", (2,), {2: 2}, [str(cu_run), str(optimal_run)], n_boot=100,
                   couplings=("full_buffer",), progress=False, log=lambda s: None,
                   band_policy="optimal")
    rows = result["rows"]
    # the smart run is left out; no reactive row for the oracle, its rule is flown
    assert [r["method"] for r in rows] == ["alone", "selfish", "coordinated",
                                           "cu rule, flown", "cu"]
    assert rows[-1]["run"] == rows[-2]["run"] == str(optimal_run)
    assert 0.0 <= rows[-2]["arrival"] <= 1.0 and len(rows[-2]["learned_episodes"]) == 2
    y = rows[0]["yardsticks"]
    assert y["coordinated"] <= y["selfish"] + 1e-9
    md = summary_markdown(result)
    assert "| cu (optimal) |" in md and "band switching: optimal − blind" in md
    with pytest.raises(ValueError, match="band_policy must be one of"):
        study("tiny", (2,), band_policy="blind", progress=False, log=lambda s: None)


def test_the_flown_rule_is_the_exact_rule_without_fading(cu_run):
    import multiuav
    from multiuav.optimum.joint_model import JointModel
    from train.cu.diagnostic import fly_rule, load_rule, rule_plan

    still = {"channel": {"fading": False}}
    env = multiuav.parallel_env("tiny", n_uavs=2, threshold="T3", **still)
    model = JointModel(env.scenario, "reward")
    cu = load_rule(cu_run, model)
    seeds = [7, 8, 9]
    flown = fly_rule(cu, env, seeds)
    for seed, (failures, steps, arrived) in zip(seeds, flown, strict=True):
        env.reset(seed=seed)  # the same starts, planned exactly
        start = env.sim.lattice.flat(env.state.pos)
        exact = rule_plan(model, cu, start).expected
        assert failures == pytest.approx(float(exact["failures"].sum()))
        assert steps == pytest.approx(float(exact["steps"].sum()))
        assert arrived == pytest.approx(float(exact["arrival"].sum()))


def test_command_refuses_bad_input(tmp_path, capsys):
    assert main(["--scenario", "tiny", "--n", "2", "--runs", str(tmp_path / "none"),
                 "--out", str(tmp_path)]) == 2
    assert "no run directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--n", "2", "4", "--episodes", "3"])


def test_unfinished_cu_runs_are_refused_or_left_out(cu_run, tmp_path):
    import shutil

    from eval.multi_joint import _runs

    copy = tmp_path / "folder" / "half"
    shutil.copytree(cu_run, copy)
    (copy / "manifest.json").unlink()  # the manifest is written last
    with pytest.raises(ValueError, match="has not finished"):
        _runs([str(copy)])
    said = []
    assert _runs([str(copy.parent)], said.append) == []
    assert "not finished" in said[0]
    assert _runs([str(copy.parent)], said.append, allow_unfinished=True) == [copy]
    assert "UNFINISHED" in said[-1]
    shutil.copy(cu_run / "manifest.json", copy / "manifest.json")
    (copy / "radio_map_estimate.npz").unlink()  # altered after it finished
    with pytest.raises(ValueError, match=r"radio_map_estimate.npz is missing"):
        _runs([str(copy)])
