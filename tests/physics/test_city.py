"""Tests of multiuav.physics.city: constructors, loaders and queries (MODEL.md §2)."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.physics.city import City
from tests.physics.cities import reference_los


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
