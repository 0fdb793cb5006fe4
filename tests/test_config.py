"""Scenario configuration: validation messages, JSON round trip, overrides, presets."""

from __future__ import annotations

import dataclasses

import pytest

from multiuav.config import BandConfig, ConfigError, Scenario
from multiuav.scenarios import get_scenario, list_scenarios


@pytest.mark.parametrize("name", ["paper", "paper-multi", "tiny"])
def test_json_round_trip(name):
    scenario = get_scenario(name)
    assert Scenario.from_json(scenario.to_json()) == scenario
    assert Scenario.from_dict(scenario.to_dict()) == scenario


def test_paper_preset_matches_model_table():
    s = get_scenario("paper")
    assert s.area.shape == (201, 201, 7)
    assert s.network.n_cells == 15
    assert (s.bands.sub6.carrier_ghz, s.bands.sub6.bandwidth_hz, s.bands.sub6.tx_power_dbm) == (
        2.0, 180e3, 30.0)
    assert (s.bands.mmwave.carrier_ghz, s.bands.mmwave.bandwidth_hz,
            s.bands.mmwave.tx_power_dbm) == (28.0, 1800e3, 20.0)
    assert (s.bands.sub6.nakagami_m_los, s.bands.mmwave.nakagami_m_los) == (1.0, 3.0)
    assert {t.name: (t.sub6_bps, t.mmwave_bps) for t in s.thresholds} == {
        "T1": (150e3, 3e6), "T2": (300e3, 3e6), "T3": (400e3, 4e6)}
    assert (s.reward.time, s.reward.rate, s.reward.switch) == (0.1, 0.8, 0.1)
    assert (s.city.alpha, s.city.beta_per_km2, s.city.gamma_m, s.city.max_height_m) == (
        0.3, 500.0, 15.0, 50.0)
    assert s.episode.max_moves == 200
    assert s.episode.destination_m == (1500.0, 1500.0, 100.0)


def test_threshold_selection():
    assert get_scenario("paper", {"threshold": "T1"}).threshold_bps == (150e3, 3e6)


@pytest.mark.parametrize(
    "overrides,message",
    [
        ({"bands": {"sub6": {"bandwidth_hz": -1}}},
         "scenario.bands.sub6.bandwidth_hz must be > 0, got -1.0"),
        ({"bands": {"mmwave": {"pathloss_model": "foo"}}}, "scenario.bands.mmwave.pathloss_model"),
        ({"bands": {"mmwave": {"beam": "wide"}}}, "scenario.bands.mmwave.beam"),
        ({"bands": {"sub6": {"n_rows": 0}}}, "scenario.bands.sub6.n_rows"),
        ({"bands": {"sub6": {"tilt_deg": 95}}}, "scenario.bands.sub6.tilt_deg"),
        ({"bands": {"mmwave": {"nakagami_m_los": 0.1}}}, "scenario.bands.mmwave.nakagami_m_los"),
        ({"area": {"step_m": 0}}, "scenario.area.step_m"),
        ({"area": {"x_max_m": 2005}}, "scenario.area.x_max_m must be a multiple of step_m"),
        ({"area": {"h_min_m": 130}}, "scenario.area.h_max_m"),
        ({"city": {"kind": "lego"}}, "scenario.city.kind"),
        ({"city": {"alpha": 1.5}}, "scenario.city.alpha must be in (0, 1)"),
        ({"city": {"kind": "raster"}}, "scenario.city.path"),
        ({"city": {"kind": "boxes", "boxes": [[0, 0, -1, 1, 1]]}}, "scenario.city.boxes[0]"),
        ({"network": {"du_height_m": [25.0]}}, "scenario.network.du_height_m"),
        ({"network": {"du_xy_m": [[5000, 0]], "du_height_m": [25]}}, "scenario.network.du_xy_m[0]"),
        ({"network": {"interference_scope": "some"}}, "scenario.network.interference_scope"),
        ({"network": {"coupling": "x"}}, "scenario.network.coupling"),
        ({"network": {"du_azimuth_offset_deg": [1.0]}}, "scenario.network.du_azimuth_offset_deg"),
        ({"channel": {"los_model": "magic"}}, "scenario.channel.los_model"),
        ({"channel": {"fading": "yes"}}, "scenario.channel.fading must be true or false"),
        ({"channel": {"ergodic_draws": 0}}, "scenario.channel.ergodic_draws"),
        ({"threshold": "T9"}, "scenario.threshold must be one of"),
        ({"thresholds": [{"name": "A", "sub6_bps": -5, "mmwave_bps": 1}]},
         "scenario.thresholds[0].sub6_bps"),
        ({"episode": {"max_moves": 0}}, "scenario.episode.max_moves"),
        ({"episode": {"destination_m": [1505, 1500, 100]}}, "scenario.episode.destination_m"),
        ({"episode": {"start_max_manhattan_m": 100}}, "scenario.episode.start_max_manhattan_m"),
        ({"episode": {"initial_band": "lte"}}, "scenario.episode.initial_band"),
        ({"reward": {"rate": -0.8}}, "scenario.reward.rate must be >= 0"),
        ({"reward": {"rate_cost_cap": 0}}, "scenario.reward.rate_cost_cap"),
        ({"seed": -1}, "scenario.seed"),
        ({"seed": 1.5}, "scenario.seed"),
    ],
)
def test_bad_field_names_field_and_value(overrides, message):
    with pytest.raises(ConfigError) as info:
        get_scenario("paper", overrides)
    assert message in str(info.value)


