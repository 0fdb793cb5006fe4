"""Tests of multiuav.physics.city: buildings, exact line of sight, ITU-R P.1410 (MODEL.md §2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from multiuav.physics import city as city_module
from multiuav.physics.city import (
    P1410_PARAMETER_SETS,
    City,
    generate_p1410_city,
    p1410_los_probability,
)
from tests.conftest import load_vectors

URBAN = P1410_PARAMETER_SETS["urban"]
AREA_M = 2000.0
DU_XY_M = np.array(
    [[400.0, 400.0], [1600.0, 400.0], [1000.0, 1000.0], [400.0, 1600.0], [1600.0, 1600.0]]
)
DU_HEIGHT_M = 25.0


# ------------------------------------------------------------------------------------------------
# helpers


def reference_los(boxes: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Brute-force LoS: every segment (N, 3) against every box (M, 5) with the exact slab test
    of MODEL.md §2, written out with explicit axis-parallel cases."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 3)
    d = ends - starts
    clear = np.ones(len(starts), dtype=bool)
    for x0, y0, x1, y1, height in boxes:
        t_in = np.zeros(len(starts))
        t_out = np.ones(len(starts))
        for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
            s, ds = starts[:, axis], d[:, axis]
            moving = ds != 0
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (lo - s) / ds
                tb = (hi - s) / ds
            # A segment that does not move along this axis is inside the slab for all t if it
            # is strictly between the walls, else never.
            strictly_inside = (lo < s) & (s < hi)
            enter = np.where(moving, np.minimum(ta, tb), np.where(strictly_inside, -np.inf, np.inf))
            leave = np.where(moving, np.maximum(ta, tb), np.where(strictly_inside, np.inf, -np.inf))
            t_in = np.maximum(t_in, enter)
            t_out = np.minimum(t_out, leave)
        overlap = t_in < t_out
        z_in = starts[:, 2] + np.where(overlap, t_in, 0.0) * d[:, 2]
        z_out = starts[:, 2] + np.where(overlap, t_out, 0.0) * d[:, 2]
        clear &= ~(overlap & (np.minimum(z_in, z_out) < height))
    return clear


def random_city(rng: np.random.Generator, n_boxes: int, index_cell_m: float | None) -> City:
    """Overlapping boxes of very different sizes in [0, 100]², heights 0..40 m."""
    xy = rng.uniform(0.0, 100.0, (n_boxes, 2))
    size = rng.uniform(0.5, 15.0, (n_boxes, 2)) * rng.choice([1.0, 1.0, 4.0], (n_boxes, 1))
    height = rng.uniform(0.0, 40.0, n_boxes)
    return City.from_boxes(np.column_stack([xy, size, height]), index_cell_m=index_cell_m)


def random_segments(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Segments (n, 3) reaching well outside [0, 100]², among them axis-parallel, vertical
    and zero-length ones."""
    starts = rng.uniform(-40.0, 140.0, (n, 3))
    ends = rng.uniform(-40.0, 140.0, (n, 3))
    starts[:, 2] = rng.uniform(0.0, 50.0, n)
    ends[:, 2] = rng.uniform(0.0, 50.0, n)
    kind = rng.integers(0, 6, n)
    ends[kind == 1, 0] = starts[kind == 1, 0]  # dx = 0
    ends[kind == 2, 1] = starts[kind == 2, 1]  # dy = 0
    ends[kind == 3, :2] = starts[kind == 3, :2]  # vertical
    ends[kind == 4] = starts[kind == 4]  # a point
    return starts, ends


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
# hand-built LoS cases (shared vector `is_los_unit_checks` names the first five)

# One box [10, 20] × [10, 20] × [0, 30] m.
BOX = [10.0, 10.0, 10.0, 10.0, 30.0]

