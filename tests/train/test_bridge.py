"""The PettingZoo → SB3 bridge: slot padding, terminal observations, time limits, replay
buffer without padding, per-copy seeding, reproducible training.

Early arrivals are set up with SB3's own ``VecEnv.set_options``: :class:`MultiAgentVecEnv`
passes the options to the next ``reset`` of each copy, i.e. to multiuav's
``reset(options={"start": ...})``, so a UAV can start one lattice step (10 m) from the ``tiny``
destination (320, 320, 70) and arrive with move 0 (+x), while the other starts at the area's
edge and pushes against it (a blocked move leaves it in place), never arriving. Options apply
to the next explicit ``reset`` only; where every episode must start that way (inside
``learn``, across auto-resets) a small ``BaseParallelWrapper`` supplies them in ``reset``.
"""

from __future__ import annotations

import numpy as np
import pytest
import supersuit
import torch as th
from pettingzoo.utils import BaseParallelWrapper
from stable_baselines3.common.callbacks import BaseCallback

import multiuav
from train.bridge import (
    MultiAgentVecEnv,
    SlotPaddingWrapper,
    SlotReplayBuffer,
    copy_seed,
    make_vec_env,
)
from train.double_dqn import DoubleDQN

K = 60  # tiny: max_moves
# uav_0 arrives with move 0 (+x) at step 1; uav_1 pushes -x (move 1) against the x = 0 edge
EARLY = {"start": {"uav_0": (310.0, 320.0, 70.0), "uav_1": (0.0, 200.0, 60.0)}}
EARLY_ACTIONS = [0, 1]
# neither ever arrives: uav_0 pushes -x at x = 0, uav_1 pushes +x at x = 400
NEVER = {"start": {"uav_0": (0.0, 200.0, 60.0), "uav_1": (400.0, 100.0, 80.0)}}
NEVER_ACTIONS = [1, 0]


def tiny_env():
    return multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind")


def new_model(venv, seed=0, **kwargs):
    params = dict(replay_buffer_class=SlotReplayBuffer, seed=seed, learning_starts=10**9,
                  batch_size=32, buffer_size=10_000, policy_kwargs={"net_arch": [32]},
                  device="cpu")
    params.update(kwargs)
    return DoubleDQN("MlpPolicy", venv, **params)


class Recorder(BaseCallback):
    """Records actions, rewards and the padding / real row counts of every env step."""

    def __init__(self):
        super().__init__()
        self.actions, self.rewards = [], []
        self.real = self.padding = 0

    def _on_step(self) -> bool:
        self.actions.append(np.array(self.locals["actions"]))
        self.rewards.append(np.array(self.locals["rewards"]))
        n_pad = sum(bool(info.get("padding")) for info in self.locals["infos"])
        self.padding += n_pad
        self.real += len(self.locals["infos"]) - n_pad
        return True


def test_wrapper_keeps_slots_and_runs_in_markov_vector_env():
    env = SlotPaddingWrapper(tiny_env())
    env.reset(seed=1, options=EARLY)
    assert env.agents == env.possible_agents == ["uav_0", "uav_1"]
    obs, rew, term, trunc, info = env.step({"uav_0": 0, "uav_1": 1})
    assert term == {"uav_0": True, "uav_1": False} and not any(trunc.values())
    final = obs["uav_0"]
    np.testing.assert_array_equal(info["uav_0"]["terminal_observation"], final)
    assert info["uav_0"]["final_info"]["arrived"] is True
    assert env.agents == env.possible_agents  # the slot stays until the episode ends
    for t in range(2, K + 1):
        # an action for the finished agent is ignored
        obs, rew, term, trunc, info = env.step({"uav_0": 3, "uav_1": 1})
        np.testing.assert_array_equal(obs["uav_0"], final)
        assert info["uav_0"] == {"padding": True}
        if t < K:
            assert (rew["uav_0"], term["uav_0"], trunc["uav_0"]) == (0.0, False, False)
            assert env.agents == env.possible_agents
    # the last step: only the agents that acted are in rewards / terminations / truncations
    assert trunc == {"uav_1": True} and term == {"uav_1": False} and list(rew) == ["uav_1"]
    assert env.agents == []
    with pytest.raises(RuntimeError):
        env.step({"uav_1": 0})
    # MarkovVectorEnv runs it without black death (it asserts otherwise) and auto-resets
    venv = supersuit.pettingzoo_env_to_vec_env_v1(SlotPaddingWrapper(tiny_env()))
    venv.reset(seed=0)
    for _ in range(3 * K):
        venv.step(np.array([0, 2]))


