"""The scripted reproduction and the multi-UAV study, end to end on ``tiny``; claim verdicts."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest

from eval.multi import STUDY_PROFILES, study
from eval.reproduce import BOUND, PROFILES, build_cells, claims, main, reproduce
from eval.tasks import bound_eval, read_csv, scripted_eval

FIGURES = ["fig1a_rates", "fig1b_single_band", "fig2a_failures", "fig2b_switch_cdf",
           "trajectories_T1", "trajectories_T2", "trajectories_T3"]


@pytest.mark.slow
def test_smoke_reproduction_on_tiny_writes_every_figure_and_table(tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    manifest = reproduce(PROFILES["smoke"], out, cache, scenario="tiny", workers=2,
                         progress=False)
    for name in FIGURES:
        assert (out / f"{name}.png").stat().st_size > 10_000, name
        assert read_csv(out / f"{name}.csv"), name  # the data behind the figure
    assert manifest["figures"] == FIGURES
    summary = read_csv(out / "summary.csv")
    methods = {r["method"] for r in summary}
    assert methods == {"smart", "blind", "optimal", "shortest path + blind",
                       "shortest path + optimal", "shortest path + max_rate",
                       "shortest path + sub6", "shortest path + mmwave", BOUND}
    assert len(summary) == 9 * 3
    for r in summary:
        assert r["training_seeds"] == (1 if r["method"].startswith("shortest") else 2)
        assert r["failure_pct_low"] <= r["failure_pct"] <= r["failure_pct_high"]
    table = (out / "summary.md").read_text()
    assert "REDUCED BUDGET" in table and table.count("\n| ") == 1 + 27
    verdicts = (out / "claims.md").read_text()
    for figure in ("Fig. 1a", "Fig. 1b", "Fig. 2a", "Fig. 2b"):
        assert figure in verdicts
    episodes = read_csv(out / "episodes.csv")
    assert len(episodes) == 9 * 2 * 4 + 18 * 4  # trained cells x seeds x episodes + scripted
    assert {r["episode_seed"] for r in episodes} == set(range(2_000_000, 2_000_004))
    # Re-running recomputes nothing and gives the same table.
    again = reproduce(PROFILES["smoke"], tmp_path / "out2", cache, scenario="tiny",
                      progress=False)
    assert again["cells_cached"] == again["cells"] == manifest["cells"]
    assert (tmp_path / "out2" / "summary.csv").read_text() == (out / "summary.csv").read_text()
    saved = json.loads((out / "manifest.json").read_text())
    assert saved["machine"]["cpus"] >= 1 and saved["wall_s"] > 0


def test_full_profile_is_the_paper_scale_grid():
    cells = build_cells(PROFILES["full"])
    trained = [c for c in cells if c.fn == "eval.tasks:train_eval"]
    assert len(trained) == 9 * 3 and len(cells) == 27 + 15 + 3 + 9  # + the exact optima
    assert {c.spec["train"]["total_timesteps"] for c in trained} == {200_000}
    assert len({c.key for c in cells}) == len(cells)


def test_cli_refuses_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["--quick", "--full"])
    with pytest.raises(SystemExit):
        main(["--seeds", "0"])
    assert "--seeds must be >= 1" in capsys.readouterr().err


def _rows(method, threshold, failures, switches=1, seeds=(0, 1), episodes=40, steps=50):
    rng = np.random.default_rng(zlib.crc32(f"{method} {threshold}".encode()))
    out = []
    for s in seeds:
        for e in range(episodes):
            f = int(np.clip(rng.normal(failures * steps / 100, 2), 0, steps))
            out.append({"method": method, "threshold": threshold, "training_seed": s,
                        "episode_seed": e, "agent": "uav_0", "failures": f, "steps": steps,
                        "switches": switches, "arrived": True, "mean_rate_bps": 1e6,
                        "time_share_mmwave": 0.5})
    return out


def test_claim_verdicts_follow_the_numbers():
    records = (_rows("smart", "T1", 20, switches=2) + _rows("blind", "T1", 20.5, switches=10)
               + _rows("optimal", "T1", 10) + _rows("smart", "T3", 25, switches=3)
               + _rows("blind", "T3", 45, switches=20) + _rows("optimal", "T3", 50))
    found = {c.text: c for c in claims(records, [], n_boot=300, thresholds=("T1", "T3"))}
    assert found["at T1 smart ≈ blind"].verdict == "holds"
    grows = next(c for t, c in found.items() if t.startswith("as the threshold grows"))
    assert grows.verdict == "holds"
    lower = next(c for t, c in found.items() if t.startswith("optimal is the lower bound"))
    assert lower.verdict == "mixed"  # it holds at T1 and is reversed at T3
    assert found["at T3 smart switches markedly less than blind"].verdict == "holds"
    reversed_ = (_rows("smart", "T3", 25, switches=30) + _rows("blind", "T3", 45, switches=3))
    (switch,) = [c for c in claims(reversed_, [], n_boot=300, thresholds=("T3",))
                 if "switches" in c.text]
    assert switch.verdict == "does not hold"


@pytest.mark.slow
def test_smoke_multi_uav_study_writes_every_figure(tmp_path):
    out = tmp_path / "out"
    manifest = study(STUDY_PROFILES["smoke"], out, tmp_path / "cache", workers=2,
                     progress=False)
    for name in ("multi_vs_n_network_band", "multi_vs_n_full_buffer", "multi_transfer",
                 "multi_budget", "multi_neighbours", "multi_cell_load"):
        assert (out / f"{name}.png").stat().st_size > 10_000, name
        assert read_csv(out / f"{name}.csv"), name
    summary = read_csv(out / "summary.csv")
    own = [r for r in summary if r["method"] == "smart" and r["trained_n_uavs"] == r["n_uavs"]]
    assert sorted((r["n_uavs"], r["coupling"]) for r in own) == [
        (1, "full_buffer"), (1, "network_band"), (2, "full_buffer"), (2, "network_band"),
        (4, "full_buffer"), (4, "network_band")]
    scaled = {r["method"] for r in summary if "x steps" in r["method"]}
    assert scaled == {f"{m} (2x steps{t})" for m in ("smart", "blind", "optimal")
                      for t in ("", ", 2x target")}
    transfer = [r for r in summary if r["trained_n_uavs"] == 2 and r["n_uavs"] == 1]
    assert {r["method"] for r in transfer} >= {"smart", "blind", "optimal"}
    for r in summary:
        assert 0.0 < r["jain_low"] <= r["jain"] <= r["jain_high"] <= 1.0 + 1e-9
        assert r["mean_cell_load"] >= 1.0
        if r["n_uavs"] == 1:
            assert r["jain"] == pytest.approx(1.0) and r["mean_cell_load"] == 1.0
    loads = read_csv(out / "cell_load.csv")
    assert loads and all(r["mean_load"] >= 1 for r in loads)
    # 3 N x (3 methods + 8 scripted) + neighbour ablation at N = 2 + 6 scaled at N = 4
    assert manifest["figures"][-1] == "multi_cell_load" and manifest["cells"] == 40


def test_per_step_best_band_bounds_every_band_rule(tmp_path):
    """On the same shortest path and the same fading, no band rule fails less than the bound."""
    spec = {"scenario": "tiny", "threshold": "T3", "seeds": [2_000_000, 6]}
    bound_eval(spec, tmp_path)
    bound = {r["episode_seed"]: r for r in read_csv(tmp_path / "episodes.csv")}
    for rule in ("blind", "optimal", "max_rate", "sub6", "mmwave"):
        scripted_eval({**spec, "band_policy": rule}, tmp_path)
        for r in read_csv(tmp_path / "episodes.csv"):
            b = bound[r["episode_seed"]]
            assert b["steps"] == r["steps"]  # the same path
            assert b["failures"] <= r["failures"], (rule, r["episode_seed"])
            if rule == "optimal":  # the failure-aware oracle reaches the bound
                assert b["failures"] == r["failures"]
    assert sum(b["failures"] for b in bound.values()) < sum(
        r["failures"] for r in read_csv(tmp_path / "episodes.csv"))  # strictly, vs mmWave only
    with pytest.raises(ValueError, match="one UAV only"):
        bound_eval({**spec, "n_uavs": 2}, tmp_path)


def test_a_composite_claim_whose_resolved_parts_all_fail_does_not_hold():
    from eval.claims import _combine
    from eval.reproduce import claims_markdown

    assert _combine(["holds", "holds"]) == "holds"
    assert _combine(["does not hold", "mixed"]) == "does not hold"  # none holds, one reversed
    assert _combine(["holds", "does not hold"]) == "mixed"  # the parts disagree
    assert _combine(["holds", "mixed"]) == "mixed"  # partly unresolved
    assert _combine(["mixed", "mixed"]) == "mixed"
    # optimal beats neither smart nor blind at either threshold: "does not hold", parts listed.
    records = (_rows("smart", "T1", 20) + _rows("blind", "T1", 21) + _rows("optimal", "T1", 40)
               + _rows("smart", "T3", 25) + _rows("blind", "T3", 45) + _rows("optimal", "T3", 50))
    found = claims(records, [], n_boot=300, thresholds=("T1", "T3"))
    (lower,) = [c for c in found if c.text.startswith("optimal is the lower bound")]
    assert lower.verdict == "does not hold"
    assert lower.evidence.count("→ does not hold") == 4
    text = claims_markdown(found, "TEST")
    for needed in ("T1 = 150 kbit/s (sub-6) / 3 Mbit/s (mmWave)", "**Methods**", "`smart`",
                   "`shortest path + <rule>`", "**Verdict rule**", "docs/MODEL.md §12"):
        assert needed in text, needed


@pytest.mark.parametrize("module", ["eval.reproduce", "eval.multi", "multiuav.maps"])
def test_help_explains_every_profile_and_option(module, capsys, monkeypatch):
    import argparse
    import importlib

    mod = importlib.import_module(module)
    with pytest.raises(SystemExit) as exit_:
        mod.main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    profiles = getattr(mod, "PROFILES", None) or getattr(mod, "STUDY_PROFILES", {})
    for name in profiles:
        assert f"  {name}: " in text, name  # each profile has its own paragraph

    class Captured(Exception):
        pass

    def capture(self, args=None, namespace=None):
        raise Captured(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(Captured) as got:
        mod.main([])
    parser = got.value.args[0]
    silent = [a.option_strings for a in parser._actions if not a.help]
    assert not silent, f"options without help: {silent}"
