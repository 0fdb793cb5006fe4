"""The failure-aware ``optimal`` oracle (MODEL §10, A14) and the former rule ``max_rate``."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.sim.core import oracle_band

TH = np.array([400e3, 4e6])  # T3: sub-6, mmWave
ALL = np.ones(1, dtype=bool)


def _one(rates, band):
    return int(oracle_band(np.array([rates], dtype=float), np.array([band]), TH, ALL)[0])


def test_both_pass_keeps_the_current_band():
    assert _one([500e3, 9e6], 0) == 0  # mmWave has the higher rate and ratio: still kept
    assert _one([900e3, 4e6], 1) == 1


def test_current_fails_other_passes_switches():
    assert _one([300e3, 4e6], 0) == 1  # exactly at the threshold passes
    assert _one([400e3, 3e6], 1) == 0


def test_both_fail_takes_the_higher_rate_over_threshold():
    # sub-6 200/400 = 0.5, mmWave 3/4 = 0.75: mmWave, although max-rate would agree anyway
    assert _one([200e3, 3e6], 0) == 1
    # sub-6 0.9, mmWave 1e6 / 4e6 = 0.25: sub-6, though mmWave's rate is 3x higher
    assert _one([360e3, 1e6], 1) == 0
    assert _one([360e3, 1e6], 0) == 0
    assert _one([0.0, 0.0], 1) == 1  # tie (R = 0 on both): keep
    assert _one([0.0, 1.0], 0) == 1


def test_vectorised_over_uavs_others_fixed_and_not_acted_keep():
    rates = np.array([[500e3, 9e6], [300e3, 5e6], [200e3, 3e6], [300e3, 5e6]])
    band = np.array([0, 0, 1, 0])
    acted = np.array([True, True, True, False])
    np.testing.assert_array_equal(oracle_band(rates, band, TH, acted), [0, 1, 1, 0])


def _oracle_steps(policy, n_uavs, seed):
    env = multiuav.parallel_env("tiny", n_uavs=n_uavs, band_policy=policy)
    _, infos = env.reset(seed=seed)
    th = dict(zip(("sub6", "mmwave"), env.scenario.threshold_bps, strict=True))
    rng = np.random.default_rng(seed)
    bands = {a: "sub6" for a in env.agents}
    out = []
    while env.agents:
        live = list(env.agents)
        _, _, _, _, infos = env.step({a: int(rng.integers(6)) for a in live})
        out.append((live, dict(bands), infos, th))
        bands.update({a: infos[a]["band"] for a in live})
    return out


def test_env_single_uav_follows_the_rule_and_fails_only_when_both_fail():
    for seed in range(3):
        for _live, before, infos, th in _oracle_steps("optimal", 1, seed):
            info = infos["uav_0"]
            r = info["rates_bps"]
            cur = before["uav_0"]
            other = "mmwave" if cur == "sub6" else "sub6"
            ratio = {b: r[b] / th[b] for b in r}
            want = cur if (r[cur] >= th[cur] or (r[other] < th[other]
                                                  and ratio[other] <= ratio[cur])) else other
            assert info["band"] == want
            assert info["switched"] == (want != cur)
            assert info["failure"] == (r["sub6"] < th["sub6"] and r["mmwave"] < th["mmwave"])


def test_env_many_uavs_decide_with_the_others_bands_fixed():
    # With N > 1 the rates_bps info is recomputed with everyone's final bands, so check the
    # decision against the pre-decision rates of the simulator directly.
    env = multiuav.parallel_env("tiny", n_uavs=3, band_policy="optimal")
    sim = env.sim
    env.reset(seed=7)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(30):
        if not env.agents:
            break
        state = env.state
        band_before = state.band.copy()
        live = list(env.agents)
        actions = {a: int(rng.integers(6)) for a in live}
        moves = np.zeros(3, dtype=np.int64)
        for a, m in actions.items():
            moves[int(a[-1])] = m
        acted = state.flying.copy()
        point = np.where(acted, sim._next_point[state.point, moves], state.point)
        probe = type(state)(**{**state.__dict__})
        probe.point, probe.pos = point, sim._coords[point]
        link = sim._links(probe, state.t + 1, acted)  # others' bands held at their old values
        want = oracle_band(link.rate_bps, band_before, sim.threshold_bps, acted)
        env.step(actions)
        np.testing.assert_array_equal(env.state.band[acted], want[acted])
        checked += int(acted.sum())
    assert checked > 30


def test_max_rate_reproduces_the_former_rule():
    for _live, before, infos, _th in _oracle_steps("max_rate", 1, 3):
        r = infos["uav_0"]["rates_bps"]
        cur = before["uav_0"]
        other = "mmwave" if cur == "sub6" else "sub6"
        assert infos["uav_0"]["band"] == (other if r[other] > r[cur] else cur)


def test_optimal_and_max_rate_differ_and_optimal_fails_no_more():
    fails = {}
    for policy in ("optimal", "max_rate"):
        fails[policy] = sum(infos[a]["failure"] for seed in range(3)
                            for live, _, infos, _ in _oracle_steps(policy, 1, seed)
                            for a in live)
    assert fails["optimal"] <= fails["max_rate"]


@pytest.mark.parametrize("policy", ["optimal", "max_rate"])
def test_action_space_is_moves_only(policy):
    env = multiuav.parallel_env("tiny", band_policy=policy)
    obs, _ = env.reset(seed=0)
    assert env.action_space("uav_0").n == 6 and obs["uav_0"].shape == (3,)


def test_unknown_policy_lists_max_rate():
    with pytest.raises(ValueError, match="max_rate"):
        multiuav.parallel_env("tiny", band_policy="oracle")

