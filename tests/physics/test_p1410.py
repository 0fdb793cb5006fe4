"""Tests of multiuav.physics.p1410: the ITU-R P.1410 closed form and generated cities
(MODEL.md §2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from multiuav.physics.p1410 import (
    P1410_PARAMETER_SETS,
    generate_p1410_city,
    p1410_los_probability,
)
from tests.conftest import load_vectors
from tests.physics.cities import AREA_M, DU_HEIGHT_M, DU_XY_M, URBAN

# ------------------------------------------------------------------------------------------------
# ITU-R P.1410 closed form


def test_parameter_sets_are_the_p1410_ones():
    assert P1410_PARAMETER_SETS == {
        "suburban": (0.1, 750, 8),
        "urban": (0.3, 500, 15),
        "dense_urban": (0.5, 300, 20),
        "high_rise_urban": (0.5, 300, 50),
    }


def test_p1410_closed_form_matches_test_vectors():
    # The test vectors use the heights the generator draws: Rayleigh(15 m) cut at 50 m.
    for case in load_vectors()["p1410"]:
        p = p1410_los_probability(case["r"], 25.0, case["h_rx"], *URBAN, max_height_m=50.0)
        assert p == pytest.approx(case["p1410"], abs=1e-9), case


def test_p1410_closed_form_by_hand():
    # d = 200 m: N_b = floor(0.2·√150) = 2 buildings, at ray heights 33.75 m and 51.25 m.
    expected = (1 - math.exp(-(33.75**2) / 450)) * (1 - math.exp(-(51.25**2) / 450))
    assert p1410_los_probability(200.0, 25.0, 60.0, *URBAN) == pytest.approx(expected, rel=1e-12)
    # Closer than one building spacing: the empty product.
    assert p1410_los_probability(80.0, 25.0, 60.0, *URBAN) == 1.0


def test_p1410_closed_form_broadcasts_and_decreases_with_distance():
    d2d_m = np.linspace(0.0, 2000.0, 41)[:, None]
    p = p1410_los_probability(d2d_m, 25.0, np.array([60.0, 120.0]), *URBAN)
    assert p.shape == (41, 2)
    assert np.all((p >= 0) & (p <= 1))
    assert np.all(np.diff(p, axis=0) <= 1e-12)
    assert np.all(p[:, 1] >= p[:, 0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"alpha": 1.0}, "alpha"),
        ({"beta_per_km2": 0.0}, "beta_per_km2"),
        ({"gamma_m": -1.0}, "gamma_m"),
        ({"d2d_m": -5.0}, "d2d_m"),
        ({"h_rx_m": np.nan}, "h_rx_m"),
        ({"max_height_m": 0.0}, "max_height_m"),
    ],
)
def test_p1410_closed_form_rejects_bad_input(kwargs, match):
    arguments = dict(
        d2d_m=100.0, h_tx_m=25.0, h_rx_m=60.0, alpha=0.3, beta_per_km2=500.0, gamma_m=15.0
    )
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=match):
        p1410_los_probability(**arguments)


# ------------------------------------------------------------------------------------------------
# generated ITU-R P.1410 city


def test_generated_urban_geometry(urban_city):
    side_m, street_m, pitch_m = 24.495, 20.226, 44.721
    x0, y0, x1, y1, _ = urban_city.boxes.T
    np.testing.assert_allclose(x1 - x0, side_m, atol=1e-3)
    np.testing.assert_allclose(y1 - y0, side_m, atol=1e-3)
    columns = np.unique(np.round(x0, 6))
    assert len(columns) == 44
    assert columns[0] == pytest.approx(street_m / 2, abs=1e-3)
    np.testing.assert_allclose(np.diff(columns), pitch_m, atol=1e-3)
    # Removed: exactly the buildings of the full 44 × 44 grid within 5 m of a DU.
    full = generate_p1410_city(AREA_M, AREA_M, *URBAN, np.random.default_rng(0))
    assert full.n_buildings == 44 * 44
    fx0, fy0, fx1, fy1, _ = full.boxes.T
    gap_x = np.maximum(np.maximum(fx0 - DU_XY_M[:, :1], DU_XY_M[:, :1] - fx1), 0.0)
    gap_y = np.maximum(np.maximum(fy0 - DU_XY_M[:, 1:], DU_XY_M[:, 1:] - fy1), 0.0)
    near = np.any(np.hypot(gap_x, gap_y) < 5.0, axis=0)
    assert 0 < near.sum() <= 5
    assert urban_city.n_buildings == 44 * 44 - near.sum()
    np.testing.assert_array_equal(urban_city.boxes, full.boxes[~near])


def test_generated_urban_statistics(urban_city):
    alpha, beta, gamma = URBAN
    area_m2 = AREA_M**2
    assert urban_city.built_up_ratio(area_m2) == pytest.approx(alpha, abs=0.02)
    assert urban_city.density_per_km2(area_m2) == pytest.approx(beta, rel=0.05)
    heights = urban_city.boxes[:, 4]
    assert np.all((heights > 0) & (heights <= 50.0))
    # Mean of Rayleigh(γ) truncated at 50 m, by quadrature.
    h = np.linspace(0.0, 50.0, 200_001)
    pdf = h / gamma**2 * np.exp(-(h**2) / (2 * gamma**2))
    truncated_mean = np.trapezoid(h * pdf, h) / np.trapezoid(pdf, h)
    assert heights.mean() == pytest.approx(truncated_mean, rel=0.03)


def test_generated_heights_have_no_spike_at_the_cap():
    gamma = 15.0
    heights = generate_p1410_city(
        10_000.0, 10_000.0, *URBAN, np.random.default_rng(5), max_height_m=30.0
    ).boxes[:, 4]
    assert heights.max() <= 30.0

    def cdf(height_m: float) -> float:
        return -math.expm1(-(height_m**2) / (2 * gamma**2))

    # A truncated Rayleigh puts 2.2 % in (29, 30]; clipping would add the 13.5 % above 30 m.
    share = (cdf(30.0) - cdf(29.0)) / cdf(30.0)
    assert np.mean(heights > 29.0) == pytest.approx(share, rel=0.2)


def test_generated_city_keeps_clear_of_the_dus(urban_city):
    x0, y0, x1, y1, _ = urban_city.boxes.T
    for x, y in DU_XY_M:
        distance = np.hypot(
            np.maximum(np.maximum(x0 - x, x - x1), 0.0), np.maximum(np.maximum(y0 - y, y - y1), 0.0)
        )
        assert distance.min() >= 5.0
    assert np.all(urban_city.height_at(DU_XY_M[:, 0], DU_XY_M[:, 1]) == 0.0)


def test_generated_city_is_a_function_of_the_seed(urban_city):
    again = generate_p1410_city(
        AREA_M, AREA_M, *URBAN, np.random.default_rng(0), keep_clear_xy_m=DU_XY_M
    )
    other = generate_p1410_city(
        AREA_M, AREA_M, *URBAN, np.random.default_rng(1), keep_clear_xy_m=DU_XY_M
    )
    np.testing.assert_array_equal(again.boxes, urban_city.boxes)
    np.testing.assert_array_equal(other.boxes[:, :4], urban_city.boxes[:, :4])
    assert not np.array_equal(other.boxes[:, 4], urban_city.boxes[:, 4])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.2}, "alpha"),
        ({"beta_per_km2": -1.0}, "beta_per_km2"),
        ({"gamma_m": 0.0}, "gamma_m"),
        ({"area_x_m": np.inf}, "area_x_m"),
        ({"max_height_m": -3.0}, "max_height_m"),
        ({"max_height_m": 0.01}, "too small"),
        ({"clearance_m": -1.0}, "clearance_m"),
        ({"keep_clear_xy_m": [1.0, 2.0, 3.0]}, "keep_clear_xy_m"),
        ({"rng": np.random.RandomState(0)}, "rng"),
    ],
)
def test_generator_rejects_bad_input(kwargs, match):
    arguments = dict(
        area_x_m=500.0,
        area_y_m=500.0,
        alpha=0.3,
        beta_per_km2=500.0,
        gamma_m=15.0,
        rng=np.random.default_rng(0),
    )
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=match):
        generate_p1410_city(**arguments)


def test_generated_city_los_is_below_the_p1410_closed_form_at_60_m():
    # MODEL.md §2: the gridded city gives 5–9 points less LoS than the closed form at 60 m,
    # because the formula ignores the building next to a street-level mast.
    azimuth = np.deg2rad(np.arange(0.0, 360.0, 0.5))
    for radius_m in (500.0, 1000.0):
        fractions = []
        for seed in range(8):
            city = generate_p1410_city(
                AREA_M, AREA_M, *URBAN, np.random.default_rng(seed), keep_clear_xy_m=DU_XY_M
            )
            for x, y in DU_XY_M:
                ends = np.column_stack(
                    [
                        x + radius_m * np.cos(azimuth),
                        y + radius_m * np.sin(azimuth),
                        np.full(azimuth.size, 60.0),
                    ]
                )
                in_area = np.all((ends[:, :2] >= 0) & (ends[:, :2] <= AREA_M), axis=1)
                los = city.los([x, y, DU_HEIGHT_M], ends[in_area])
                fractions.append(los.mean())
        city_los = float(np.mean(fractions))
        closed = float(p1410_los_probability(radius_m, DU_HEIGHT_M, 60.0, *URBAN, max_height_m=50))
        print(
            f"r = {radius_m:.0f} m, h = 60 m: city LoS {city_los:.3f}, P.1410 closed form "
            f"{closed:.3f} (truncated heights), gap {100 * (closed - city_los):.1f} points"
        )
        assert 0.0 <= closed - city_los <= 0.15