def test_early_arrival_is_done_at_its_step_with_its_real_final_observation():
    venv = make_vec_env(tiny_env, n_copies=1, seed=3)  # seed 3: uav_1 fails (float32 fading)
    venv.set_options(EARLY)
    obs = venv.reset()
    raw = tiny_env()  # the same episode, by hand
    raw_obs, _ = raw.reset(seed=copy_seed(3, 0), options=EARLY)
    np.testing.assert_array_equal(obs, np.stack([raw_obs["uav_0"], raw_obs["uav_1"]]))

    obs, rew, done, infos = venv.step(np.array(EARLY_ACTIONS))
    r_obs, r_rew, r_term, _, r_info = raw.step({"uav_0": 0, "uav_1": 1})
    assert r_term["uav_0"]
    assert done.tolist() == [True, False]
    final = r_obs["uav_0"]
    np.testing.assert_array_equal(infos[0]["terminal_observation"], final)
    assert infos[0]["TimeLimit.truncated"] is False
    assert infos[0]["is_success"] is True
    assert infos[0]["episode"] == {
        "r": pytest.approx(r_rew["uav_0"]), "l": 1, "arrived": True,
        "failures": r_info["uav_0"]["n_failures"], "switches": r_info["uav_0"]["n_switches"],
    }
    assert rew[0] == pytest.approx(r_rew["uav_0"])
    ret_1 = rew[1]

    for t in range(2, K + 1):
        obs, rew, done, infos = venv.step(np.array(EARLY_ACTIONS))
        r_obs, r_rew, r_term, r_trunc, r_info = raw.step({"uav_1": 1})
        assert infos[0] == {"padding": True} and rew[0] == 0.0 and not done[0]
        assert "padding" not in infos[1]
        assert rew[1] == pytest.approx(r_rew["uav_1"])
        ret_1 += rew[1]
        if t < K:
            np.testing.assert_array_equal(obs[0], final)  # padding observation
            assert not done[1]
    # uav_1 truncates at K; its info is its real last-step info, not the next reset's
    assert r_trunc["uav_1"] and done[1] and infos[1]["TimeLimit.truncated"] is True
    np.testing.assert_array_equal(infos[1]["terminal_observation"], r_obs["uav_1"])
    assert infos[1]["position_m"] == r_info["uav_1"]["position_m"]
    assert infos[1]["episode"] == {
        "r": pytest.approx(ret_1, rel=1e-5), "l": K, "arrived": False,
        "failures": r_info["uav_1"]["n_failures"], "switches": r_info["uav_1"]["n_switches"],
    }
    assert infos[1]["episode"]["failures"] > 0  # (MarkovVectorEnv's merge would give 0)
    # the copy has started its next episode, unseeded, from its own generator
    r_next, r_next_infos = raw.reset()
    np.testing.assert_array_equal(obs, np.stack([r_next["uav_0"], r_next["uav_1"]]))
    assert venv.reset_infos[1]["position_m"] == r_next_infos["uav_1"]["position_m"]


def test_truncation_sets_timelimit_and_the_stored_transition_bootstraps():
    venv = make_vec_env(tiny_env, n_copies=1)
    model = new_model(venv)
    buf = model.replay_buffer
    venv.set_options(NEVER)
    model._last_obs = start = venv.reset()
    actions = np.array(NEVER_ACTIONS)
    for t in range(1, K + 1):
        new_obs, rew, done, infos = venv.step(actions)
        assert done.all() == (t == K) and done.any() == (t == K)
        # SB3's own storing path (terminal_observation substitution, then buffer.add)
        model._store_transition(buf, actions, new_obs, rew, done, infos)
    assert [info["TimeLimit.truncated"] for info in infos] == [True, True]
    # the stored next observation is the real final one (both stayed in place), not zeros
    # and not the next episode's start
    terminal = np.stack([info["terminal_observation"] for info in infos])
    np.testing.assert_array_equal(terminal, start)
    assert not np.array_equal(new_obs, start)
    assert buf.size() == 2 * K
    last = slice(2 * K - 2, 2 * K)
    np.testing.assert_array_equal(buf.next_observations[last, 0], terminal)
    np.testing.assert_array_equal(buf.dones[last, 0], [1.0, 1.0])
    np.testing.assert_array_equal(buf.timeouts[last, 0], [1.0, 1.0])
    assert buf.timeouts[: 2 * K - 2].sum() == 0 and buf.dones[: 2 * K - 2].sum() == 0
    # sampling: a timeout is not a terminal, so the target bootstraps
    samples = buf._get_samples(np.arange(2 * K))
    assert samples.dones.sum() == 0
    y = model.double_q_target(samples)
    with th.no_grad():
        nxt = samples.next_observations[-2:]
        q = model.q_net_target(nxt).gather(1, model.q_net(nxt).argmax(1, keepdim=True))
    th.testing.assert_close(y[-2:], samples.rewards[-2:] + model.gamma * q)
    assert samples.dones.shape == (2 * K, 1) and buf.sample(256).dones.sum() == 0


