"""Path loss, LoS probability, noise, shadowing and fading against test_vectors.json."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.physics.channel import (
    mmwave_pathloss_db,
    nakagami_gains_f32,
    nakagami_power_gain,
    noise_power_dbm,
    shadowing_sigma_db,
    uma_av_los_probability,
    uma_av_pathloss_db,
)

TOL_DB = 1e-3


def test_noise_per_band(vectors):
    assert noise_power_dbm(180e3) == pytest.approx(vectors["noise_dbm"]["sub6"], abs=TOL_DB)
    assert noise_power_dbm(1.8e6) == pytest.approx(vectors["noise_dbm"]["mmw"], abs=TOL_DB)
    assert noise_power_dbm(180e3, 7.0) == pytest.approx(vectors["noise_dbm"]["sub6"] + 7.0)


def test_noise_rejects_bad_bandwidth():
    with pytest.raises(ValueError, match="bandwidth_hz"):
        noise_power_dbm(-1.0)


def test_uma_av_pathloss_vectors(vectors):
    rows = vectors["pl_uma_av"]
    d, h, fc = (np.array([r[k] for r in rows]) for k in ("d3d", "h", "fc_ghz"))
    np.testing.assert_allclose(
        uma_av_pathloss_db(d, h, fc, True), [r["pl_los"] for r in rows], atol=TOL_DB
    )
    np.testing.assert_allclose(
        uma_av_pathloss_db(d, h, fc, False), [r["pl_nlos"] for r in rows], atol=TOL_DB
    )
    np.testing.assert_allclose(
        shadowing_sigma_db("uma_av", h, True), [r["sigma_sf_los"] for r in rows], atol=TOL_DB
    )


def test_uma_av_nlos_is_clamped_to_los():
    # Very short links at 120 m: the extrapolated NLoS formula falls below LoS (MODEL A4).
    d = np.array([30.0, 60.0, 100.0])
    nlos, los = uma_av_pathloss_db(d, 120.0, 2.0, False), uma_av_pathloss_db(d, 120.0, 2.0, True)
    assert np.all(nlos >= los)


def test_ns3_uma_cross_check(vectors):
    # ns-3 ThreeGppUma: BS (0, 0, 25), UT (d, 0, 1.5), 5 GHz, 0 dBm -> rx power = -PL_LoS.
    for row in vectors["xcheck_ns3_uma_los"]:
        d3d = np.hypot(row["d2d"], 25.0 - 1.5)
        assert -uma_av_pathloss_db(d3d, 1.5, 5.0, True) == pytest.approx(row["ns3"], abs=TOL_DB)


def test_uma_av_los_probability_vectors(vectors):
    for row in vectors["plos_uma_av"]:
        assert uma_av_los_probability(row["d2d"], row["h"]) == pytest.approx(row["plos"], abs=1e-9)


def test_mmwave_pathloss_vectors(vectors):
    rows = vectors["pl_mmw"]
    d = np.array([r["d3d"] for r in rows])
    for model, prefix in (("akdeniz28", "akdeniz"), ("ci28", "ci")):
        for los, suffix in ((True, "los"), (False, "nlos")):
            np.testing.assert_allclose(
                mmwave_pathloss_db(d, los, model), [r[f"{prefix}_{suffix}"] for r in rows],
                atol=TOL_DB,
            )


def test_mmwave_unknown_model():
    with pytest.raises(ValueError, match="unknown mmWave path-loss model 'x'"):
        mmwave_pathloss_db(100.0, True, "x")


def test_mmwave_shadowing_sigma():
    np.testing.assert_allclose(shadowing_sigma_db("akdeniz28", 100.0, [True, False]), [5.8, 8.7])


@pytest.mark.parametrize("m", [1.0, 3.0])
def test_nakagami_power_has_unit_mean_and_gamma_variance(m):
    rng = np.random.default_rng(1)
    g = nakagami_power_gain(rng, m, size=200_000)
    assert g.mean() == pytest.approx(1.0, rel=0.01)
    assert g.var() == pytest.approx(1.0 / m, rel=0.03)  # Gamma(m, 1/m): variance 1/m
    assert np.all(g >= 0)


@pytest.mark.parametrize("ms", [(1.0, 3.0), (2.0, 4.0), (1.5, 3.0), (6.0, 0.5)])
def test_env_fading_gains_have_the_gamma_mean_and_variance(ms):
    # (1, 3): every preset (products of uniforms); 1.5, 6 and 0.5: NumPy's Gamma sampler
    g = nakagami_gains_f32(np.random.default_rng(2), ms, (4, 50_000, 3))
    assert g.shape == (4, 50_000, 2, 3) and g.dtype == np.float32
    assert np.all(np.isfinite(g)) and np.all(g > 0)
    for b, m in enumerate(ms):
        assert g[..., b, :].mean() == pytest.approx(1.0, rel=0.01)
        assert g[..., b, :].var() == pytest.approx(1.0 / m, rel=0.03)
        # third central moment of Gamma(m, 1/m): 2 / m**2 (checks the shape, not only two
        # moments)
        assert ((g[..., b, :] - 1.0) ** 3).mean() == pytest.approx(2.0 / m**2, rel=0.12)


def test_env_fading_gains_band_by_band_and_into_strided_out():
    rng = np.random.default_rng(3)
    both = nakagami_gains_f32(rng, (1.0, 3.0), (2, 5, 4))
    # the stream is band by band: m uniforms per gain of band 0, then of band 1
    u = np.random.default_rng(3).random((4, 2, 5, 4), dtype=np.float32)
    sub6 = -np.log(np.float32(1.0) - u[0])
    mm = -np.log((np.float32(1.0) - u[1]) * (np.float32(1.0) - u[2])
                 * (np.float32(1.0) - u[3])) * np.float32(1 / 3)
    np.testing.assert_allclose(both[..., 0, :], sub6, rtol=1e-6)
    np.testing.assert_allclose(both[..., 1, :], mm, rtol=1e-6)
    out = np.zeros((5, 2, 2, 4), dtype=np.float32).transpose(1, 0, 2, 3)  # not contiguous
    nakagami_gains_f32(np.random.default_rng(3), (1.0, 3.0), (2, 5, 4), out=out)
    np.testing.assert_array_equal(out, both)
    # the fallback (a non-integer m) draws band by band too, and is reproducible
    a = nakagami_gains_f32(np.random.default_rng(4), (1.5, 3.0), (3, 7))
    b = nakagami_gains_f32(np.random.default_rng(4), (1.5, 3.0), (3, 7))
    np.testing.assert_array_equal(a, b)
