"""Radio map: equals the direct link budget, cache round trip, corruption recovery, key."""

from __future__ import annotations

import json
import os
import pickle
import time
import warnings

import numpy as np
import pytest

from multiuav.physics import radiomap as rm
from multiuav.physics.linkbudget import link_budget
from multiuav.physics.scene import build_city, lattice_points_m
from multiuav.scenarios import get_scenario


@pytest.fixture(autouse=True)
def _fresh_memory():
    rm.clear_memory_cache()
    yield
    rm.clear_memory_cache()


@pytest.mark.parametrize("beam", ["fixed", "steered"])
def test_map_equals_direct_link_budget(tmp_path, beam):
    scenario = get_scenario("tiny", {"bands": {"mmwave": {"beam": beam}}})
    radio_map = rm.get_radio_map(scenario, cache_dir=tmp_path)
    points = lattice_points_m(scenario)
    rng = np.random.default_rng(0)
    idx = tuple(rng.integers(0, n, 300) for n in radio_map.shape)
    lb = link_budget(scenario, points[idx], city=build_city(scenario))
    np.testing.assert_array_equal(radio_map.los[idx], lb.los)
    for b, name in enumerate(("sub6", "mmwave")):
        np.testing.assert_allclose(radio_map.rsrp_dbm[b][idx], lb[name].rsrp_dbm, atol=1e-4)
        np.testing.assert_allclose(
            radio_map.serving_rsrp_dbm[b][idx], lb[name].serving_rsrp_dbm, atol=1e-4
        )
        np.testing.assert_array_equal(radio_map.serving_cell[b][idx], lb[name].serving_cell)
    assert (radio_map.serving_rsrp_dbm is radio_map.rsrp_dbm) == (beam == "fixed")


def test_paper_map_has_mixed_los_and_sane_values(tmp_path):
    scenario = get_scenario("paper")
    radio_map = rm.get_radio_map(scenario, cache_dir=tmp_path)
    assert radio_map.rsrp_dbm.shape == (2, 201, 201, 7, 15)
    assert radio_map.los.shape == (201, 201, 7, 5)
    los_by_height = radio_map.los.mean(axis=(0, 1, 3))
    assert 0.2 < los_by_height[0] < los_by_height[-1] < 1.0  # more LoS higher up
    assert np.all(np.isfinite(radio_map.rsrp_dbm))
    points = lattice_points_m(scenario)
    rng = np.random.default_rng(1)
    idx = tuple(rng.integers(0, n, 200) for n in radio_map.shape)
    lb = link_budget(scenario, points[idx])
    np.testing.assert_array_equal(radio_map.los[idx], lb.los)
    np.testing.assert_allclose(radio_map.rsrp_dbm[1][idx], lb.mmwave.rsrp_dbm, atol=1e-4)


def test_cache_round_trip_does_not_rebuild(tmp_path, monkeypatch):
    scenario = get_scenario("tiny")
    first = rm.get_radio_map(scenario, cache_dir=tmp_path)
    assert rm.cache_path(scenario, tmp_path).is_file()
    rm.clear_memory_cache()
    monkeypatch.setattr(rm, "build_radio_map", _no_build)
    second = rm.get_radio_map(scenario, cache_dir=tmp_path)
    assert second is not first
    for name in ("rsrp_dbm", "serving_rsrp_dbm", "serving_cell", "los"):
        np.testing.assert_array_equal(getattr(second, name), getattr(first, name))
    assert rm.get_radio_map(scenario, cache_dir=tmp_path) is second  # shared in-process


def _no_build(*args, **kwargs):
    raise AssertionError("the radio map was rebuilt although a valid cache file exists")


def _corrupt_garbage(path):
    path.write_bytes(b"this is not a zip file")


def _corrupt_truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _corrupt_version(path):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["format_version"] = -1
    arrays["meta"] = np.array(json.dumps(meta))
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _corrupt_shape(path):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["los"] = arrays["los"][:-1]
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