LOS_CASES = {
    "ray through box below roof": ((0, 15, 10), (30, 15, 10), False),
    "ray over the roof": ((0, 15, 35), (30, 15, 40), True),
    "ray passing beside box": ((0, 25, 10), (30, 25, 10), True),
    "vertical-plane ray (dx=0) outside": ((5, 0, 10), (5, 30, 10), True),
    "vertical-plane ray (dx=0) through the box": ((15, 0, 10), (15, 30, 10), False),
    "diagonal clipping the corner": ((0, 9.99, 10), (20, 29.99, 10), False),
    "diagonal just missing the corner": ((0, 10.01, 10), (20, 30.01, 10), True),
    "horizontal-plane ray (dy=0) through the box": ((0, 12, 29), (40, 12, 29), False),
    "horizontal-plane ray (dy=0) outside": ((0, 9, 5), (40, 9, 5), True),
    "ray climbing out through the roof": ((0, 15, 20), (30, 15, 45), False),
    "ray descending onto the roof from above": ((0, 15, 60), (15, 15, 30), True),
    "vertical segment inside from the ground up": ((15, 15, 0), (15, 15, 100), False),
    "vertical segment above the roof": ((15, 15, 31), (15, 15, 100), True),
    "vertical segment in the street": ((5, 5, 0), (5, 5, 100), True),
    "grazing along the face x = x0": ((10, 0, 10), (10, 30, 10), True),
    "grazing along the face y = y1": ((0, 20, 10), (30, 20, 10), True),
    "grazing the corner (20, 20)": ((10, 30, 10), (30, 10, 10), True),
    "grazing the roof": ((0, 15, 30), (30, 15, 30), True),
    "ray a hair under the roof": ((0, 15, 30 - 1e-9), (30, 15, 30 - 1e-9), False),
    "ending on the wall": ((0, 15, 10), (10, 15, 10), True),
    "starting inside the box": ((15, 15, 10), (50, 50, 100), False),
}


@pytest.mark.parametrize("index_cell_m", [None, 1.0, 3.7])
@pytest.mark.parametrize("reverse", [False, True], ids=["forward", "reversed"])
@pytest.mark.parametrize("name", list(LOS_CASES))
def test_hand_built_los_case(name, reverse, index_cell_m):
    start, end, expected = LOS_CASES[name]
    if reverse:
        start, end = end, start
    city = City.from_boxes([BOX], index_cell_m=index_cell_m)
    assert bool(city.los(start, end)) is expected
    assert bool(reference_los(city.boxes, start, end)[0]) is expected


def test_every_shared_unit_check_has_a_hand_built_case():
    assert set(load_vectors()["is_los_unit_checks"]) <= set(LOS_CASES)


def test_empty_city_is_all_los():
    city = City.empty()
    assert city.n_buildings == 0 and city.max_height_m == 0.0
    assert city.los(np.zeros((4, 1, 3)), np.ones((5, 3))).tolist() == [[True] * 5] * 4


def test_los_broadcasts_batch_shape():
    city = City.from_boxes([BOX])
    starts = np.array([[0.0, 15.0, 10.0], [15.0, 35.0, 10.0]])[:, None, :]  # (2, 1, 3)
    ends = np.array([[30.0, 15.0, 10.0], [0.0, 40.0, 10.0], [-30.0, 15.0, 10.0]])  # (3, 3)
    los = city.los(starts, ends)
    assert los.shape == (2, 3) and los.dtype == bool
    assert los.tolist() == [[False, True, True], [True, True, True]]


@pytest.mark.parametrize(
    ("starts", "ends", "match"),
    [
        (np.zeros(2), np.zeros(3), "starts_m must have shape"),
        (np.zeros((2, 3)), np.zeros((3, 3)), "do not broadcast"),
        (np.zeros(3), [0.0, np.inf, 0.0], "ends_m must be finite"),
    ],
)
def test_los_rejects_bad_input(starts, ends, match):
    with pytest.raises(ValueError, match=match):
        City.from_boxes([BOX]).los(starts, ends)


