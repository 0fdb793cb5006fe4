"""Element pattern and array gain against test_vectors.json (incl. the ns-3 UPA cross-check)."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.physics.antenna import (
    array_factor,
    array_gain_dbi,
    element_gain_dbi,
    panel_local_angles,
    sector_angles,
)

TOL_DB = 1e-3
ARRAYS = {
    "f1_ULA8x1_down10": (8, 1, 10.0),
    "f2_UPA8x8_up10": (8, 8, -10.0),
    "f2_UPA8x8_down10": (8, 8, 10.0),
}


def test_element_gain_vectors(vectors):
    rows = vectors["element"]
    got = element_gain_dbi([r["theta"] for r in rows], [r["phi"] for r in rows])
    np.testing.assert_allclose(got, [r["gain_dbi"] for r in rows], atol=TOL_DB)


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_sector_gain_vectors(vectors, name):
    n_rows, n_cols, tilt = ARRAYS[name]
    rows = vectors["sector_gain"][name]
    got = array_gain_dbi(
        [r["theta"] for r in rows], [r["phi"] for r in rows], n_rows, n_cols, tilt
    )
    np.testing.assert_allclose(got, [r["gain_dbi"] for r in rows], atol=TOL_DB)


def test_model_md_headline_gains():
    assert array_gain_dbi(80.0, 0.0, 8, 8, -10.0) == pytest.approx(25.778, abs=TOL_DB)
    assert array_gain_dbi(100.0, 0.0, 8, 1, 10.0) == pytest.approx(16.747, abs=TOL_DB)


def test_ns3_upa_cross_check(vectors):
    # ns-3 tilts the panel mechanically: rotate into the panel frame, no electrical tilt.
    for r in vectors["xcheck_ns3_upa"]:
        theta, phi = panel_local_angles(r["inc"], r["az"], r["bearing"], r["downtilt"])
        gain = array_gain_dbi(theta, phi, r["rows"], r["cols"], 0.0)
        assert gain == pytest.approx(r["ns3"], abs=TOL_DB), r


def test_array_factor_peak_and_direct_sum():
    # Closed form (Dirichlet kernels) equals the explicit double sum of MODEL §5.
    rng = np.random.default_rng(0)
    theta, phi = rng.uniform(0, 180, 50), rng.uniform(-180, 180, 50)
    n_v, n_h, tilt, scan = 4, 3, 7.0, 20.0
    t, p, tt, sc = (np.radians(x) for x in (theta, phi, tilt, scan))
    n = np.arange(n_v)[:, None, None]
    m = np.arange(n_h)[None, :, None]
    v = np.exp(2j * np.pi * (n * 0.5 * np.cos(t) + m * 0.5 * np.sin(t) * np.sin(p)))
    w = np.exp(2j * np.pi * (n * 0.5 * np.sin(tt) - m * 0.5 * np.cos(tt) * np.sin(sc)))
    direct = np.abs((w * v).sum(axis=(0, 1))) ** 2 / (n_v * n_h)
    np.testing.assert_allclose(array_factor(theta, phi, n_v, n_h, tilt, scan), direct, rtol=1e-9)
    assert array_factor(90.0 + tilt, scan, n_v, n_h, tilt, scan) == pytest.approx(n_v * n_h)


def test_sector_angles_match_e2e_geometry(vectors):
    e2e = vectors["e2e_all_los"]
    theta, phi = sector_angles(e2e["dus"], e2e["uav"], np.tile(e2e["sector_az"], (5, 1)))
    rows = e2e["sub6"]["rows"]
    np.testing.assert_allclose(theta[[r["du"] for r in rows]], [r["theta"] for r in rows])
    np.testing.assert_allclose(
        phi[[r["du"] for r in rows], [r["sector"] for r in rows]], [r["phi_local"] for r in rows]
    )
