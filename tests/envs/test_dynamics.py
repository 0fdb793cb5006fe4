"""Dynamics of MODEL §9–§10: band rules, moves, arrival, truncation, reward, bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import multiuav
from multiuav.config import BAND_NAMES
from multiuav.envs.parallel import INFO_KEYS, RATE_INFO_KEYS, REWARD_INFO_KEYS
from multiuav.sim.reward import REWARD_TERMS

TINY_DEST = (320.0, 320.0, 70.0)


def _env(policy="smart", n_uavs=1, **kw):
    return multiuav.parallel_env("tiny", n_uavs=n_uavs, band_policy=policy, **kw)


def _run(env, actions_fn, seed=0, options=None):
    obs, infos = env.reset(seed=seed, options=options)
    steps = []
    while env.agents:
        actions = {a: actions_fn(a, infos[a]) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        steps.append((obs, rew, term, trunc, infos))
    return steps


def _back_and_forth(agent, info):
    return 0 if info["position_m"][0] < 200 else 1


def test_smart_switches_exactly_when_asked():
    env = _env("smart")
    env.reset(seed=1)
    band = "sub6"
    for t in range(20):
        ask = t % 3 == 0
        _, _, _, _, infos = env.step({"uav_0": (6 if ask else 0) + (t % 2)})
        info = infos["uav_0"]
        assert info["switched"] == ask
        band = {"sub6": "mmwave", "mmwave": "sub6"}[band] if ask else band
        assert BAND_NAMES[info["band"]] == band
        assert info["reward_switch"] == (-1.0 if ask else 0.0)


def test_blind_switches_the_step_after_a_failure():
    env = _env("blind")
    steps = _run(env, lambda a, i: 0 if i["position_m"][0] < 390 else 1, seed=2)
    infos = [s[4]["uav_0"] for s in steps]
    assert any(i["failure"] for i in infos) and any(i["switched"] for i in infos)
    assert not infos[0]["switched"]
    for prev, cur in itertools.pairwise(infos):
        assert cur["switched"] == prev["failure"]
        assert (cur["band"] != prev["band"]) == cur["switched"]


def test_max_rate_takes_the_better_band_every_step():
    env = _env("max_rate")
    steps = _run(env, _back_and_forth, seed=3)
    for _, _, _, _, infos in steps:
        info = infos["uav_0"]
        rates = [info[k] for k in RATE_INFO_KEYS]
        assert info["rate_bps"] == pytest.approx(max(rates))
        if rates[0] != rates[1]:
            assert info["band"] == int(np.argmax(rates))


@pytest.mark.parametrize("policy", ["sub6", "mmwave"])
def test_single_band_policies_never_switch(policy):
    env = _env(policy)
    _obs, infos = env.reset(seed=4)
    assert infos["uav_0"]["band"] == BAND_NAMES.index(policy)
    for _, _, _, _, infos in _run(env, _back_and_forth, seed=4):
        assert BAND_NAMES[infos["uav_0"]["band"]] == policy and not infos["uav_0"]["switched"]


def test_blocked_moves_leave_the_uav_in_place():
    env = _env("sub6")
    env.reset(seed=0, options={"start": {"uav_0": (0.0, 400.0, 80.0)}})
    for move, blocked in ((1, True), (2, True), (4, True), (0, False), (5, False)):
        before = env.state.pos.copy()
        _, _, _, _, infos = env.step({"uav_0": move})
        assert infos["uav_0"]["blocked_move"] == blocked
        assert np.array_equal(env.state.pos, before) == blocked
    assert env.state.t == 5  # blocked moves still count


def test_arrival_terminates_and_removes_the_agent():
    env = _env("sub6", n_uavs=2)
    env.reset(seed=0, options={"start": {"uav_0": (310.0, 320.0, 70.0),
                                         "uav_1": (100.0, 100.0, 60.0)}})
    _obs, _rew, term, trunc, infos = env.step({"uav_0": 0, "uav_1": 0})
    assert term == {"uav_0": True, "uav_1": False}
    assert trunc == {"uav_0": False, "uav_1": False}
    assert infos["uav_0"]["arrived"] and infos["uav_0"]["position_m"] == TINY_DEST
    assert env.agents == ["uav_1"]


def test_truncation_after_k_moves():
    env = _env("sub6")
    steps = _run(env, lambda a, i: 0 if i["position_m"][0] < 60 else 1, seed=0,
                 options={"start": {"uav_0": (0.0, 0.0, 60.0)}})
    assert len(steps) == env.scenario.episode.max_moves == 60
    assert steps[-1][3] == {"uav_0": True} and steps[-1][2] == {"uav_0": False}
    assert not any(s[3]["uav_0"] for s in steps[:-1])


def test_reward_is_the_weighted_sum_of_its_terms():
    env = _env("smart", n_uavs=3, reward={"progress": 0.5, "arrival": 2.0})
    w = env.scenario.reward
    rng = np.random.default_rng(0)
    _obs, infos = env.reset(seed=5)
    while env.agents:
        _, rew, _, _, infos = env.step({a: int(rng.integers(12)) for a in env.agents})
        for a, r in rew.items():
            t = {term: infos[a][f"reward_{term}"] for term in REWARD_TERMS}
            assert r == pytest.approx(w.time * t["time"] + w.rate * t["rate"]
                                      + w.switch * t["switch"] + w.progress * t["progress"]
                                      + w.arrival * t["arrival"])
            rate, thr = infos[a]["rate_bps"], env.scenario.threshold_bps[infos[a]["band"]]
            assert t["rate"] == pytest.approx(-min(thr / rate, 5.0) if rate > 0 else -5.0)
            assert t["time"] == -1.0 and t["switch"] in (0.0, -1.0) and t["rate"] < 0
            assert t["progress"] in (-1.0, 0.0, 1.0)
            assert t["arrival"] == (1.0 if infos[a]["arrived"] else 0.0)


def test_failure_uses_the_current_bands_threshold():
    env = _env("smart", threshold="T1")
    steps = _run(env, lambda a, i: 6 * (i["position_m"][1] > 200) + 2, seed=6)
    thr = env.scenario.threshold_bps
    for _, _, _, _, infos in steps:
        i = infos["uav_0"]
        assert i["failure"] == (i["rate_bps"] < thr[i["band"]])


def test_multi_preset_draws_a_destination_per_uav():
    env = multiuav.parallel_env("paper-multi", n_uavs=4)
    obs, infos = env.reset(seed=0)
    dests = {infos[a]["destination_m"] for a in env.agents}
    assert len(dests) == 4
    assert obs["uav_0"].shape == (7,)  # position (3) + band (1, smart) + destination (3)
    for a in env.agents:
        d = np.abs(np.subtract(infos[a]["position_m"][:2], infos[a]["destination_m"][:2])).sum()
        assert 300 <= d <= 1000


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "actions,match",
    [
        ({}, "missing action for live agent 'uav_0'"),
        ({"uav_0": 0, "uav_7": 1, "uav_1": 0}, "unknown agent 'uav_7'"),
        ({"uav_0": 12, "uav_1": 0}, r"uav_0 out of range \[0, 12\): 12"),
        ({"uav_0": -1, "uav_1": 0}, "out of range"),
        ({"uav_0": 1.0, "uav_1": 0}, "uav_0 must be an integer"),
        ({"uav_0": "1", "uav_1": 0}, "must be an integer"),
        ({"uav_0": True, "uav_1": 0}, "must be an integer"),
        ({"uav_0": np.array([1]), "uav_1": 0}, "must be an integer"),
    ],
)
def test_bad_actions_raise(actions, match):
    env = _env("smart", n_uavs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_numpy_integer_actions_are_accepted():
    env, plain = _env("smart", n_uavs=2), _env("smart", n_uavs=2)
    env.reset(seed=0)
    plain.reset(seed=0)
    got = env.step({"uav_0": np.int64(3), "uav_1": np.array(7)})
    want = plain.step({"uav_0": 3, "uav_1": 7})
    assert got[1:] == want[1:]  # rewards, terminations, truncations, infos
    for agent in want[0]:
        np.testing.assert_array_equal(got[0][agent], want[0][agent])
    assert got[4]["uav_1"]["switched"] and not got[4]["uav_0"]["switched"]  # 7 = move 1 + switch


def test_action_for_a_finished_agent_is_ignored():
    env, plain = _env("sub6", n_uavs=2), _env("sub6", n_uavs=2)
    options = {"start": {"uav_0": (310.0, 320.0, 70.0)}}
    for e in (env, plain):
        e.reset(seed=0, options=options)
        e.step({"uav_0": 0, "uav_1": 0})
    assert env.agents == ["uav_1"]  # uav_0 arrived
    got = env.step({"uav_0": 3, "uav_1": 0})  # what a batch client sends
    want = plain.step({"uav_1": 0})
    assert sorted(got[0]) == ["uav_1"]
    assert got[1:] == want[1:]
    np.testing.assert_array_equal(got[0]["uav_1"], want[0]["uav_1"])
    with pytest.raises(ValueError, match="unknown agent 'uav_7'"):
        env.step({"uav_1": 0, "uav_7": 0})


def test_action_mask_marks_the_blocked_moves():
    env = _env("smart", n_uavs=2, action_mask=True)
    assert env.max_cycles == env.scenario.episode.max_moves
    obs, _ = env.reset(seed=0, options={"start": {"uav_0": (0.0, 0.0, 60.0)}})
    space = env.observation_space("uav_0")
    for agent, o in obs.items():
        assert space.contains(o), agent
    mask = obs["uav_0"]["action_mask"]
    assert mask.dtype == np.int8 and mask.shape == (12,)
    # at the corner (0, 0) on the lowest height: -x (1), -y (3) and down (5) are blocked
    want = np.array([1, 0, 1, 0, 1, 0] * 2, dtype=np.int8)
    np.testing.assert_array_equal(mask, want)
    # every masked action is one that would leave the UAV in place
    _, _, _, _, infos = env.step({"uav_0": 1, "uav_1": 0})
    assert infos["uav_0"]["blocked_move"]
    with pytest.raises(ValueError, match="action_mask must be True or False"):
        _env("smart", action_mask="yes")


@pytest.mark.parametrize(
    "options,match",
    [
        ({"start": {"uav_9": (0.0, 0.0, 60.0)}}, "unknown agent 'uav_9'"),
        ({"start": {"uav_0": (5.0, 0.0, 60.0)}}, r"uav_0: \(5.0, 0.0, 60.0\) is not a lattice"),
        ({"start": {"uav_0": (0.0, 0.0, 200.0)}}, "not a lattice point"),
        ({"start": {"uav_0": "home"}}, "expected \\(x, y, h\\)"),
        ({"destination": {"uav_1": (0.0, 0.0)}}, "expected \\(x, y, h\\)"),
        ({"band": {"uav_0": "lte"}}, "must be one of"),
        ({"start": {"uav_0": TINY_DEST}}, "uav_0: start equals destination"),
        ({"start": [(0.0, 0.0, 60.0)]}, "must map agent"),
        ("start", "options must be a dict"),
    ],
)
def test_bad_reset_options_raise(options, match):
    env = _env("smart", n_uavs=2)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_single_band_policy_rejects_the_other_band():
    with pytest.raises(ValueError, match="never leaves its band"):
        _env("sub6").reset(seed=0, options={"band": {"uav_0": "mmwave"}})


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"n_uavs": 0}, "n_uavs must be an integer >= 1"),
        ({"band_policy": "clever"}, "band_policy must be one of"),
        ({"render_mode": "ascii"}, "render_mode must be one of"),
        ({"obs_features": ("position", "colour")}, "unknown observation feature 'colour'"),
        ({"threshold": "T7"}, "scenario.threshold must be one of"),
        ({"channel": {"fadin": False}}, r"unknown field scenario\.channel\.fadin"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        multiuav.parallel_env("tiny", **kwargs)


def test_bad_seed_and_unknown_agent_space():
    env = _env()
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        env.reset(seed=-3)
    with pytest.raises(ValueError, match="unknown agent 'pilot'"):
        env.observation_space("pilot")


def test_unknown_reset_option_key_warns():
    with pytest.warns(UserWarning, match=r"unknown reset option\(s\) \['colour'\]"):
        _env().reset(seed=0, options={"colour": "red"})


def test_observation_features_layout():
    env = _env("smart", n_uavs=3, obs_features=("position", "band", "destination", "rate",
                                                "time", "neighbours"), n_neighbours=2)
    space = env.observation_space("uav_0")
    assert space.shape == (3 + 1 + 3 + 1 + 1 + 10,)
    obs, infos = env.reset(seed=0)
    o = obs["uav_0"]
    assert o[8] == 1.0  # time left at reset
    pos = np.array(infos["uav_0"]["position_m"])
    other = np.array(infos["uav_1"]["position_m"]), np.array(infos["uav_2"]["position_m"])
    nearest = min(other, key=lambda p: np.linalg.norm((p - pos) / [400, 400, 20]))
    np.testing.assert_allclose(o[9:12], (nearest - pos) / [400, 400, 20], atol=1e-6)
    assert o[13] == 1.0 and o[18] == 1.0  # both neighbours present
    for a in env.agents:
        assert space.contains(obs[a])


def test_pending_feature_is_blinds_pending_switch():
    env = _env("blind", obs_features=("position", "band", "pending"))
    space = env.observation_space("uav_0")
    assert space.shape == (5,)
    obs, _ = env.reset(seed=3)
    assert obs["uav_0"][4] == 0.0  # nothing pending at the start
    seen = set()
    for _ in range(60):
        obs, _, _, _, infos = env.step({"uav_0": 0 if _ % 20 < 10 else 1})
        if not env.agents:
            break
        info = infos["uav_0"]
        # pending = this step failed; the band in the observation is the one flown
        assert obs["uav_0"][4] == float(info["failure"]) == float(env.state.pending_switch[0])
        assert obs["uav_0"][3] == info["band"]
        assert space.contains(obs["uav_0"])
        seen.add(bool(info["failure"]))
    assert seen == {True, False}
    smart = _env("smart", obs_features=("position", "band", "pending"))
    obs, _ = smart.reset(seed=0)
    obs, *_ = smart.step({"uav_0": 0})
    assert obs["uav_0"][4] == 0.0  # no rule but blind has a pending switch


def test_progress_shaping_sums_to_the_start_distance_on_arrival():
    # Potential-based: Σ F4 = d(start) − d(end) = d(start) for an arriving episode.
    env = _env("sub6", reward={"progress": 1.0})
    start = (200.0, 250.0, 60.0)
    env.reset(seed=0, options={"start": {"uav_0": start}})
    dest = TINY_DEST
    total, path = 0.0, [0, 1] + [0] * 12 + [2] * 7 + [4]  # one detour, then straight
    for move in path:
        _, _, term, _, infos = env.step({"uav_0": move})
        total += infos["uav_0"]["reward_progress"]
    assert term["uav_0"]
    steps = sum(abs(a - b) for a, b in zip(start, dest, strict=True)) / 10
    assert total == steps == 20


def test_default_reward_has_no_shaping():
    env = _env("sub6")
    env.reset(seed=0)
    _, rew, _, _, infos = env.step({"uav_0": 0})
    t = infos["uav_0"]
    assert rew["uav_0"] == pytest.approx(0.1 * t["reward_time"] + 0.8 * t["reward_rate"]
                                         + 0.1 * t["reward_switch"])


def test_offset_feature_is_the_normalised_destination_offset():
    env = _env("smart", n_uavs=2, obs_features=("position", "offset"))
    space = env.observation_space("uav_0")
    assert space.shape == (6,) and space.low[3:].tolist() == [-1.0] * 3
    obs, infos = env.reset(seed=2)
    for a in env.agents:
        pos, dest = np.array(infos[a]["position_m"]), np.array(infos[a]["destination_m"])
        np.testing.assert_allclose(obs[a][3:], (dest - pos) / [400, 400, 20], atol=1e-6)
        assert space.contains(obs[a])


def test_every_info_value_is_numeric():
    # The v1 contract: array-based clients (TorchRL, BenchMARL) build a tensor spec of every
    # info value, so there are no strings, dicts or nested tuples; the keys are INFO_KEYS.
    env = _env("optimal", n_uavs=3)
    _obs, infos = env.reset(seed=7)
    seen = [infos]
    rng = np.random.default_rng(0)
    while env.agents:
        *_, infos = env.step({a: int(rng.integers(6)) for a in env.agents})
        seen.append(infos)
    assert tuple(f"reward_{t}" for t in REWARD_TERMS) == REWARD_INFO_KEYS
    assert RATE_INFO_KEYS == ("rate_bps_sub6", "rate_bps_mmwave")
    for infos in seen:
        for info in infos.values():
            assert tuple(info) == INFO_KEYS
            for key, value in info.items():
                arr = np.asarray(value)
                assert arr.dtype.kind in "biuf", (key, value)
                assert arr.shape in ((), (3,)), (key, value)
            assert 0 <= info["band"] < len(BAND_NAMES)
            assert 0 <= info["serving_du"] < 2 and 0 <= info["serving_sector"] < 3