def test_padding_rows_never_enter_the_replay_buffer():
    venv = make_vec_env(tiny_env, n_copies=2)
    model = new_model(venv)
    buf = model.replay_buffer
    venv.set_options(EARLY)
    model._last_obs = venv.reset()
    actions = np.array(EARLY_ACTIONS * 2)
    real = padding = 0
    for _ in range(K):
        new_obs, rew, done, infos = venv.step(actions)
        n_pad = sum(bool(info.get("padding")) for info in infos)
        real, padding = real + len(infos) - n_pad, padding + n_pad
        model._store_transition(buf, actions, new_obs, rew, done, infos)
    # per copy: step 1 two real rows; steps 2..K one real row (uav_1) and one padding row
    assert (real, padding) == (2 * (2 + K - 1), 2 * (K - 1))
    assert buf.size() == real and buf.n_padding_dropped == padding
    n = buf.size()
    # rows 0..3 are step 1: the two arrivals (slots 0 and 2) are true terminals
    np.testing.assert_array_equal(buf.dones[:4, 0], [1, 0, 1, 0])
    np.testing.assert_array_equal(buf.timeouts[:4, 0], [0, 0, 0, 0])
    assert buf.dones[:n].sum() == 4 and buf.timeouts[:n].sum() == 2  # + two truncations
    # uav_1 never moved: every stored row after step 1 is its (fixed) observation
    assert np.all(buf.observations[4:n, 0] == buf.observations[1, 0])


class EarlyStarts(BaseParallelWrapper):
    """Every episode (auto-resets included) starts uav_0 one step from the destination."""

    def reset(self, seed=None, options=None):
        return self.env.reset(seed=seed, options=options or EARLY)


def test_padding_rows_never_enter_the_replay_buffer_during_learn():
    venv = make_vec_env(lambda: EarlyStarts(tiny_env()), n_copies=2)
    # learning from step 50 on, but acting at random (ε = 1) so that UAVs do arrive
    model = new_model(venv, learning_starts=200, exploration_final_eps=1.0)
    rec = Recorder()
    model.learn(1200, callback=rec)
    assert rec.padding > 0  # slots of UAVs that arrived early
    assert model.replay_buffer.size() == rec.real
    assert model.replay_buffer.n_padding_dropped == rec.padding
    assert model.replay_buffer.size() + rec.padding == model.num_timesteps


def test_copies_start_differently_and_equal_seeds_reproduce():
    venv = make_vec_env(tiny_env, n_copies=3, seed=5)
    first = venv.reset().reshape(3, 2, 3)
    states = venv.get_attr("state", indices=[0, 2, 4])
    assert [s.episode_seed for s in states] == [copy_seed(5, c) for c in range(3)]
    for a, b in [(0, 1), (0, 2), (1, 2)]:
        assert not np.array_equal(first[a], first[b])
        assert not np.array_equal(states[a].fading, states[b].fading)
    sinr = [[info["sinr_db"] for info in venv.reset_infos[2 * c:2 * c + 2]] for c in range(3)]
    assert len({tuple(s) for s in sinr}) == 3

    def rollout(seed, steps=2 * K + 10):
        v = make_vec_env(tiny_env, n_copies=3, seed=seed)
        rng = np.random.default_rng(0)
        obs, rewards = [v.reset()], []
        for _ in range(steps):
            o, r, _, _ = v.step(rng.integers(6, size=6))
            obs.append(o)
            rewards.append(r)
        return np.stack(obs), np.stack(rewards), v

    obs_a, rew_a, va = rollout(5)
    obs_b, rew_b, _ = rollout(5)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    np.testing.assert_array_equal(obs_a[0].reshape(3, 2, 3), first)
    obs_c, _, _ = rollout(6)
    assert not np.array_equal(obs_a[0], obs_c[0])
    # every episode has ended by step K: the second episodes (unseeded, each copy's own
    # generator) differ between copies too
    second = obs_a[K].reshape(3, 2, 3)
    for a, b in [(0, 1), (0, 2), (1, 2)]:
        assert not np.array_equal(second[a], second[b])
    # seed() then reset() replays the first episodes
    va.seed(5)
    np.testing.assert_array_equal(va.reset(), obs_a[0])