# ------------------------------------------------------------------------------------------------
# City.los against the brute-force reference


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("index_cell_m", [None, 2.0, 9.0, 60.0])
def test_los_equals_brute_force_on_random_cities(seed, index_cell_m):
    rng = np.random.default_rng(seed)
    city = random_city(rng, int(rng.integers(1, 60)), index_cell_m)
    starts, ends = random_segments(rng, 400)
    np.testing.assert_array_equal(city.los(starts, ends), reference_los(city.boxes, starts, ends))


@pytest.mark.parametrize("index_cell_m", [1.0, 2.0, 0.5, None])
def test_los_equals_brute_force_on_grid_aligned_geometry(index_cell_m):
    # Integer boxes and integer segments put crossings exactly on grid lines and vertices,
    # segments along grid lines and box walls, and ends on walls: the rounding-prone cases.
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = int(rng.integers(1, 25))
        xy = rng.integers(0, 20, (n, 2))
        size = rng.integers(1, 6, (n, 2))
        height = rng.integers(0, 10, n)
        city = City.from_boxes(np.column_stack([xy, size, height]), index_cell_m=index_cell_m)
        starts = rng.integers(-3, 27, (300, 3)).astype(float)
        ends = rng.integers(-3, 27, (300, 3)).astype(float)
        starts[:, 2] = rng.integers(0, 12, 300)
        ends[:, 2] = rng.integers(0, 12, 300)
        ends[:50, 0] = starts[:50, 0] + 1e-7  # nearly in a vertical plane
        ends[50:100, 1] = starts[50:100, 1] - 1e-9  # nearly in a horizontal plane
        expected = reference_los(city.boxes, starts, ends)
        np.testing.assert_array_equal(city.los(starts, ends), expected)


@pytest.mark.parametrize("index_cell_m", [0.1, 0.3, 1 / 3, 3.7])
def test_los_equals_brute_force_through_grid_vertices(index_cell_m):
    # Boxes on index-grid lines and segments between grid vertices, many diagonal, with a cell
    # size that binary floating point cannot represent: crossings land within rounding of grid
    # lines and vertices, on either side.
    rng = np.random.default_rng(8)
    cell = index_cell_m
    for _ in range(40):
        n = int(rng.integers(1, 30))
        corner = rng.integers(0, 30, (n, 2))
        far = corner + rng.integers(1, 5, (n, 2))
        height = rng.integers(1, 10, n)
        boxes = np.column_stack([corner * cell, far * cell, height])
        city = City(boxes, index_cell_m=cell, index_origin_xy_m=(0.0, 0.0))
        start_xy = rng.integers(-2, 34, (300, 2))
        step = rng.integers(-10, 11, (300, 2))
        diagonal = rng.random(300) < 0.4
        step[diagonal, 1] = step[diagonal, 0] * rng.choice([-1, 1], diagonal.sum())
        starts = np.column_stack([start_xy * cell, rng.uniform(0, 10, 300)])
        ends = np.column_stack([(start_xy + step) * cell, rng.uniform(0, 10, 300)])
        expected = reference_los(city.boxes, starts, ends)
        np.testing.assert_array_equal(city.los(starts, ends), expected)


@pytest.mark.parametrize("index_cell_m", [0.1, 0.7, 3.7])
def test_diagonals_through_grid_vertices_see_every_cell(index_cell_m):
    # One box in the middle of every index cell; 45° segments from vertex to vertex pass from
    # cell to diagonal cell exactly through the vertices. Rounding must not skip the cell
    # entered there, in any of the four directions.
    cell, n = index_cell_m, 20
    j, i = np.mgrid[0:n, 0:n].reshape(2, -1)
    boxes = np.column_stack([(i + 0.25) * cell, (j + 0.25) * cell, (i + 0.75) * cell,
                             (j + 0.75) * cell, np.full(n * n, 10.0)])  # fmt: skip
    city = City(boxes, index_cell_m=cell, index_origin_xy_m=(0.0, 0.0))
    vertex = np.column_stack([i, j])
    for direction in ([1, 1], [1, -1], [-1, 1], [-1, -1]):
        starts = np.column_stack([vertex * cell, np.ones(n * n)])
        ends = np.column_stack([(vertex + 5 * np.array(direction)) * cell, np.ones(n * n)])
        expected = reference_los(city.boxes, starts, ends)
        np.testing.assert_array_equal(city.los(starts, ends), expected)


