"""MODEL §8 coupling on hand-computed cases (fading off, no buildings), and N = 1 = the paper."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.physics.channel import noise_power_dbm
from multiuav.physics.linkbudget import db_to_linear, link_budget
from multiuav.physics.scene import build_city
from multiuav.sim.coupling import coupled_activity, evaluate, fixed_beam_activity

B = {"sub6": 180e3, "mmwave": 1.8e6}
NOISE_MW = {b: db_to_linear(noise_power_dbm(bw)) for b, bw in B.items()}


def _flat_env(n_uavs, coupling="network_band", policy="smart", **extra):
    return multiuav.parallel_env(
        "paper", n_uavs=n_uavs, band_policy=policy, city={"kind": "none"},
        channel={"fading": False}, network={"coupling": coupling}, **extra,
    )


def _rsrp_mw(env, point, band):
    lb = link_budget(env.scenario, np.asarray(point, float))
    return db_to_linear(lb[band].rsrp_dbm), int(lb[band].serving_cell)


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_two_uavs_on_one_cell_each_get_half_the_time(coupling):
    env = _flat_env(2, coupling)
    p = (700.0, 800.0, 100.0)
    q = (710.0, 800.0, 100.0)  # next lattice point, same serving cell
    _, infos = env.reset(seed=0, options={"start": {"uav_0": p, "uav_1": q}})
    for agent, point in (("uav_0", p), ("uav_1", q)):
        rsrp, k = _rsrp_mw(env, point, "sub6")
        assert (infos[agent]["serving_du"], infos[agent]["serving_sector"]) == (k // 3, k % 3)
        # Every other cell is idle and the whole network is on sub-6: a = 1 for all of them.
        sinr = rsrp[k] / (NOISE_MW["sub6"] + rsrp.sum() - rsrp[k])
        assert infos[agent]["rate_bps"] == pytest.approx(0.5 * B["sub6"] * np.log2(1 + sinr),
                                                         rel=1e-6)
    for key in ("serving_du", "serving_sector"):
        assert infos["uav_0"][key] == infos["uav_1"][key]


def test_idle_cells_follow_the_band_mix_and_busy_cells_their_uavs_band():
    env = _flat_env(2)
    p, q = (700.0, 800.0, 100.0), (1500.0, 300.0, 100.0)
    _, infos = env.reset(seed=0, options={"start": {"uav_0": p, "uav_1": q},
                                          "band": {"uav_0": "sub6", "uav_1": "mmwave"}})
    rsrp_p, k_p = _rsrp_mw(env, p, "sub6")
    _, k_q = _rsrp_mw(env, q, "mmwave")
    assert k_p != k_q
    activity = np.full(15, 0.5)  # idle cells: half the flying UAVs are on sub-6
    activity[k_q] = 0.0  # busy with uav_1, on mmWave: silent on sub-6
    interference = sum(activity[j] * rsrp_p[j] for j in range(15) if j != k_p)
    sinr = rsrp_p[k_p] / (NOISE_MW["sub6"] + interference)
    assert infos["uav_0"]["rate_bps"] == pytest.approx(B["sub6"] * np.log2(1 + sinr), rel=1e-6)
    assert infos["uav_0"]["sinr_db"] == pytest.approx(10 * np.log10(sinr), abs=1e-4)


def test_one_uavs_switch_changes_the_others_interference_exactly():
    p, q = (700.0, 800.0, 100.0), (1500.0, 300.0, 100.0)
    rates = {}
    for band_q in ("sub6", "mmwave"):
        env = _flat_env(2)
        _, infos = env.reset(seed=0, options={"start": {"uav_0": p, "uav_1": q},
                                              "band": {"uav_1": band_q}})
        rates[band_q] = infos["uav_0"]["rate_bps"]
    rsrp_p, k_p = _rsrp_mw(env, p, "sub6")
    _, k_q = _rsrp_mw(env, q, "sub6")
    _, k_q_mm = _rsrp_mw(env, q, "mmwave")
    # uav_1 on sub-6: every cell is on sub-6 (busy k_q with a sub-6 UAV, idle mix = 1).
    sinr_all = rsrp_p[k_p] / (NOISE_MW["sub6"] + rsrp_p.sum() - rsrp_p[k_p])
    # uav_1 on mmWave: idle mix 1/2, its cell k_q_mm silent on sub-6.
    act = np.full(15, 0.5)
    act[k_q_mm] = 0.0
    sinr_mix = rsrp_p[k_p] / (NOISE_MW["sub6"] + sum(act[j] * rsrp_p[j] for j in range(15)
                                                      if j != k_p))
    assert rates["sub6"] == pytest.approx(B["sub6"] * np.log2(1 + sinr_all), rel=1e-6)
    assert rates["mmwave"] == pytest.approx(B["sub6"] * np.log2(1 + sinr_mix), rel=1e-6)
    assert rates["mmwave"] > rates["sub6"]  # less sub-6 interference once uav_1 left the band
    assert k_q != k_p


def test_full_buffer_couples_only_through_time_sharing():
    p, q = (700.0, 800.0, 100.0), (1500.0, 300.0, 100.0)
    env = _flat_env(2, "full_buffer")
    _, infos = env.reset(seed=0, options={"start": {"uav_0": p, "uav_1": q},
                                          "band": {"uav_1": "mmwave"}})
    alone = link_budget(env.scenario, np.array(p)).sub6
    assert infos["uav_0"]["rate_bps"] == pytest.approx(float(alone.rate_bps), rel=1e-6)


def test_arrived_uavs_leave_and_stop_transmitting():
    env = _flat_env(2)
    dest = env.scenario.episode.destination_m
    p = (700.0, 800.0, 100.0)
    near = (dest[0] - 10.0, dest[1], dest[2])
    env.reset(seed=0, options={"start": {"uav_0": p, "uav_1": near},
                               "band": {"uav_1": "mmwave"}})
    _, _, term, _, infos = env.step({"uav_0": 1, "uav_1": 0})  # uav_1 arrives
    assert term["uav_1"] and infos["uav_1"]["arrived"]
    assert env.agents == ["uav_0"]
    # Next step uav_0 is alone: the idle cells' mix is all sub-6 again (a = 1 everywhere).
    _obs, _rew, term, _trunc, infos = env.step({"uav_0": 0})
    lb = link_budget(env.scenario, np.array(infos["uav_0"]["position_m"]))
    assert infos["uav_0"]["rate_bps"] == pytest.approx(float(lb.sub6.rate_bps), rel=1e-6)


def test_general_kernel_equals_the_lone_uav_shortcut():
    # The |U| <= 1 branch of evaluate() is a shortcut; the general kernel must agree with it.
    rng = np.random.default_rng(0)
    n, c = 3, 15
    rsrp = rng.uniform(1e-12, 1e-8, (2, n, c))
    serving = rng.integers(0, c, (2, n))
    mask = ~np.eye(c, dtype=bool)
    interferer = rsrp * mask[serving]
    signal = rng.uniform(1e-9, 1e-8, (2, n))
    band = np.array([0, 1, 1])
    noise = np.array([NOISE_MW["sub6"], NOISE_MW["mmwave"]])
    bw = np.array([B["sub6"], B["mmwave"]])
    flying = np.array([False, True, False])
    fading = rng.gamma(2.0, 0.5, (2, n, c))
    for full_buffer in (False, True):
        fast = evaluate(interferer, signal, serving, band, flying, fading, noise, bw,
                        full_buffer)
        activity, share = coupled_activity(serving, band, flying, full_buffer, (None, None), c)
        assert np.allclose(share[:, 1], 1.0)
        # for the flying UAV, every interferer is active on either option
        assert np.allclose(activity[:, 1][mask[serving[:, 1]]], 1.0)
        weight = interferer * activity
        sig = fading[[0, 1], 1, serving[:, 1]] * signal[:, 1]
        sinr = sig / (noise + (fading[:, 1] * weight[:, 1]).sum(-1))
        np.testing.assert_allclose(fast.rate_bps[1], bw * np.log2(1 + sinr), rtol=1e-12)


@pytest.mark.parametrize("full_buffer", [False, True])
def test_fixed_beam_kernel_equals_the_general_kernel(full_buffer):
    # evaluate() uses fixed_beam_activity without steered beams: it must give the general
    # kernel's activity on every cell but the serving one (whose interferer power is 0), and
    # its time shares, bit for bit, for batches of episodes with shared and lone cells
    rng = np.random.default_rng(1)
    mask = ~np.eye(6, dtype=bool)
    for n_episodes, per in ((1, 5), (4, 3), (3, 1)):
        n = n_episodes * per
        for _ in range(20):
            serving = rng.integers(0, 6, (2, n))  # few cells: many shared
            band = rng.integers(0, 2, n)
            flying = rng.random(n) < 0.7
            fast, share = fixed_beam_activity(serving, band, flying, full_buffer, 6, n_episodes)
            ref, ref_share = coupled_activity(serving, band, flying, full_buffer, (None, None),
                                              6, n_episodes)
            np.testing.assert_array_equal(share, ref_share)
            used = mask[serving]  # (2, N, C)
            if full_buffer:
                assert fast is None and np.all(ref[used] == 1.0)
            else:
                np.testing.assert_array_equal(fast[used], ref[used])
                assert np.all(np.isfinite(fast))


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
@pytest.mark.parametrize("policy", ["smart", "blind", "optimal"])
def test_n1_reduces_to_the_paper_with_the_same_fading_draws(coupling, policy):
    env = multiuav.parallel_env("paper", band_policy=policy, network={"coupling": coupling})
    city = build_city(env.scenario)
    _, infos = env.reset(seed=5)
    rng = np.random.default_rng(0)
    n_act = env.action_space("uav_0").n
    checked = 0
    while env.agents:
        _, _, _, _, infos = env.step({"uav_0": int(rng.integers(n_act))})
        info = infos["uav_0"]
        t = env.state.t
        lb = link_budget(env.scenario, np.array(info["position_m"]), city=city)
        for b, name in enumerate(("sub6", "mmwave")):
            rsrp = db_to_linear(lb[name].rsrp_dbm)
            k = int(lb[name].serving_cell)
            g = env.state.fading[t][b, 0]
            sinr = g[k] * rsrp[k] / (NOISE_MW[name] + (g * rsrp).sum() - g[k] * rsrp[k])
            rate = B[name] * np.log2(1 + sinr)
            assert info[f"rate_bps_{name}"] == pytest.approx(rate, rel=1e-5)
            if info["band"] == b:
                assert info["rate_bps"] == pytest.approx(rate, rel=1e-5)
                assert info["sinr_db"] == pytest.approx(10 * np.log10(sinr), abs=1e-4)
                assert (info["serving_du"], info["serving_sector"]) == (k // 3, k % 3)
        checked += 1
    assert checked > 20


def test_steered_mmwave_single_uav_matches_link_budget():
    env = multiuav.parallel_env("paper", band_policy="optimal", channel={"fading": False},
                                bands={"mmwave": {"beam": "steered"}})
    _, infos = env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(10):
        _, _, _, _, infos = env.step({"uav_0": int(rng.integers(6))})
        info = infos["uav_0"]
        lb = link_budget(env.scenario, np.array(info["position_m"]))
        assert info["rate_bps_mmwave"] == pytest.approx(float(lb.mmwave.rate_bps), rel=1e-5)


def test_steered_beams_couple_uavs_through_beam_direction():
    # Two mmWave UAVs served by different cells: each busy cell points its beam at its own UAV,
    # so the interference a UAV sees differs from the fixed-beam case.
    p, q = (700.0, 800.0, 100.0), (1500.0, 300.0, 100.0)
    rates = {}
    for beam in ("fixed", "steered"):
        env = _flat_env(2, bands={"mmwave": {"beam": beam}})
        _, infos = env.reset(seed=0, options={"start": {"uav_0": p, "uav_1": q},
                                              "band": {"uav_0": "mmwave", "uav_1": "mmwave"}})
        rates[beam] = infos["uav_0"]["rate_bps"]
    assert rates["steered"] != pytest.approx(rates["fixed"], rel=1e-3)
