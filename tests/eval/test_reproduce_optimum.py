"""The reproduction grid with the exact optima and the optimality-gap columns, on ``tiny``."""

from __future__ import annotations

import numpy as np
import pytest

from eval.reproduce import OPTIMUM_OF, PROFILES, build_cells, reproduce
from eval.tasks import optimum_eval, read_csv


def test_optimum_cell_writes_records_of_the_evaluation_episodes(tmp_path):
    spec = {"scenario": "tiny", "policy": "blind", "threshold": "T1",
            "seeds": [2_000_000, 3], "trace": 1}
    result = optimum_eval(spec, tmp_path)
    rows = read_csv(tmp_path / "episodes.csv")
    assert result["method"] == "blind optimum" and len(rows) == 3
    assert {r["episode_seed"] for r in rows} == {2_000_000, 2_000_001, 2_000_002}
    assert all(r["method"] == r["policy"] == "blind optimum" and r["arrived"] for r in rows)
    assert read_csv(tmp_path / "steps.csv")  # the traced episode


@pytest.mark.slow
def test_smoke_reproduction_with_optima_has_gap_columns(tmp_path):
    profile = PROFILES["smoke-optimum"]
    cells = build_cells(profile, "tiny")
    assert sum(c.fn == "eval.tasks:optimum_eval" for c in cells) == 9
    reproduce(profile, tmp_path / "out", tmp_path / "cache", scenario="tiny", workers=2,
              progress=False, thresholds=("T3",))  # one threshold keeps the test short
    summary = {(r["method"], r["threshold"]): r for r in read_csv(tmp_path / "out" /
                                                                   "summary.csv")}
    for method, optimum in OPTIMUM_OF.items():
        for t in ("T3",):
            row = summary[(method, t)]
            assert row["gap_failure_pct_low"] <= row["gap_failure_pct"] <= row[
                "gap_failure_pct_high"]
            learned, best = row["failure_pct"], summary[(optimum, t)]["failure_pct"]
            assert np.isclose(row["gap_failure_pct"], learned - best)
            assert summary[(optimum, t)]["arrival_rate"] == 1.0
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "Against the exact one-UAV optimum" in text
    for method in ("smart", "smart (model-based)", "blind (model-based)"):  # ratio and points
        (line,) = [x for x in text.splitlines()
                   if x.startswith(f"| {method} | T3 | {OPTIMUM_OF[method]} | ")]
        learned, best = (float(v) for v in line.split(" | ")[3].split(" / "))
        ratio = float(line.split(" | ")[4].rstrip("×"))  # of the unrounded percentages
        assert abs(ratio - learned / best) <= 0.01 * ratio + 0.01
    assert sum(c.fn == "eval.tasks:dyna_eval" for c in cells) == 3  # the model-based learner
