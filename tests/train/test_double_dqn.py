"""DoubleDQN: the Double DQN target, the faithful train() copy, per-slot ε-greedy, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import ReplayBufferSamples

import multiuav
from train.bridge import SlotReplayBuffer, make_vec_env
from train.double_dqn import DoubleDQN


def tiny_env():
    return multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind")


def new_model(seed=0, n_copies=1, **kwargs):
    venv = make_vec_env(tiny_env, n_copies=n_copies, seed=seed)
    params = dict(replay_buffer_class=SlotReplayBuffer, seed=seed, learning_starts=50,
                  batch_size=16, buffer_size=5_000, policy_kwargs={"net_arch": [16]},
                  device="cpu")
    params.update(kwargs)
    return DoubleDQN("MlpPolicy", venv, **params)


class FixedQ:
    """Stands in for a Q-network: returns fixed Q-values whatever the observations."""

    def __init__(self, values):
        self.values = th.tensor(values, dtype=th.float32)

    def __call__(self, observations):
        assert observations.shape[0] == self.values.shape[0]
        return self.values


def batch(rewards, dones, discounts=None):
    n = len(rewards)
    col = lambda x: th.tensor(x, dtype=th.float32).reshape(-1, 1)  # noqa: E731
    return ReplayBufferSamples(
        observations=th.zeros(n, 3), actions=th.zeros(n, 1, dtype=th.long),
        next_observations=th.zeros(n, 3), dones=col(dones), rewards=col(rewards),
        discounts=None if discounts is None else col(discounts),
    )


ONLINE = [[1, 5, 2], [3, 0, 1], [0, 0, 9], [2, 1, 0]]  # argmax: 1, 0, 2, 0
TARGET = [[4, 2, 7], [6, 1, 3], [8, 8, 8], [1, 9, 5]]  # argmax: 2, 0, -, 1


@pytest.fixture
def fixed_model(monkeypatch):
    """A model with γ = 0.9 whose networks are FixedQ(ONLINE) and FixedQ(TARGET)."""
    model = new_model()
    model.gamma = 0.9
    monkeypatch.setattr(model, "q_net", FixedQ(ONLINE))
    monkeypatch.setattr(model, "q_net_target", FixedQ(TARGET))
    return model


def test_double_q_target_hand_built_batch(fixed_model):
    model = fixed_model
    data = batch(rewards=[1.0, -2.0, 3.0, 0.5], dones=[0, 0, 1, 0])
    y = model.double_q_target(data)
    assert y.shape == (4, 1)
    # y = r + γ (1 − done) Q_target(s', argmax_a Q_online(s', a)), by hand
    expected = [1 + 0.9 * 2, -2 + 0.9 * 6, 3.0, 0.5 + 0.9 * 1]
    np.testing.assert_allclose(y.squeeze(1).numpy(), expected, rtol=1e-6)
    # vanilla DQN (SB3): r + γ (1 − done) max_a Q_target(s', a)
    max_target = th.tensor(TARGET, dtype=th.float32).max(dim=1, keepdim=True)[0]
    vanilla = data.rewards + (1 - data.dones) * 0.9 * max_target
    differs = (y != vanilla).squeeze(1).tolist()
    # rows 0 and 3: online and target argmax differ; row 1: they agree; row 2: terminal
    assert differs == [True, False, False, True]
    np.testing.assert_allclose(vanilla.squeeze(1).numpy(), [7.3, 3.4, 3.0, 8.6], rtol=1e-6)


def test_double_q_target_uses_nstep_discounts(monkeypatch):
    model = new_model()
    monkeypatch.setattr(model, "q_net", FixedQ(ONLINE))
    monkeypatch.setattr(model, "q_net_target", FixedQ(TARGET))
    data = batch(rewards=[0.0, 0.0, 0.0, 0.0], dones=[0, 0, 0, 1],
                 discounts=[0.5, 0.25, 1.0, 0.5])
    y = model.double_q_target(data).squeeze(1).numpy()
    np.testing.assert_allclose(y, [0.5 * 2, 0.25 * 6, 1.0 * 8, 0.0])


def test_advantage_learning_lowers_each_action_by_alpha_times_its_target_gap(fixed_model):
    from train.config import TrainConfig
    from train.envs import make_train_vec_env
    from train.model import build_model

    model = fixed_model
    data = batch(rewards=[1.0, -2.0, 3.0, 0.5], dones=[0, 0, 1, 0])
    data = data._replace(actions=th.tensor([[0], [1], [2], [0]]))
    plain = model.double_q_target(data).squeeze(1).numpy()
    model.advantage_learning = 0.5
    y = model.double_q_target(data).squeeze(1).numpy()
    # Q_target(s, ·) is TARGET (FixedQ ignores the observations): gaps 7−4, 6−1, 8−8, 9−1
    np.testing.assert_allclose(y, plain - 0.5 * np.array([3.0, 5.0, 0.0, 8.0]), rtol=1e-6)
    config = TrainConfig(scenario="tiny", advantage_learning=0.8, n_copies=1, net_arch=[8])
    assert build_model(config, make_train_vec_env(config)).advantage_learning == 0.8
    with pytest.raises(ValueError, match="advantage_learning must be in"):
        TrainConfig(advantage_learning=1.0)


def test_double_q_target_with_real_networks():
    model = new_model()
    with th.no_grad():  # make the target network differ from the online one
        for p in model.q_net_target.parameters():
            p.add_(th.randn_like(p))
    gen = th.Generator().manual_seed(0)
    nxt = th.rand(64, 3, generator=gen)
    data = ReplayBufferSamples(th.rand(64, 3, generator=gen), th.zeros(64, 1), nxt,
                               (th.rand(64, 1, generator=gen) < 0.3).float(),
                               th.randn(64, 1, generator=gen))
    with th.no_grad():
        a = model.q_net(nxt).argmax(1)
        q = model.q_net_target(nxt)[th.arange(64), a].reshape(-1, 1)
    expected = data.rewards + model.gamma * (1 - data.dones) * q
    th.testing.assert_close(model.double_q_target(data), expected)


def test_train_is_sb3_train_with_only_the_target_changed(monkeypatch):
    """With the vanilla target swapped in, DoubleDQN.train == SB3 DQN.train, step for step."""
    a, b = new_model(learning_starts=10**9), new_model(learning_starts=10**9)
    for m in (a, b):
        m.learn(400)  # fills the buffers identically; no gradient step yet
    assert a._n_updates == b._n_updates == 0

    def vanilla_target(replay_data):
        with th.no_grad():
            nxt = a.q_net_target(replay_data.next_observations).max(dim=1)[0].reshape(-1, 1)
            return replay_data.rewards + (1 - replay_data.dones) * a.gamma * nxt

    monkeypatch.setattr(a, "double_q_target", vanilla_target)
    np.random.seed(3)  # noqa: NPY002 (SB3's buffer samples from the global state)
    a.train(gradient_steps=5, batch_size=16)
    np.random.seed(3)  # noqa: NPY002
    DQN.train(b, gradient_steps=5, batch_size=16)
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters(), strict=True):
        th.testing.assert_close(pa, pb)
    assert a._n_updates == b._n_updates == 5

    # and the real DoubleDQN.train calls double_q_target once per gradient step
    calls = []
    real = DoubleDQN.double_q_target
    monkeypatch.setattr(a, "double_q_target", lambda d: calls.append(1) or real(a, d))
    a.train(gradient_steps=3, batch_size=16)
    assert len(calls) == 3


def test_exploration_is_per_slot():
    model = new_model()
    obs = np.random.default_rng(0).random((4000, 3), dtype=np.float32)
    greedy, _ = model.predict(obs, deterministic=True)
    n_actions = model.action_space.n
    model.exploration_rate = 0.5
    expected = 0.5 * (1 - 1 / n_actions)  # a random action can equal the greedy one
    for _ in range(5):
        action, _ = model.predict(obs, deterministic=False)
        frac = np.mean(action != greedy)
        assert abs(frac - expected) < 0.04, frac  # not 0 or 1: one coin per slot
        assert action.shape == greedy.shape and action.dtype == greedy.dtype
    model.exploration_rate = 0.0
    np.testing.assert_array_equal(model.predict(obs)[0], greedy)
    model.exploration_rate = 1.0
    assert abs(np.mean(model.predict(obs)[0] != greedy) - (1 - 1 / n_actions)) < 0.04
    single, _ = model.predict(obs[0])
    assert single.shape == () and 0 <= int(single) < n_actions


def test_exploration_reproducible_and_independent_of_global_numpy():
    obs = np.random.default_rng(1).random((256, 3), dtype=np.float32)
    runs = []
    for global_seed in (1, 2):
        model = new_model(seed=7)
        model.exploration_rate = 0.5
        np.random.seed(global_seed)  # noqa: NPY002 (must not matter)
        runs.append(np.stack([model.predict(obs)[0] for _ in range(3)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = new_model(seed=8)
    other.exploration_rate = 0.5
    assert not np.array_equal(runs[0][0], other.predict(obs)[0])


def test_save_load_predicts_the_same(tmp_path):
    model = new_model()
    model.learn(600)
    assert model._n_updates > 0
    path = tmp_path / "ddqn.zip"
    model.save(path)
    loaded = DoubleDQN.load(path, env=make_vec_env(tiny_env, seed=1), device="cpu")
    obs = np.random.default_rng(2).random((500, 3), dtype=np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])
    # the exploration stream is saved and continues where it was
    assert loaded.exploration_rate == model.exploration_rate
    model.exploration_rate = loaded.exploration_rate = 0.5
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.predict(obs)[0])
    # loading with another seed re-seeds it
    reseeded = DoubleDQN.load(path, env=make_vec_env(tiny_env), seed=11, device="cpu")
    assert (reseeded._explore_rng.bit_generator.state
            == np.random.default_rng(11).bit_generator.state)


def test_save_load_continue_learning(tmp_path):
    model = new_model()
    model.learn(400)
    path = tmp_path / "ddqn.zip"
    model.save(path)
    loaded = DoubleDQN.load(path, env=make_vec_env(tiny_env, seed=2), device="cpu")
    assert isinstance(loaded.replay_buffer, SlotReplayBuffer)
    steps, updates = loaded.num_timesteps, loaded._n_updates
    before = [p.detach().clone() for p in loaded.q_net.parameters()]
    loaded.learn(400, reset_num_timesteps=False)
    assert loaded.num_timesteps == steps + 400
    assert loaded._n_updates > updates
    assert loaded.replay_buffer.size() > 0
    assert any(not th.equal(p, q) for p, q in zip(before, loaded.q_net.parameters(),
                                                  strict=True))


def test_learn_updates_the_exploration_rate():
    model = new_model(exploration_final_eps=0.1, exploration_fraction=0.5)
    model.learn(400)
    assert model.exploration_rate == pytest.approx(0.1)


def test_learn_without_a_logger_leaves_nothing_in_the_temp_directory(tmp_path, monkeypatch,
                                                                     capsys):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    new_model().learn(200)
    assert list(tmp_path.glob("SB3-*")) == []  # (torch may keep its own folders there)
    assert capsys.readouterr().out == ""  # verbose 0: silent
    new_model(verbose=1).learn(200, log_interval=1)
    assert list(tmp_path.glob("SB3-*")) == []
    assert "total_timesteps" in capsys.readouterr().out  # verbose 1: SB3's table on stdout


def test_dueling_scaled_network_fit_q_values_save_and_load(tmp_path):
    import torch as th

    from train.bridge import make_vec_env
    from train.config import TrainConfig
    from train.double_dqn import DoubleDQN
    from train.envs import make_env_fn
    from train.model import build_model
    from train.networks import ScaledQNetwork

    config = TrainConfig.from_dict({"name": "x", "scenario": "tiny", "dueling": True,
                                    "q_offset": -5.0, "q_scale": 2.0, "net_arch": [16, 16],
                                    "learning_rate": 0.01})
    venv = make_vec_env(make_env_fn(config), n_copies=1, seed=0)
    model = build_model(config, venv)
    assert isinstance(model.q_net, ScaledQNetwork) and model.q_net.dueling
    obs = th.rand(8, venv.observation_space.shape[0])
    head = model.q_net.q_net(model.q_net.extract_features(obs, model.q_net.features_extractor))
    th.testing.assert_close(model.q_net(obs), -5.0 + 2.0 * head)
    target = th.full((8, 12), -3.0)
    target[:, 4] = -2.0
    with pytest.raises(ValueError, match="targets must have shape"):
        model.fit_q_values(obs, target[:, :6])
    losses = [model.fit_q_values(obs, target) for _ in range(200)]
    assert losses[-1] < 0.01 * losses[0]
    assert (model.q_net(obs).argmax(dim=1) == 4).all() and model._n_updates == 200
    model.save(tmp_path / "m.zip")
    loaded = DoubleDQN.load(tmp_path / "m.zip")
    th.testing.assert_close(loaded.q_net(obs), model.q_net(obs))
    assert float(loaded.q_net.q_scale) == 2.0
    with pytest.raises(ValueError, match="q_scale"):
        TrainConfig.from_dict({"name": "x", "q_scale": 0.0})
    with pytest.raises(ValueError, match="dueling must be true or false"):
        TrainConfig.from_dict({"name": "x", "dueling": 1})


def test_blocked_moves_are_never_greedy_with_the_mask():
    import torch as th

    from train.bridge import make_vec_env
    from train.config import TrainConfig
    from train.envs import make_env_fn
    from train.model import build_model

    config = TrainConfig.from_dict({"name": "x", "scenario": "tiny", "mask_blocked_moves": True,
                                    "net_arch": [16]})
    venv = make_vec_env(make_env_fn(config), n_copies=1, seed=0)
    model = build_model(config, venv)
    net = model.q_net
    assert net.position_index == 0
    obs = th.tensor([[1.0, 0.5, 0.0, 0.0], [0.5, 0.5, 0.5, 1.0]])  # at +x edge and bottom
    blocked = net.blocked_moves(obs)
    assert blocked[0].nonzero().flatten().tolist() == [0, 5, 6, 11]  # +x, −z (and switched)
    assert not blocked[1].any()
    with th.no_grad():  # make +x the best action everywhere: the mask must pick another
        head = net.q_net[-1]
        head.bias.zero_()
        head.bias[0] = 100.0
    actions, _ = model.predict(obs.numpy(), deterministic=True)
    assert actions[0] not in (0, 5, 6, 11) and actions[1] == 0
    from train.model import policy_kwargs

    with pytest.raises(ValueError, match="needs the position"):
        policy_kwargs(config.replace(obs_features=["band", "rate"]))


def test_fit_q_values_margin_term_is_the_gap_scaled_hinge():
    import torch as th

    from train.bridge import make_vec_env
    from train.config import TrainConfig
    from train.envs import make_env_fn
    from train.model import build_model

    config = TrainConfig.from_dict({"name": "x", "scenario": "tiny", "dueling": True,
                                    "q_offset": -5.0, "q_scale": 2.0, "net_arch": [16, 16]})
    venv = make_vec_env(make_env_fn(config), n_copies=1, seed=0)
    plain, ranked = build_model(config, venv), build_model(config, venv)
    obs = th.rand(8, venv.observation_space.shape[0])
    with th.no_grad():
        q = plain.q_net(obs).numpy()
        th.testing.assert_close(ranked.q_net(obs), plain.q_net(obs))
    target = q + np.random.default_rng(0).normal(0.0, 3.0, size=q.shape).astype(np.float32)
    best = target.argmax(axis=1)[:, None]
    gap = (np.take_along_axis(target, best, 1) - target) / 2.0  # in q_scale units
    q_gap = (q - np.take_along_axis(q, best, 1)) / 2.0
    hinge = np.maximum(q_gap + 0.3 * gap, 0.0) ** 2
    assert hinge.sum() > 0  # some rankings are violated
    base = plain.fit_q_values(obs, th.as_tensor(target))
    with_margin = ranked.fit_q_values(obs, th.as_tensor(target), margin_weight=4.0, margin=0.3)
    np.testing.assert_allclose(with_margin - base, 4.0 * hinge.mean(), rtol=1e-4)
    # satisfied rankings (Q equal to the targets) add nothing
    exact = plain.q_net(obs).detach()
    assert plain.fit_q_values(obs, exact, margin_weight=4.0) < 1e-10
