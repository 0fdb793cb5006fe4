"""eval.against_optimum: a trained run beside the exact optimum of its task."""

from __future__ import annotations

import json

import pytest

from eval.against_optimum import main
from train.dyna import DynaConfig, train_dyna


def test_against_optimum_prints_the_ratio_and_the_exact_metrics(tmp_path, capsys):
    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        name="r", measurements=1280, n_flights=64, eval_every=1280, replan_every=640,
        updates_per_step=1, eval_plan=False, onpolicy_starts=16,
        ddqn={"n_eval_episodes": 2, "batch_size": 32, "net_arch": [32, 32]})
    run = train_dyna(config, runs_dir=tmp_path, progress=False)
    assert main([str(run), "--episodes", "5", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["method"] == "smart" and row["episodes"] == 5
    assert row["ratio"] == pytest.approx(row["learned_failure_pct"]
                                         / row["optimum_failure_pct"])
    assert row["optimum_exact"]["arrival"] == 1.0
    assert 0.0 <= row["learned_exact"]["arrival"] <= 1.0
    assert row["gap_failure_pct"]["low"] <= row["gap_failure_pct"]["value"] \
        <= row["gap_failure_pct"]["high"]
    assert main([str(tmp_path / "missing")]) == 2
