"""The batched training backend equals the SuperSuit bridge transition by transition."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

import multiuav
from train.config import TrainConfig
from train.envs import make_train_vec_env
from train.model import build_model
from train.run import train
from train.vector import BatchedVecEnv, FlatSlotReplayBuffer

# Starts close to the destination: arrivals (so padding slots) and truncations.
SHORT = {"episode": {"max_moves": 25, "start_min_manhattan_m": 10.0,
                     "start_max_manhattan_m": 20.0}}


def _config(backend: str, **extra) -> TrainConfig:
    base = {"scenario": "tiny", "scenario_overrides": SHORT, "n_uavs": 2, "n_copies": 3,
            "total_timesteps": 1_200, "learning_starts": 300, "buffer_size": 800,
            "target_update_interval": 300, "exploration_initial_eps": 1.0,
            "exploration_final_eps": 0.2, "exploration_fraction": 0.5, "net_arch": [32, 32],
            "env_backend": backend}
    return TrainConfig(**{**base, **extra})


def _trained(config: TrainConfig):
    torch.manual_seed(0)
    venv = make_train_vec_env(config)
    model = build_model(config, venv)
    model.learn(config.total_timesteps)
    return model


@pytest.mark.parametrize("extra", [
    {},  # N = 2: padding slots, per-slot terminations; the ring wraps (buffer < steps)
    {"n_uavs": 1, "band_policy": "blind"},
    {"obs_features": ["position", "band", "rate", "time", "neighbours"]},  # padding obs
])
def test_batched_training_equals_supersuit_training(extra):
    ref, fast = _trained(_config("supersuit", **extra)), _trained(_config("batched", **extra))
    assert isinstance(fast.env, BatchedVecEnv)
    assert isinstance(fast.replay_buffer, FlatSlotReplayBuffer)
    a, b = ref.replay_buffer, fast.replay_buffer
    assert a.full and b.full  # the ring wrapped
    assert (a.pos, a.full, a.n_padding_dropped) == (b.pos, b.full, b.n_padding_dropped)
    assert a.n_padding_dropped > 0 or extra.get("n_uavs") == 1
    for name in ("observations", "next_observations", "actions", "rewards", "dones",
                 "timeouts", "discounts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.timeouts.any() and a.dones.any()  # both truncations and terminal steps stored
    assert [dict(e) for e in ref.ep_info_buffer] == [dict(e) for e in fast.ep_info_buffer]
    for p, q in zip(ref.policy.parameters(), fast.policy.parameters(), strict=True):
        assert torch.equal(p, q)


def test_reset_options_as_the_bridge():
    # SB3's set_options: both backends place the next reset's episodes the same way (here
    # uav_0 of row 0 one step from the destination: it arrives at once) and then draw
    from train.bridge import make_vec_env

    early = {"start": {"uav_0": (310.0, 320.0, 70.0)}}
    kwargs = {"n_uavs": 2, "band_policy": "blind", **SHORT}
    for options in (early, [early, {"band": {"uav_1": "mmwave"}}]):
        ref = make_vec_env(lambda: multiuav.parallel_env("tiny", **kwargs), n_copies=2, seed=3)
        fast = BatchedVecEnv(multiuav.vector_env("tiny", num_envs=2, **kwargs), seed=3)
        ref.set_options(options)
        fast.set_options(options)
        np.testing.assert_array_equal(ref.reset(), fast.reset())
        rng = np.random.default_rng(0)
        for t in range(40):
            actions = rng.integers(0, 6, size=4)
            actions[0] = 0 if t == 0 else actions[0]  # +x: uav_0 of row 0 arrives at step 1
            a, b = ref.step(actions), fast.step(actions)
            for x, y in zip(a[:3], b[:3], strict=True):
                np.testing.assert_array_equal(x, y)
            if t == 0:
                assert a[2][0] and b[3][0]["is_success"]
            for i in np.flatnonzero(a[2]):
                np.testing.assert_array_equal(a[3][i]["terminal_observation"],
                                              b[3][i]["terminal_observation"])
        # the options were for that reset only
        np.testing.assert_array_equal(ref.reset(), fast.reset())
    with pytest.raises(ValueError, match="one options dict per copy"):
        fast.set_options([early])


def test_batched_vec_env_contract():
    venv = BatchedVecEnv(multiuav.vector_env("tiny", num_envs=2, n_uavs=3, **SHORT), seed=0)
    checked = VecCheckNan(VecMonitor(venv), raise_exception=True)
    obs = checked.reset()
    assert obs.shape == (6, 4) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    finished = np.zeros(6, bool)
    n_done = n_padding = 0
    for _ in range(60):
        obs, rew, done, infos = checked.step(rng.integers(0, 12, size=6))
        assert all(venv.observation_space.contains(o) for o in obs)
        for i, info in enumerate(infos):
            if info.get("padding"):
                assert finished[i] and rew[i] == 0.0 and not done[i]
                n_padding += 1
            if done[i]:
                assert not finished[i]
                assert set(info) >= {"terminal_observation", "TimeLimit.truncated",
                                     "is_success", "episode", "rate_bps", "n_failures"}
                assert info["TimeLimit.truncated"] == (not info["arrived"])
                n_done += 1
        finished |= done
        ended = np.repeat(venv.last_infos["_final_obs"], 3)
        finished[ended] = False  # the row started its next episode
    assert n_done > 6 and n_padding > 0
    assert venv.get_attr("n_uavs", [0, 4]) == [3, 3]
    assert venv.env_method("close", indices=[1]) == [None]
    assert venv.env_is_wrapped(VecMonitor) == [False] * 6
    with pytest.raises(ValueError, match="expected 6 actions"):
        venv.step(np.zeros(5, dtype=np.int64))
    with pytest.raises(IndexError, match="out of range"):
        venv.get_attr("n_uavs", [6])


def test_env_backend_is_validated_and_runs(tmp_path):
    with pytest.raises(ValueError, match="env_backend must be supersuit or batched"):
        _config("ray")
    config = _config("batched", total_timesteps=1_200, eval_every=600, n_eval_episodes=2,
                     name="batched")
    run = train(config, runs_dir=tmp_path, progress=False)
    assert (run / "model.zip").exists() and (run / "eval.csv").exists()


@pytest.mark.parametrize("n_slots, buffer_size", [(7, 50), (40, 16)])  # 40 > 16: one add wraps
def test_flat_replay_buffer_stores_what_slot_replay_buffer_stores(n_slots, buffer_size):
    from gymnasium import spaces

    from train.bridge import SlotReplayBuffer

    obs_space, act_space = spaces.Box(0, 1, (3,), np.float32), spaces.Discrete(6)
    ref = SlotReplayBuffer(buffer_size, obs_space, act_space, n_envs=n_slots)
    fast = FlatSlotReplayBuffer(buffer_size, obs_space, act_space, n_envs=n_slots)
    rng = np.random.default_rng(0)
    for _ in range(9):
        obs = rng.random((n_slots, 3), dtype=np.float32)
        nxt = rng.random((n_slots, 3), dtype=np.float32)
        act = rng.integers(0, 6, (n_slots, 1))
        rew = rng.random(n_slots, dtype=np.float32)
        done = rng.random(n_slots) < 0.3
        infos = [{"padding": True} if rng.random() < 0.3 else
                 {"TimeLimit.truncated": bool(rng.random() < 0.5)} for _ in range(n_slots)]
        for buf in (ref, fast):
            buf.add(obs, nxt, act, rew, done, infos)
        assert (ref.pos, ref.full, ref.n_padding_dropped) == \
            (fast.pos, fast.full, fast.n_padding_dropped)
    for name in ("observations", "next_observations", "actions", "rewards", "dones",
                 "timeouts", "discounts"):
        np.testing.assert_array_equal(getattr(ref, name), getattr(fast, name), err_msg=name)
