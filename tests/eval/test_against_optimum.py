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


def test_the_table_pools_seeds_and_reads_each_runs_training_record(tmp_path):
    from eval.against_optimum import markdown_table, training_record

    run = tmp_path / "r"
    run.mkdir()
    (run / "eval.csv").write_text(
        "timesteps,arrival_rate,failure_pct,wall_s\n"
        "50000,0.8,40,60\n100000,1.0,30,120\n150000,0.98,25,180\n200000,1.0,20,240\n")
    record = training_record(run)
    assert record == {"wall_s": 240.0, "evaluations": 4, "first_arrival": 100_000,
                      "arrival_after": 0.98}
    (run / "eval.csv").write_text("timesteps,arrival_rate,failure_pct,wall_s\n")
    with pytest.raises(ValueError, match="no evaluation"):
        training_record(run)

    def row(method, seed, learned, optimum):
        return {"method": method, "threshold": "T3", "seed": seed, "learned_failure_pct": learned,
                "optimum_failure_pct": optimum, "ratio": learned / optimum,
                "learned_arrival": 1.0, "training": record}

    table = markdown_table([row("blind", 0, 20.0, 10.0), row("smart", 1, 12.0, 8.0),
                            row("smart", 0, 8.0, 8.0)])
    lines = table.splitlines()
    assert lines[0] == ("| method | threshold | learned % failures | exact optimum % failures "
                        "| ratio |")
    assert lines[2] == "| smart | T3 | 10.00 | 8.00 | 1.25 |"  # seeds pooled, smart first
    assert lines[3] == "| blind | T3 | 20.00 | 10.00 | 2.00 |"
    per_run = [line for line in lines[5:] if line.startswith("| smart")]
    assert [line.split("|")[3].strip() for line in per_run] == ["0", "1"]
    assert "| 100 000 | 0.98 | 4.0 |" in per_run[0]
