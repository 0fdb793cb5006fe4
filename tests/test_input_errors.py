"""Bad input gets a clear error naming it and settings that validate
never crash a run later."""

from __future__ import annotations

import re

import numpy as np
import pytest

import multiuav
from multiuav.config import ConfigError
from multiuav.physics.radiomap import build_radio_map
from multiuav.scenarios import get_scenario


def test_start_min_zero_never_draws_the_destination():
    env = multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind",
                                episode={"start_min_manhattan_m": 0.0,
                                         "start_max_manhattan_m": 20.0})
    dest = np.array(env.scenario.episode.destination_m)
    for seed in range(300):
        env.reset(seed=seed)
        starts = env.unwrapped.sim.to_metres(env.unwrapped.state.pos)
        assert not np.any(np.all(np.isclose(starts, dest), axis=1))


@pytest.mark.parametrize("city,match", [
    ({"kind": "boxes", "path": 5}, r"scenario\.city\.path must be a file name"),
    ({"kind": "boxes", "path": "a.csv", "boxes": [[0, 0, 10, 10, 10]]},
     r"scenario\.city\.boxes must be empty when path is set"),
    ({"kind": "boxes", "boxes": [[500, 0, 10, 10, 10]]},
     r"scenario\.city\.boxes\[0\] must overlap the area"),
])
def test_bad_city_settings(city, match):
    with pytest.raises(ConfigError, match=match):
        get_scenario("tiny", {"city": city})


def test_absurd_transmit_power_is_rejected():
    with pytest.raises(ConfigError, match=r"tx_power_dbm must be in \[-100, 100\] dBm"):
        get_scenario("tiny", {"bands": {"sub6": {"tx_power_dbm": 1e6}}})


def test_city_files_that_cannot_be_used_name_the_file(tmp_path):
    binary = tmp_path / "city.csv"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ValueError, match=re.escape(f"{binary}: not a UTF-8 text CSV file")):
        build_radio_map(get_scenario("tiny", {"city": {"kind": "boxes", "path": str(binary)}}))
    outside = tmp_path / "outside.csv"
    outside.write_text("x,y,width,depth,height\n10,10,5,5,20\n900,900,5,5,20\n")
    with pytest.raises(ValueError, match=r"box 1 .* lies wholly outside"):
        build_radio_map(get_scenario("tiny", {"city": {"kind": "boxes", "path": str(outside)}}))
    raster = tmp_path / "heights.npy"
    np.save(raster, np.zeros((10, 10)))  # the tiny area needs 40 x 40 cells of 10 m
    with pytest.raises(ValueError, match=r"has shape \(10, 10\).*needs \(40, 40\)"):
        build_radio_map(get_scenario("tiny", {"city": {"kind": "raster", "path": str(raster)}}))
    garbage = tmp_path / "heights.csv"
    garbage.write_text("1,2,x\n")
    with pytest.raises(ValueError, match="not a height map"):
        build_radio_map(get_scenario("tiny", {"city": {"kind": "raster", "path": str(garbage)}}))
    np.save(raster, np.full((40, 40), 5.0))
    city_map = build_radio_map(get_scenario("tiny", {"city": {"kind": "raster",
                                                              "path": str(raster)}}))
    assert city_map.shape == (41, 41, 3)
