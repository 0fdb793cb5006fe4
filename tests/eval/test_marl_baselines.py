"""eval.marl_baselines: the greedy evaluation of the baselines and its curve files."""

from __future__ import annotations

import pytest

import multiuav
from eval.marl_baselines import _read_curve, _write_curve, fly, summary_markdown
from multiuav.evaluation import rollout
from multiuav.policies.scripted import ShortestPathPolicy


def test_fly_counts_failures_and_arrivals_as_the_rollouts_do():
    config = {"scenario": "tiny", "n_uavs": 2, "band_policy": "smart"}
    env = multiuav.vector_env("tiny", n_uavs=2)
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)

    def act(obs, mask):
        assert mask.shape == (*obs.shape[:2], 12)
        actions, _ = policy.predict(obs.reshape(-1, obs.shape[-1]))
        return actions.reshape(obs.shape[:2])

    pct, arrival = fly(act, config, episodes=3)
    records, _ = rollout(policy, lambda: multiuav.parallel_env("tiny", n_uavs=2),
                         seeds=range(2_000_000, 2_000_003), policy_name="shortest path")
    want = 100.0 * sum(r.failures for r in records) / sum(r.steps for r in records)
    assert arrival == 1.0
    assert pct == pytest.approx(want)


def test_curve_files(tmp_path):
    curve = [{"frames": 6000, "wall_s": 1.5, "failure_pct": 40.0, "arrival": 0.5}]
    path = tmp_path / "paper" / "ippo.csv"
    _write_curve(path, curve)
    assert _read_curve(path) == curve
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a baseline curve"):
        _read_curve(bad)
    md = summary_markdown({"tasks": {"paper": {"yardsticks": {"optimum": 8.0},
                                               "curves": {"ippo": curve}}}})
    assert "| paper | ippo | 6000 | 2 | 40.00 | 0.500 | optimum | 8.00 | 5.00× |" in md