def test_los_equals_brute_force_on_generated_city_and_paper_like_segments():
    rng = np.random.default_rng(3)
    du = [500.0, 500.0]
    city = generate_p1410_city(1000.0, 1000.0, *URBAN, rng, keep_clear_xy_m=[du])
    ends = np.column_stack([rng.uniform(-50, 1050, (500, 2)), rng.uniform(60, 120, 500)])
    starts = np.broadcast_to([*du, DU_HEIGHT_M], ends.shape)
    los = city.los(starts, ends)
    np.testing.assert_array_equal(los, reference_los(city.boxes, starts, ends))
    assert 0.5 < los.mean() < 0.95


def test_los_does_not_depend_on_chunk_sizes(monkeypatch):
    rng = np.random.default_rng(11)
    city = random_city(rng, 80, 4.0)
    starts, ends = random_segments(rng, 3000)
    expected = city.los(starts, ends)
    monkeypatch.setattr(city_module, "_SEGMENT_BATCH", 97)
    monkeypatch.setattr(city_module, "_CELL_PAIR_BUDGET", 13)
    monkeypatch.setattr(city_module, "_BOX_PAIR_BUDGET", 5)
    np.testing.assert_array_equal(city.los(starts, ends), expected)


coordinate = st.one_of(
    st.integers(-5, 25).map(float), st.floats(-5.0, 25.0, allow_nan=False, width=32)
)
box_row = st.tuples(
    st.integers(0, 15).map(float),
    st.integers(0, 15).map(float),
    st.sampled_from([0.5, 1.0, 2.0, 3.0, 7.5]),
    st.sampled_from([0.5, 1.0, 2.0, 3.0, 7.5]),
    st.sampled_from([0.0, 1.0, 3.0, 6.0]),
)
point = st.tuples(coordinate, coordinate, st.sampled_from([0.0, 1.0, 2.5, 3.0, 6.0, 8.0]))


@settings(max_examples=300, deadline=None)
@given(
    boxes=st.lists(box_row, min_size=1, max_size=6),
    segments=st.lists(st.tuples(point, point), min_size=1, max_size=20),
    index_cell_m=st.sampled_from([None, 0.5, 1.0, 2.0, 2.5, 10.0]),
)
def test_los_equals_brute_force_property(boxes, segments, index_cell_m):
    city = City.from_boxes(boxes, index_cell_m=index_cell_m)
    starts = np.array([s for s, _ in segments])
    ends = np.array([e for _, e in segments])
    np.testing.assert_array_equal(city.los(starts, ends), reference_los(city.boxes, starts, ends))


# ------------------------------------------------------------------------------------------------
# generated ITU-R P.1410 city


@pytest.fixture(scope="module")
def urban_city() -> City:
    return generate_p1410_city(
        AREA_M, AREA_M, *URBAN, np.random.default_rng(0), keep_clear_xy_m=DU_XY_M
    )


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


# ------------------------------------------------------------------------------------------------
# constructors, loaders and queries


