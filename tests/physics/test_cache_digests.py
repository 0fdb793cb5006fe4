"""Cache files are checked against the content digests stored in them: a valid ``.npz`` whose
numbers were changed, or whose indices leave their range, is rebuilt, never used."""

from __future__ import annotations

import gc
import importlib
import json
import warnings

import numpy as np
import pytest

from multiuav import get_scenario
from multiuav.physics import radiomap as rm

solve_mod = importlib.import_module("multiuav.optimum.solve")  # the package exports solve()


def _rewrite(path, change) -> None:
    """Change arrays of an ``.npz`` and write it back as a valid ``.npz`` (meta kept)."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _map_again(scenario, tmp_path):
    rm.clear_memory_cache()
    with pytest.warns(rm.RadioMapCacheWarning, match="unusable") as caught:
        rebuilt = rm.get_radio_map(scenario, cache_dir=tmp_path)
    return rebuilt, " ".join(str(w.message) for w in caught)


def test_a_radio_map_with_its_rsrp_raised_by_30_db_is_rebuilt(tmp_path):
    scenario = get_scenario("tiny")
    rm.clear_memory_cache()
    good = rm.get_radio_map(scenario, cache_dir=tmp_path)
    _rewrite(rm.cache_path(scenario, tmp_path),
             lambda a: a.update(rsrp_dbm=a["rsrp_dbm"] + np.float32(30.0)))
    rebuilt, said = _map_again(scenario, tmp_path)
    assert "rsrp_dbm does not match its content digest" in said
    np.testing.assert_array_equal(rebuilt.rsrp_dbm, good.rsrp_dbm)


def test_a_serving_cell_out_of_range_is_caught_at_load_and_rebuilt(tmp_path):
    from multiuav.fileio import array_digest

    scenario = get_scenario("tiny")
    rm.clear_memory_cache()
    good = rm.get_radio_map(scenario, cache_dir=tmp_path)
    path = rm.cache_path(scenario, tmp_path)

    def out_of_range(arrays):
        arrays["serving_cell"] = arrays["serving_cell"].copy()
        arrays["serving_cell"].flat[0] = 99
        meta = json.loads(str(arrays["meta"]))  # digests made to match: the range check
        meta["digests"]["serving_cell"] = array_digest(arrays["serving_cell"])
        arrays["meta"] = np.array(json.dumps(meta))

    _rewrite(path, out_of_range)
    rebuilt, said = _map_again(scenario, tmp_path)
    assert "serving_cell holds cells" in said and "outside 0.." in said
    np.testing.assert_array_equal(rebuilt.serving_cell, good.serving_cell)


def test_an_edited_optimum_cache_is_recomputed(tmp_path):
    scenario = get_scenario("tiny")
    solve_mod.clear_memory_cache()
    best = solve_mod.solve(scenario, "smart", cache_dir=tmp_path)
    (path,) = [p for p in tmp_path.glob("optimum-*.npz") if not p.name.endswith("costs.npz")]
    _rewrite(path, lambda a: a.update(value=a["value"] * 0.5))
    solve_mod.clear_memory_cache()
    with pytest.warns(solve_mod.OptimumCacheWarning, match="does not match its content digest"):
        again = solve_mod.solve(scenario, "smart", cache_dir=tmp_path)
    np.testing.assert_array_equal(again.value, best.value)


def test_a_truncated_npz_is_refused_without_an_unclosed_file(tmp_path):
    from multiuav.fileio import load_npz, save_npz

    path = tmp_path / "x.npz"
    save_npz(path, {"a": np.arange(1000.0)}, {"what": "test"})
    assert load_npz(path)[0]["what"] == "test"
    path.write_bytes(path.read_bytes()[:300])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResourceWarning)
        with pytest.raises(ValueError, match=r"not a readable \.npz"):
            load_npz(path)
        gc.collect()  # an unclosed file would warn here


def test_load_npz_names_what_is_wrong(tmp_path):
    from multiuav.fileio import load_npz, save_npz

    path = tmp_path / "x.npz"
    with open(path, "wb") as fh:
        np.savez(fh, meta=np.array("{}"), a=np.zeros(3))
    with pytest.raises(ValueError, match="no content digests"):
        load_npz(path)
    save_npz(path, {"a": np.zeros(3)}, {})
    _rewrite(path, lambda a: a.update(b=np.ones(2)))
    with pytest.raises(ValueError, match="but digests of"):
        load_npz(path)