@pytest.mark.parametrize(
    "corrupt", [_corrupt_garbage, _corrupt_truncate, _corrupt_version, _corrupt_shape]
)
def test_corrupt_or_stale_cache_is_reported_and_rebuilt(tmp_path, corrupt):
    scenario = get_scenario("tiny")
    good = rm.get_radio_map(scenario, cache_dir=tmp_path)
    path = rm.cache_path(scenario, tmp_path)
    corrupt(path)
    rm.clear_memory_cache()
    with pytest.warns(rm.RadioMapCacheWarning, match="unusable"):
        rebuilt = rm.get_radio_map(scenario, cache_dir=tmp_path)
    np.testing.assert_array_equal(rebuilt.rsrp_dbm, good.rsrp_dbm)
    rm.clear_memory_cache()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the rewritten file is valid again
        rm.get_radio_map(scenario, cache_dir=tmp_path)
    assert not list(tmp_path.glob("*.tmp"))  # no temporary files left behind


def test_key_ignores_non_physics_fields():
    base = get_scenario("paper")
    key = rm.radio_map_key(base)
    for overrides in (
        {"reward": {"rate": 0.5, "progress": 1.0}},
        {"threshold": "T1"},
        {"episode": {"max_moves": 50, "destination_m": None}},
        {"channel": {"fading": False, "rate": "ergodic"}},
        {"bands": {"sub6": {"noise_figure_db": 7.0, "nakagami_m_los": 2.0}}},
        {"bands": {"mmwave": {"bandwidth_hz": 3.6e6}}},
        {"network": {"interference_scope": "other_dus", "coupling": "full_buffer"}},
        {"name": "renamed"},
    ):
        assert rm.radio_map_key(base.with_overrides(overrides)) == key, overrides


def test_key_changes_with_physics_fields():
    base = get_scenario("paper")
    keys = {rm.radio_map_key(base)}
    for overrides in (
        {"seed": 1},
        {"network": {"du_height_m": [30.0] * 5}},
        {"network": {"sector_azimuths_deg": [0.0, 120.0, 240.0]}},
        {"bands": {"sub6": {"tilt_deg": 5.0}}},
        {"bands": {"mmwave": {"pathloss_model": "ci28"}}},
        {"bands": {"mmwave": {"beam": "steered"}}},
        {"bands": {"sub6": {"tx_power_dbm": 33.0}}},
        {"city": {"kind": "none"}},
        {"city": {"gamma_m": 20.0}},
        {"channel": {"shadowing": True}},
        {"channel": {"los_model": "statistical"}},
        {"area": {"h_max_m": 110.0}},
    ):
        keys.add(rm.radio_map_key(base.with_overrides(overrides)))
    assert len(keys) == 13


def test_key_follows_the_content_of_a_user_city_file(tmp_path):
    csv = tmp_path / "city.csv"
    csv.write_text("x,y,width,depth,height\n100,100,20,20,30\n")
    scenario = get_scenario("tiny", {"city": {"kind": "boxes", "path": str(csv)}})
    key = rm.radio_map_key(scenario)
    csv.write_text("x,y,width,depth,height\n100,100,20,20,40\n")
    assert rm.radio_map_key(scenario) != key


def test_pickle_carries_the_scenario_not_the_arrays(tmp_path):
    scenario = get_scenario("tiny")
    radio_map = rm.get_radio_map(scenario, cache_dir=tmp_path)
    blob = pickle.dumps(radio_map)
    assert len(blob) < 20_000 < radio_map.rsrp_dbm.nbytes
    assert pickle.loads(blob) is radio_map  # same process: the shared map
    rm.clear_memory_cache()
    restored = pickle.loads(blob)  # "another process": loaded from the disk cache
    np.testing.assert_array_equal(restored.rsrp_dbm, radio_map.rsrp_dbm)


