"""The scene (DUs, sectors, interference mask, city) is built once per scenario and shared."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.physics import scene as scene_mod
from multiuav.physics.scene import (
    build_city,
    du_positions_m,
    interference_mask,
    scene_of,
    sector_azimuths_deg,
)


def test_one_scene_per_scenario_with_the_same_geometry():
    s = multiuav.get_scenario("tiny")
    scene = scene_of(s)
    assert scene_of(multiuav.get_scenario("tiny")) is scene  # equal scenario, same scene
    np.testing.assert_array_equal(scene.du_xyz, du_positions_m(s))
    np.testing.assert_array_equal(scene.sector_az_deg, sector_azimuths_deg(s))
    np.testing.assert_array_equal(scene.interference_mask, interference_mask(s))
    assert scene.city is scene.city  # built once
    np.testing.assert_array_equal(scene.city.to_xywdh(), build_city(s).to_xywdh())
    with pytest.raises(ValueError):
        scene.du_xyz[0, 0] = 1.0  # shared arrays are read-only
    other = scene_of(multiuav.get_scenario("tiny", {"network": {"interference_scope":
                                                                "other_dus"}}))
    assert other is not scene
    assert other.interference_mask.sum() < scene.interference_mask.sum()


def test_an_edited_city_file_gives_a_new_scene(tmp_path):
    path = tmp_path / "city.csv"
    path.write_text("x,y,width,depth,height\n100,100,20,20,30\n")
    s = multiuav.get_scenario("tiny", {"city": {"kind": "boxes", "path": str(path)}})
    first = scene_of(s).city
    path.write_text("x,y,width,depth,height\n100,100,20,20,30\n200,200,20,20,40\n")
    second = scene_of(s).city
    assert len(second.to_xywdh()) == len(first.to_xywdh()) + 1


def test_the_scene_cache_is_bounded():
    for seed in range(scene_mod._MAX_SCENES + 3):
        scene_of(multiuav.get_scenario("tiny", {"seed": seed}))
    assert len(scene_mod._SCENES) <= scene_mod._MAX_SCENES
