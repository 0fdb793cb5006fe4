"""The optimality gap (learned − exact optimum, paired over episodes) on hand-built records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eval.metrics import add_gap_columns, optimality_gap, summary_table


def _rec(method, seed, episode, failures, ret, threshold="T3", steps=100):
    return {"method": method, "threshold": threshold, "training_seed": seed,
            "episode_seed": episode, "steps": steps, "failures": failures, "switches": 2,
            "arrived": True, "paper_return": ret, "episode_return": ret + 50.0,  # shaped
            "mean_rate_bps": 1e6,
            "time_share_mmwave": 0.5}


def _records():
    rng = np.random.default_rng(0)
    difficulty = rng.uniform(0, 40, size=30)  # shared by both methods: common random numbers
    optimum = [_rec("smart optimum", None, e, int(d), -10 - d / 10) for e, d in
               enumerate(difficulty)]
    learned = [_rec("smart", s, e, int(d) + 10 + s, -12 - d / 10 - s) for s in (0, 1)
               for e, d in enumerate(difficulty)]
    return learned, optimum


def test_gap_is_the_paired_difference_with_a_tight_interval():
    learned, optimum = _records()
    est = optimality_gap(learned, optimum, "failure_pct", n_boot=300)
    total_l = sum(r["failures"] for r in learned) / sum(r["steps"] for r in learned)
    total_o = sum(r["failures"] for r in optimum) / sum(r["steps"] for r in optimum)
    assert est.value == pytest.approx(100 * (total_l - total_o))
    assert est.value == pytest.approx(10.5)  # +10 and +11 points per episode, both seeds
    assert est.low > 9 and est.high < 12  # pairing removes the episode difficulty
    ret = optimality_gap(learned, optimum, "return", n_boot=300)
    assert ret.value == pytest.approx(-2.5) and ret.high < 0


def test_gap_uses_only_common_episodes():
    learned, optimum = _records()
    est = optimality_gap(learned, optimum[:10], "failure_pct", n_boot=100)
    assert est.n_episodes == 2 * 10 + 10
    with pytest.raises(ValueError, match="share no episode"):
        optimality_gap(learned[:5], optimum[10:], "failure_pct", n_boot=10)


def test_gap_columns_on_a_summary_table():
    learned, optimum = _records()
    blind = [_rec("blind", 0, e, 30, -20) for e in range(30)]
    records = learned + optimum + blind
    table = summary_table(records, n_boot=50)
    rows = {r["method"]: r for r in add_gap_columns(table, records, {"smart": "smart optimum",
                                                                      "blind": "blind optimum"},
                                                    n_boot=100)}
    assert rows["smart"]["gap_failure_pct"] == pytest.approx(10.5)
    assert rows["smart"]["gap_return_low"] < rows["smart"]["gap_return"] < 0
    assert np.isnan(rows["blind"]["gap_failure_pct"])  # no blind optimum records
    assert np.isnan(rows["smart optimum"]["gap_return"])
    with pytest.raises(ValueError, match="method"):
        add_gap_columns(table, records, {}, by=("threshold",))


def test_optimum_claims_command_prints_every_contrast(capsys):
    from eval.optimum_claims import main

    assert main(["--scenario", "tiny", "--episodes", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    for t in ("T1", "T2", "T3"):
        for key in ("failures smart-blind", "failures optimal-smart", "switches smart-blind"):
            low_value_high = out[f"{key} {t}"]
            assert low_value_high[1] <= low_value_high[0] <= low_value_high[2]
    assert "growth smart-blind T1->T3" in out


def test_optimum_claims_of_runs_names_a_missing_run(tmp_path, capsys):
    from eval.optimum_claims import main

    assert main(["--runs", str(tmp_path), "--episodes", "2"]) == 2
    assert "dyna_paper_smart_T1" in capsys.readouterr().err


@pytest.mark.parametrize("shaping", [0.0, 3.0])
def test_paper_return_leaves_out_the_training_terms(shaping):
    """The return of the gap is the paper's (time, rate, switch terms), not the env's shaped one."""
    import multiuav
    from multiuav.envs.codec import default_features
    from multiuav.evaluation import rollout
    from multiuav.policies import ShortestPathPolicy

    def env_fn():
        return multiuav.parallel_env("tiny", band_policy="blind",
                                     reward={"progress": shaping, "arrival": 2 * shaping})

    env = env_fn()
    policy = ShortestPathPolicy(env.scenario, default_features(env.scenario, "blind"))
    records, _ = rollout(policy, env_fn, range(3), "sp")
    plain, _ = rollout(policy, lambda: multiuav.parallel_env("tiny", band_policy="blind"),
                       range(3), "sp")
    for shaped, ref in zip(records, plain, strict=True):
        assert shaped.paper_return == pytest.approx(ref.episode_return)  # the paper's reward
        assert shaped.paper_return == pytest.approx(ref.paper_return)
        if shaping:
            assert shaped.episode_return > shaped.paper_return + 1.0  # progress and arrival