def test_arrays_are_read_only(tmp_path):
    radio_map = rm.get_radio_map(get_scenario("tiny"), cache_dir=tmp_path)
    with pytest.raises(ValueError, match="read-only"):
        radio_map.rsrp_dbm[0, 0, 0, 0, 0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        radio_map.rsrp_mw[0, 0, 0, 0, 0] = 0.0


def test_statistical_los_follows_the_probability(tmp_path):
    scenario = get_scenario("paper", {"channel": {"los_model": "statistical"},
                                      "area": {"h_max_m": 80.0},
                                      "episode": {"destination_m": None}})
    radio_map = rm.build_radio_map(scenario)
    from multiuav.physics.channel import uma_av_los_probability
    from multiuav.physics.scene import du_positions_m

    pts = lattice_points_m(scenario)
    du = du_positions_m(scenario)
    d2d = np.hypot(pts[..., None, 0] - du[:, 0], pts[..., None, 1] - du[:, 1])
    expected = uma_av_los_probability(d2d, pts[..., None, 2]).mean()
    assert radio_map.los.mean() == pytest.approx(expected, abs=0.005)


def test_shadowing_changes_the_map_reproducibly():
    base = get_scenario("tiny")
    shadowed = base.with_overrides({"channel": {"shadowing": True}})
    a, b = rm.build_radio_map(shadowed), rm.build_radio_map(shadowed)
    np.testing.assert_array_equal(a.rsrp_dbm, b.rsrp_dbm)
    diff = a.rsrp_dbm.astype(float) - rm.build_radio_map(base).rsrp_dbm
    assert 3.0 < diff[0].std() < 8.0  # TR 36.777: 2-6 dB; Akdeniz: 5.8-8.7 dB


def test_index_of_rejects_off_lattice_points(tmp_path):
    radio_map = rm.get_radio_map(get_scenario("tiny"), cache_dir=tmp_path)
    ix, iy, ih = radio_map.index_of([[10.0, 20.0, 70.0]])
    assert (ix[0], iy[0], ih[0]) == (1, 2, 1)
    with pytest.raises(ValueError, match="not lattice points"):
        radio_map.index_of([[15.0, 20.0, 70.0]])
    with pytest.raises(ValueError, match="not lattice points"):
        radio_map.index_of([[10.0, 20.0, 130.0]])


# --------------------------------------------------------------------------- reliability


def test_unwritable_cache_warns_once_and_runs_from_memory(tmp_path):
    scenario = get_scenario("tiny")
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    rm.cache_path(scenario, blocked).mkdir()  # a folder where the file should be
    with pytest.warns(rm.RadioMapCacheWarning, match="cannot be written") as caught:
        radio_map = rm.get_radio_map(scenario, cache_dir=blocked)
        rm._MEMORY.clear()  # a second build in the same folder: no second warning
        rm.get_radio_map(scenario, cache_dir=blocked)
    assert len([w for w in caught if issubclass(w.category, rm.RadioMapCacheWarning)]) == 1
    assert radio_map.rsrp_dbm.shape[1:4] == radio_map.shape
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("x")
    rm.clear_memory_cache()
    with pytest.warns(rm.RadioMapCacheWarning, match="cannot be written"):
        rm.get_radio_map(scenario, cache_dir=not_a_folder / "cache")


def test_stale_temporary_files_are_removed_and_modes_follow_the_umask(tmp_path):
    scenario = get_scenario("tiny")
    stale = tmp_path / f"radiomap-v1-x.npz.tmp-{2**22 + 1}-abc.npz"  # pid above pid_max
    stale.write_bytes(b"\0" * 100)
    mine = tmp_path / f"radiomap-v1-y.npz.tmp-{os.getpid()}-abc.npz"  # a live writer's
    mine.write_bytes(b"\0")
    fresh = tmp_path / f"radiomap-v1-z.npz.tmp-{2**22 + 1}-abc.npz"  # maybe another machine's
    fresh.write_bytes(b"\0")
    an_hour_ago = time.time() - 3600
    os.utime(stale, (an_hour_ago, an_hour_ago))
    old = os.umask(0o022)
    try:
        rm.get_radio_map(scenario, cache_dir=tmp_path)
    finally:
        os.umask(old)
    assert not stale.exists() and mine.exists() and fresh.exists()
    assert rm.cache_path(scenario, tmp_path).stat().st_mode & 0o777 == 0o644


def test_memory_cache_keeps_the_most_recent_maps(monkeypatch):
    scenarios = [get_scenario("tiny", {"seed": s}) for s in range(3)]
    rm.set_max_maps(2)
    try:
        first = rm.get_radio_map(scenarios[0], use_disk=False)
        rm.get_radio_map(scenarios[1], use_disk=False)
        assert rm.get_radio_map(scenarios[0], use_disk=False) is first  # now most recent
        rm.get_radio_map(scenarios[2], use_disk=False)  # evicts scenario 1
        assert set(rm._MEMORY) == {rm.radio_map_key(scenarios[0]),
                                   rm.radio_map_key(scenarios[2])}
    finally:
        rm.set_max_maps(None)
    monkeypatch.setenv("MULTIUAV_MAX_MAPS", "7")
    assert rm.max_maps() == 7
    monkeypatch.setenv("MULTIUAV_MAX_MAPS", "none")
    with pytest.raises(ValueError, match="MULTIUAV_MAX_MAPS"):
        rm.max_maps()