def test_unknown_keys_are_rejected_at_every_level():
    with pytest.raises(ConfigError, match=r"unknown field scenario\.bandz"):
        get_scenario("paper", {"bandz": {}})
    with pytest.raises(ConfigError, match=r"unknown field scenario\.bands\.sub6\.bandwdth_hz"):
        get_scenario("paper", {"bands": {"sub6": {"bandwdth_hz": 1}}})
    data = get_scenario("paper").to_dict()
    data["channel"]["fadding"] = True
    with pytest.raises(ConfigError, match=r"unknown field scenario\.channel\.fadding"):
        Scenario.from_dict(data)


def test_unknown_preset():
    with pytest.raises(ConfigError, match="unknown scenario 'papr'"):
        get_scenario("papr")
    assert {"paper", "paper-multi", "tiny"} <= set(list_scenarios())


def test_configs_are_frozen_and_direct_construction_validates():
    s = get_scenario("paper")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 3  # type: ignore[misc]
    with pytest.raises(ConfigError, match=r"band\.bandwidth_hz must be > 0"):
        BandConfig(carrier_ghz=2, bandwidth_hz=0, tx_power_dbm=30, pathloss_model="uma_av",
                   n_rows=8, n_cols=1, tilt_deg=10, nakagami_m_los=1, nakagami_m_nlos=1)


def test_overrides_leave_the_original_alone():
    base = get_scenario("paper")
    changed = base.with_overrides({"network": {"du_xy_m": [[100, 100]], "du_height_m": [30]}})
    assert changed.network.n_dus == 1 and base.network.n_dus == 5
    assert changed.network.du_xy_m == ((100.0, 100.0),)


def test_bad_json():
    with pytest.raises(ConfigError, match="not valid JSON"):
        Scenario.from_json("{nope")


def test_merge_overrides_merges_nested_mappings_without_touching_its_inputs():
    from multiuav.config import merge_overrides

    base = {"network": {"coupling": "network_band", "du_height_m": [25.0]}, "threshold": "T1"}
    merged = merge_overrides(base, {"network": {"coupling": "full_buffer"}, "threshold": "T3"})
    assert merged == {"network": {"coupling": "full_buffer", "du_height_m": [25.0]},
                      "threshold": "T3"}
    assert base["network"]["coupling"] == "network_band"  # a copy, not an in-place merge
