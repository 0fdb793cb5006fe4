"""The PettingZoo, Gymnasium and SB3 contracts, determinism and pickling."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import multiuav

POLICIES = ["smart", "blind", "optimal", "max_rate", "sub6", "mmwave"]


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("n_uavs", [1, 3])
def test_parallel_api(policy, n_uavs):
    with warnings.catch_warnings():
        # parallel_api_test passes options={"options": 1}, which we warn about (not an error).
        warnings.filterwarnings("ignore", message=r"unknown reset option")
        parallel_api_test(multiuav.parallel_env("tiny", n_uavs=n_uavs, band_policy=policy),
                          num_cycles=200)


@pytest.mark.parametrize("policy", ["smart", "blind"])
def test_aec_api(policy):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"unknown reset option")
        api_test(multiuav.env("tiny", n_uavs=2, band_policy=policy), num_cycles=200)


def test_parallel_seed():
    parallel_seed_test(lambda: multiuav.parallel_env("tiny", n_uavs=2))


@pytest.mark.parametrize("policy", ["smart", "blind"])
def test_parallel_api_with_action_mask(policy):
    """The dict observations of ``action_mask=True`` (PettingZoo's observation / action_mask
    form) pass the API test; ``tiny`` K = 60 lets UAVs finish within the 200 cycles."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"unknown reset option")
        parallel_api_test(multiuav.parallel_env("tiny", n_uavs=3, band_policy=policy,
                                                action_mask=True), num_cycles=200)


def test_paper_multi_api():
    env = multiuav.parallel_env("paper-multi", n_uavs=4,
                                obs_features=("position", "band", "destination", "rate",
                                              "time", "neighbours"))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"unknown reset option")
        parallel_api_test(env, num_cycles=50)


# Warnings of Gymnasium's checker that we accept (substring, reason). Empty today: the env
# passes without any. Add an entry only with the reason it is harmless.
GYM_WARNING_ALLOW_LIST: tuple[str, ...] = ()


def test_gymnasium_check_env_no_unexpected_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("multiuav/SingleUAV-v1", scenario="tiny").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    unexpected = [str(w.message) for w in caught
                  if not any(a in str(w.message) for a in GYM_WARNING_ALLOW_LIST)]
    assert unexpected == []


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(multiuav.envs.SingleUAVEnv("tiny", band_policy="blind"), warn=True)


def _rollout(env, seed, steps, action_seed):
    rng = np.random.default_rng(action_seed)
    trace = []
    obs, infos = env.reset(seed=seed)
    trace.append((obs, infos))
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            trace.append(("reset", obs, infos))
            continue
        n = env.action_space(env.agents[0]).n
        actions = {a: int(rng.integers(n)) for a in env.agents}
        trace.append(env.step(actions))
    return trace


def _assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b)
    else:
        assert a == b


@pytest.mark.parametrize("policy", ["smart", "optimal"])
def test_200_step_rollouts_are_identical_for_equal_seeds(policy):
    # The tiny preset's K = 60: 200 steps span several resets (the later ones unseeded).
    make = lambda: multiuav.parallel_env("tiny", n_uavs=3, band_policy=policy)  # noqa: E731
    first, second = _rollout(make(), 7, 200, 1), _rollout(make(), 7, 200, 1)
    assert sum(1 for x in first if x[0] == "reset") >= 2
    _assert_same(first, second)
    other = _rollout(make(), 8, 200, 1)
    with pytest.raises(AssertionError):
        _assert_same(first, other)


def test_pickle_mid_episode_continues_identically():
    env = multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(10):
        env.step({a: int(rng.integers(6)) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    actions = [{a: int(rng.integers(6)) for a in env.possible_agents} for _ in range(40)]
    for act in actions:
        if not env.agents:
            break
        act = {a: act[a] for a in env.agents}
        _assert_same(env.step(act), clone.step(act))
    assert len(pickle.dumps(env)) < 200_000  # the radio map travels as its key


def test_parallel_and_single_view_give_the_same_episode():
    par = multiuav.parallel_env("tiny", band_policy="smart")
    single = gym.make("multiuav/SingleUAV-v1", scenario="tiny", band_policy="smart")
    obs_p, info_p = par.reset(seed=11)
    obs_s, info_s = single.reset(seed=11)
    _assert_same(obs_p["uav_0"], obs_s)
    _assert_same(info_p["uav_0"], info_s)
    rng = np.random.default_rng(2)
    while par.agents:
        a = int(rng.integers(12))
        o, r, te, tr, i = par.step({"uav_0": a})
        o2, r2, te2, tr2, i2 = single.step(a)
        _assert_same((o["uav_0"], r["uav_0"], te["uav_0"], tr["uav_0"], i["uav_0"]),
                     (o2, r2, te2, tr2, i2))


def test_render_rgb_array():
    env = multiuav.parallel_env("tiny", n_uavs=2, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: 0 for a in env.agents})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # not a blank image
    env.close()


def test_render_without_mode_warns():
    env = multiuav.parallel_env("tiny")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert env.render() is None