def test_double_dqn_seeded_training_is_reproducible():
    def run(seed):
        venv = make_vec_env(tiny_env, n_copies=2, seed=seed)
        model = new_model(venv, seed=seed, learning_starts=100, train_freq=4,
                          target_update_interval=100, exploration_fraction=0.5)
        rec = Recorder()
        model.learn(300 * venv.num_envs, callback=rec)  # 300 env steps
        return model, np.stack(rec.actions), np.stack(rec.rewards)

    m0, act0, rew0 = run(0)
    m0b, act0b, rew0b = run(0)
    _, act1, rew1 = run(1)
    assert act0.shape == rew0.shape == (300, 4)
    assert m0._n_updates > 50
    np.testing.assert_array_equal(act0, act0b)
    np.testing.assert_array_equal(rew0, rew0b)
    for p, q in zip(m0.q_net.parameters(), m0b.q_net.parameters(), strict=True):
        th.testing.assert_close(p, q, rtol=0, atol=0)
    assert not np.array_equal(act0, act1) and not np.array_equal(rew0, rew1)


def test_vec_env_interface():
    venv = MultiAgentVecEnv(tiny_env, n_copies=2, seed=0)
    assert venv.num_envs == 4 and venv.n_agents == 2
    assert venv.seed(3) == [copy_seed(3, 0)] * 2 + [copy_seed(3, 1)] * 2
    assert venv.get_attr("n_uavs") == [2, 2, 2, 2]
    venv.set_attr("tag", "copy 1", indices=[2, 3])
    assert venv.get_attr("tag", indices=[2, 3]) == ["copy 1", "copy 1"]
    assert not venv.has_attr("tag")  # copy 0 has none
    assert venv.env_method("observation_space", "uav_0", indices=[0, 3])[0].shape == (3,)
    assert venv.env_is_wrapped(SlotPaddingWrapper) == [True] * 4
    from stable_baselines3.common.monitor import Monitor
    assert venv.env_is_wrapped(Monitor) == [False] * 4
    with pytest.raises(ValueError):
        MultiAgentVecEnv(tiny_env, n_copies=0)
    shared = tiny_env()
    with pytest.raises(ValueError, match="same env"):
        MultiAgentVecEnv(lambda: shared, n_copies=2)
    venv.close()


def test_n_step_rows_are_accumulated_per_slot():
    from gymnasium import spaces as gspaces

    from train.bridge import SlotReplayBuffer

    box = gspaces.Box(-1e9, 1e9, shape=(1,), dtype=np.float32)
    buf = SlotReplayBuffer(100, box, gspaces.Discrete(6), device="cpu", n_envs=2, n_steps=3,
                           gamma=0.5)
    # slot 0: rewards 1, 2, 4, 8 then done (terminated); slot 1: rewards 10, 20, then truncated
    # at its 2nd step, then padding.
    plan = [
        ([1, 10], [False, False], [{}, {}]),
        ([2, 20], [False, True], [{}, {"TimeLimit.truncated": True}]),
        ([4, 0], [False, False], [{}, {"padding": True}]),
        ([8, 0], [True, False], [{}, {"padding": True}]),
    ]
    for t, (rewards, dones, infos) in enumerate(plan):
        obs = np.array([[t], [100 + t]], dtype=np.float32)
        buf.add(obs, obs + 1, np.array([t, t]), np.array(rewards, float), np.array(dones),
                infos)
    rows = {(float(buf.observations[i, 0, 0])): i for i in range(buf.size())}
    def row(o):
        i = rows[o]
        return (float(buf.rewards[i, 0]), float(buf.next_observations[i, 0, 0]),
                bool(buf.dones[i, 0]), bool(buf.timeouts[i, 0]), float(buf.discounts[i, 0]))
    assert buf.size() == 6 and buf.n_padding_dropped == 2
    assert row(0.0) == (1 + 0.5 * 2 + 0.25 * 4, 3.0, False, False, 0.125)  # full 3 steps
    assert row(1.0) == (2 + 0.5 * 4 + 0.25 * 8, 4.0, True, False, 0.125)
    assert row(2.0) == (4 + 0.5 * 8, 4.0, True, False, 0.25)  # cut by the episode end
    assert row(3.0) == (8.0, 4.0, True, False, 0.5)
    assert row(100.0) == (10 + 0.5 * 20, 102.0, True, True, 0.25)  # truncation: timeout
    assert row(101.0) == (20.0, 102.0, True, True, 0.5)
    samples = buf.sample(64)
    assert samples.discounts is not None
    # sampled dones are done × (1 − timeout): truncations bootstrap
    truncated = samples.observations[:, 0] >= 100
    assert float(samples.dones[truncated].sum()) == 0.0