def test_from_boxes_and_back():
    xywdh = [[0.0, 0.0, 10.0, 5.0, 3.0], [20.0, -4.0, 1.0, 2.0, 0.0]]
    city = City.from_boxes(xywdh)
    assert city.n_buildings == 2 and city.max_height_m == 3.0
    np.testing.assert_array_equal(city.boxes[0], [0.0, 0.0, 10.0, 5.0, 3.0])
    np.testing.assert_array_equal(city.to_xywdh(), xywdh)
    assert not city.boxes.flags.writeable


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ([0.0, 0.0, 0.0, 1.0, 1.0], "row 1: width"),
        ([0.0, 0.0, 1.0, -1.0, 1.0], "row 1: depth"),
        ([0.0, 0.0, 1.0, 1.0, -2.0], "row 1: height"),
        ([np.nan, 0.0, 1.0, 1.0, 1.0], "row 1: x"),
    ],
)
def test_from_boxes_names_the_bad_row(row, match):
    with pytest.raises(ValueError, match=match):
        City.from_boxes([[0.0, 0.0, 1.0, 1.0, 1.0], row])


def test_constructor_validates_boxes():
    with pytest.raises(ValueError, match=r"shape \(M, 5\)"):
        City(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="row 0: x1 must be > x0"):
        City([[5.0, 0.0, 1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match="index_origin_xy_m"):
        City([[0.0, 0.0, 1.0, 1.0, 1.0]], index_origin_xy_m=(0.5, 0.0))


def test_csv_round_trip(tmp_path, urban_city):
    path = tmp_path / "city.csv"
    urban_city.to_csv(path)
    loaded = City.from_csv(path)
    np.testing.assert_allclose(loaded.boxes, urban_city.boxes, rtol=0, atol=1e-9)
    assert path.read_text().splitlines()[0] == "x,y,width,depth,height"


def test_csv_header_only_gives_empty_city(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("x,y,width,depth,height\n")
    assert City.from_csv(path).n_buildings == 0


def test_csv_columns_in_any_order(tmp_path):
    path = tmp_path / "swapped.csv"
    path.write_text("height, width,depth,x,y\n12,3,4,100,200\n\n")
    np.testing.assert_array_equal(City.from_csv(path).boxes, [[100.0, 200.0, 103.0, 204.0, 12.0]])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("x,y,w,d,h\n", r"city\.csv:1: header"),
        ("x,y,width,depth,height\n0,0,1,1,1\n0,0,2,2,2\n0,0,-1,1,1\n", r"city\.csv:4: width"),
        ("x,y,width,depth,height\n0,0,1,1,1\n0,0,1,one,1\n", r"city\.csv:3: not a number"),
        ("x,y,width,depth,height\n0,0,1,1\n", r"city\.csv:2: expected 5 fields"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, text, match):
    path = tmp_path / "city.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        City.from_csv(path)


def test_height_raster_loader():
    heights = np.array([[0.0, 10.0, 10.0, 0.0], [5.0, 5.0, 0.0, 20.0]])
    city = City.from_height_raster(heights, cell_m=2.0, origin_xy_m=(100.0, 200.0))
    # Runs of equal height along x are merged, unless their built neighbours above or below
    # change; sides facing a built cell reach 1e-6 cell (2e-6 m) into it.
    s = 2e-6
    np.testing.assert_allclose(
        city.boxes,
        [
            [102.0, 200.0, 104.0 + s, 202.0 + s, 10.0],
            [104.0 - s, 200.0, 106.0, 202.0, 10.0],
            [100.0, 202.0, 102.0 + s, 204.0, 5.0],
            [102.0 - s, 202.0 - s, 104.0, 204.0, 5.0],
            [106.0, 202.0, 108.0, 204.0, 20.0],
        ],
        rtol=0,
        atol=1e-12,
    )
    j, i = np.mgrid[0:2, 0:4]
    np.testing.assert_array_equal(city.height_at(101.0 + 2 * i, 201.0 + 2 * j), heights)


def test_height_raster_rays_along_seams_inside_a_block_are_blocked():
    # A solid 3 × 3 block of 10 m cells, 30 m tall: rays inside it along its raster lines
    # are blocked, rays along its outer walls graze and are LoS.
    city = City.from_height_raster(np.full((3, 3), 30.0), cell_m=10.0)
    starts = [[10.0, -5.0, 5.0], [-5.0, 20.0, 5.0], [0.0, -5.0, 5.0], [-5.0, 30.0, 5.0]]
    ends = [[10.0, 35.0, 5.0], [35.0, 20.0, 5.0], [0.0, 35.0, 5.0], [35.0, 30.0, 5.0]]
    assert city.los(starts, ends).tolist() == [False, False, True, True]


def test_height_raster_los_equals_one_box_per_cell():
    rng = np.random.default_rng(4)
    heights = rng.integers(0, 4, (15, 18)) * (rng.random((15, 18)) < 0.6) * 5.0
    merged = City.from_height_raster(heights, cell_m=2.0, origin_xy_m=(-3.0, 1.0))
    j, i = np.nonzero(heights)
    per_cell = City.from_boxes(
        np.column_stack([-3.0 + 2.0 * i, 1.0 + 2.0 * j, np.full((len(i), 2), 2.0), heights[j, i]])
    )
    assert merged.n_buildings < per_cell.n_buildings
    starts = np.column_stack([rng.uniform(-8, 40, (600, 2)), rng.uniform(0, 25, 600)])
    ends = np.column_stack([rng.uniform(-8, 40, (600, 2)), rng.uniform(0, 25, 600)])
    np.testing.assert_array_equal(merged.los(starts, ends), per_cell.los(starts, ends))
    # On the raster lines the unmerged boxes leave zero-width seams, the merged city not.
    starts, ends = np.round(starts), np.round(ends)
    merged_los = merged.los(starts, ends)
    np.testing.assert_array_equal(merged_los, reference_los(merged.boxes, starts, ends))
    per_cell_los = per_cell.los(starts, ends)
    assert np.all(merged_los <= per_cell_los) and np.any(merged_los < per_cell_los)


@pytest.mark.parametrize(
    ("heights", "cell_m", "match"),
    [
        (np.zeros(4), 1.0, "2-D"),
        (np.array([[0.0, -1.0]]), 1.0, r"heights_m\[0, 1\]"),
        (np.zeros((2, 2)), 0.0, "cell_m"),
    ],
)
def test_height_raster_rejects_bad_input(heights, cell_m, match):
    with pytest.raises(ValueError, match=match):
        City.from_height_raster(heights, cell_m)


def test_height_at(urban_city):
    x0, y0, x1, y1, height = urban_city.boxes.T
    centre_x, centre_y = (x0 + x1) / 2, (y0 + y1) / 2
    np.testing.assert_array_equal(urban_city.height_at(centre_x, centre_y), height)
    # Streets, outside the city, and broadcasting of the inputs.
    assert urban_city.height_at(np.array([5.0, -100.0, 3000.0])[:, None], [5.0, 50.0]).shape == (
        3,
        2,
    )
    assert np.all(urban_city.height_at([5.0, -100.0, 3000.0], [5.0, 50.0, 50.0]) == 0.0)
    # Walls and corners belong to the building.
    np.testing.assert_array_equal(urban_city.height_at(x1, y1), height)


def test_height_at_takes_the_taller_of_overlapping_boxes():
    city = City.from_boxes([[0.0, 0.0, 10.0, 10.0, 5.0], [5.0, 5.0, 10.0, 10.0, 8.0]])
    assert city.height_at([2.0, 7.0, 12.0], [2.0, 7.0, 2.0]).tolist() == [5.0, 8.0, 0.0]


def test_ratios_validate_area():
    city = City.from_boxes([[0.0, 0.0, 10.0, 10.0, 5.0]])
    assert city.built_up_ratio(400.0) == 0.25
    assert city.density_per_km2(1e6) == 1.0
    with pytest.raises(ValueError, match="area_m2"):
        city.built_up_ratio(0.0)
