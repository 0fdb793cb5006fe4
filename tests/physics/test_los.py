"""Tests of multiuav.physics.los: the exact line of sight of MODEL.md §2 against hand-built cases
and a brute-force reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from multiuav.physics import los as los_module
from multiuav.physics.city import City
from multiuav.physics.p1410 import generate_p1410_city
from tests.conftest import load_vectors
from tests.physics.cities import DU_HEIGHT_M, URBAN, random_city, random_segments, reference_los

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
    monkeypatch.setattr(los_module, "_SEGMENT_BATCH", 97)
    monkeypatch.setattr(los_module, "_CELL_PAIR_BUDGET", 13)
    monkeypatch.setattr(los_module, "_BOX_PAIR_BUDGET", 5)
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
