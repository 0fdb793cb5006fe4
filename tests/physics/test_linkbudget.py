"""End-to-end link budget against the `e2e_all_los` vector (MODEL §7)."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.physics.linkbudget import link_budget
from multiuav.scenarios import get_scenario

TOL_DB = 1e-3
BANDS = (("sub6", "sub6"), ("mmwave", "mmw"))
SCOPES = (("all_cells", "all_other_cells"), ("other_dus", "other_dus_only"))


def _e2e_scenario(vec, **network):
    dus = vec["dus"]
    return get_scenario("paper", {
        "city": {"kind": "none"},
        "network": {
            "du_xy_m": [d[:2] for d in dus], "du_height_m": [d[2] for d in dus],
            "sector_azimuths_deg": vec["sector_az"], **network,
        },
    })


@pytest.mark.parametrize("band,key", BANDS)
def test_every_cell_rsrp(vectors, band, key):
    vec = vectors["e2e_all_los"]
    lb = link_budget(_e2e_scenario(vec), np.array(vec["uav"]))
    rows = vec[key]["rows"]
    assert lb.los.tolist() == [True] * 5  # city.kind = "none": every link LoS
    cells = [r["du"] * 3 + r["sector"] for r in rows]
    np.testing.assert_allclose(lb[band].rsrp_dbm[cells], [r["rsrp_dbm"] for r in rows], atol=TOL_DB)


@pytest.mark.parametrize("scope,scope_key", SCOPES)
@pytest.mark.parametrize("band,key", BANDS)
def test_sinr_and_rate(vectors, band, key, scope, scope_key):
    vec = vectors["e2e_all_los"]
    lb = link_budget(_e2e_scenario(vec, interference_scope=scope), np.array(vec["uav"]))
    want = vec[key][scope_key]
    got = lb[band]
    assert [int(got.serving_du), int(got.serving_sector)] == want["serving"]
    assert got.sinr_db == pytest.approx(want["sinr_db"], abs=TOL_DB)
    assert got.snr_db == pytest.approx(want["snr_db"], abs=TOL_DB)
    assert got.inr_db == pytest.approx(want["inr_db"], abs=TOL_DB)
    assert got.rate_bps == pytest.approx(want["rate_bps"], rel=1e-3)


def test_steered_mmwave_serving(vectors):
    vec = vectors["e2e_all_los"]
    scenario = _e2e_scenario(vec).with_overrides({"bands": {"mmwave": {"beam": "steered"}}})
    got = link_budget(scenario, np.array(vec["uav"])).mmwave
    want = vec["mmw_steered_serving"]
    assert [int(got.serving_du), int(got.serving_sector)] == want["serving"]
    serving_rsrp = got.serving_rsrp_dbm[int(got.serving_cell)]
    assert serving_rsrp == pytest.approx(want["rsrp_dbm"], abs=TOL_DB)
    assert got.sinr_db == pytest.approx(want["sinr_db"], abs=TOL_DB)
    assert got.rate_bps == pytest.approx(want["rate_bps"], rel=1e-3)


def test_ergodic_rate_is_close_to_monte_carlo_vector(vectors):
    # Not a formula of the link budget, but a sanity check of fading + SINR: the paper's
    # E[log2(1 + SINR)] over Nakagami draws of every link reproduces the vector's MC value.
    vec = vectors["e2e_all_los"]
    lb = link_budget(_e2e_scenario(vec), np.array(vec["uav"]))
    rng = np.random.default_rng(0)
    for band, key, m, noise_dbm, bw in (("sub6", "sub6", 1.0, -121.4225, 180e3),
                                        ("mmwave", "mmw", 3.0, -111.4225, 1.8e6)):
        p_mw = 10 ** (lb[band].rsrp_dbm / 10)
        g = rng.gamma(m, 1 / m, size=(100_000, p_mw.size))
        k = int(lb[band].serving_cell)
        rx = g * p_mw
        sinr = rx[:, k] / (10 ** (noise_dbm / 10) + rx.sum(axis=1) - rx[:, k])
        rate = bw * np.log2(1 + sinr).mean()
        assert rate == pytest.approx(vec[key]["ergodic_rate_bps_mc"], rel=0.01)
        assert (sinr < 1).mean() == pytest.approx(vec[key]["p_sinr_below_0db"], abs=0.01)


def test_batched_points_broadcast():
    scenario = get_scenario("paper", {"city": {"kind": "none"}})
    pts = np.array([[[700.0, 800.0, 100.0], [100.0, 50.0, 60.0]]] * 3)  # (3, 2, 3)
    lb = link_budget(scenario, pts)
    assert lb.sub6.rsrp_dbm.shape == (3, 2, 15)
    assert lb.mmwave.rate_bps.shape == (3, 2)
    assert lb.los.shape == (3, 2, 5)
    single = link_budget(scenario, pts[0, 1])
    assert lb.sub6.sinr_db[2, 1] == pytest.approx(single.sub6.sinr_db)


def test_bad_points_shape():
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        link_budget(get_scenario("paper"), np.zeros((4, 2)))


def test_statistical_los_needs_explicit_los():
    scenario = get_scenario("paper", {"channel": {"los_model": "statistical"}})
    with pytest.raises(ValueError, match="statistical"):
        link_budget(scenario, np.array([700.0, 800.0, 100.0]))
