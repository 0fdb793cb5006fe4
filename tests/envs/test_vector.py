"""The batched vector env replays the ParallelEnv episode by episode (same seeds, same code)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import multiuav
from multiuav.envs.parallel import INFO_KEYS
from multiuav.envs.vector import next_episode_seed
from multiuav.sim.core import BAND_POLICIES

# Short episodes close to the destination: arrivals, truncations and auto-resets in few steps.
SHORT = {"episode": {"max_moves": 12, "start_min_manhattan_m": 10.0,
                     "start_max_manhattan_m": 20.0}}


def numeric_info(info: dict) -> dict:
    """A ParallelEnv per-agent info (already numeric, keys ``INFO_KEYS``) in the form the vector
    env's rows are compared in (positions as tuples)."""
    assert tuple(info) == INFO_KEYS
    out = dict(info)
    out["position_m"] = tuple(info["position_m"])
    out["destination_m"] = tuple(info["destination_m"])
    return out


def _row_info(infos: dict, b: int, u: int) -> dict:
    out = {}
    for key, value in infos.items():
        if key.startswith("_") or key in ("final_obs", "episode_seed", "active"):
            continue
        v = value[b, u]
        out[key] = tuple(v.tolist()) if np.ndim(v) else v.item()
    return out


def _assert_info_equal(vec_info: dict, par_info: dict, where: str) -> None:
    want = numeric_info(par_info)
    assert set(vec_info) == set(want), where
    for key, value in want.items():
        assert vec_info[key] == value, f"{where}: {key} {vec_info[key]!r} != {value!r}"


def _actions(venv, rng, n_act):
    """Random actions, half of them a move towards the destination (so UAVs arrive)."""
    state = venv.state
    delta = state.dest - state.pos  # (S, 3)
    axis = np.argmax(np.abs(delta) * rng.random(delta.shape), axis=1)
    towards = 2 * axis + (np.take_along_axis(delta, axis[:, None], 1)[:, 0] < 0)
    towards += 6 * (rng.random(len(axis)) < 0.2) * (n_act == 12)
    a = np.where(rng.random(len(axis)) < 0.5, towards, rng.integers(0, n_act, len(axis)))
    return a.reshape(venv.num_envs, venv.n_uavs)


def _replay(kwargs: dict, n_rows: int, n_steps: int, seed: int = 7, options=None):
    """Step the vector env and, row by row, a ParallelEnv with the same seeds (and reset
    options: one per row) and actions; assert equality of everything; return counts of
    (terminations, truncations, resets)."""
    venv = multiuav.vector_env(num_envs=n_rows, **kwargs)
    n, n_act = venv.n_uavs, venv.action_codec.n
    rng = np.random.default_rng(seed)
    vec_obs, vec_infos = venv.reset(seed=seed, options=options)
    assert vec_obs.shape == (n_rows, n, venv.obs_codec.size) and vec_obs.dtype == np.float32
    steps, actions = [], []
    for _ in range(n_steps):
        a = _actions(venv, rng, n_act)
        actions.append(a)
        steps.append(venv.step(a))
    actions = np.array(actions)
    counts = np.zeros(3, dtype=int)
    for b in range(n_rows):
        penv = multiuav.parallel_env(**kwargs)
        agents = penv.possible_agents
        obs, infos = penv.reset(seed=seed + b, options=None if options is None else options[b])
        rng_seeds = np.random.default_rng(seed + b)  # the documented seeds of later episodes
        for u, a in enumerate(agents):
            np.testing.assert_array_equal(vec_obs[b, u], obs[a])
            _assert_info_equal(_row_info(vec_infos, b, u), infos[a], f"reset row {b} {a}")
        episode_seed = seed + b
        for k, (v_obs, v_rew, v_term, v_trunc, v_inf) in enumerate(steps):
            live = list(penv.agents)
            obs, rew, term, trunc, infos = penv.step(
                {a: int(actions[k, b, agents.index(a)]) for a in live})
            assert v_inf["episode_seed"][b] == episode_seed
            ended = not penv.agents
            assert v_inf["_final_obs"][b] == ended
            for u, a in enumerate(agents):
                where = f"row {b} step {k} {a}"
                assert v_inf["active"][b, u] == (a in live), where
                if a not in live:
                    assert v_rew[b, u] == 0.0 and not v_term[b, u] and not v_trunc[b, u], where
                    assert not v_inf["failure"][b, u] and v_inf["rate_bps"][b, u] == 0.0, where
                    continue
                final = v_inf["final_obs"][b, u] if ended else v_obs[b, u]
                np.testing.assert_array_equal(final, obs[a], err_msg=where)
                assert v_rew[b, u] == rew[a], where
                assert v_term[b, u] == term[a] and v_trunc[b, u] == trunc[a], where
                _assert_info_equal(_row_info(v_inf, b, u), infos[a], where)
                counts[0] += term[a]
                counts[1] += trunc[a]
            if ended:  # the row started its next episode within the step
                counts[2] += 1
                episode_seed = next_episode_seed(rng_seeds)
                obs, _ = penv.reset()
                for u, a in enumerate(agents):
                    np.testing.assert_array_equal(v_obs[b, u], obs[a])
    return counts


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
@pytest.mark.parametrize("policy", BAND_POLICIES)
@pytest.mark.parametrize("n_uavs", [1, 4])
def test_rows_replay_the_parallel_env(n_uavs, policy, coupling):
    kwargs = {"scenario": "tiny", "n_uavs": n_uavs, "band_policy": policy,
              "network": {"coupling": coupling}, **SHORT}
    counts = _replay(kwargs, n_rows=4, n_steps=30)
    assert counts[0] > 0 and counts[1] > 0 and counts[2] >= 3  # arrivals, timeouts, resets


@pytest.mark.parametrize("kwargs", [
    # the paper city, N = 1, and a multi-UAV city with per-UAV destinations
    {"scenario": "paper", "band_policy": "smart", "episode": {"max_moves": 15}},
    {"scenario": "paper-multi", "n_uavs": 3, "band_policy": "optimal",
     "episode": {"max_moves": 10}},
    # steered beams couple the UAVs of an episode through their beams
    {"scenario": "tiny", "n_uavs": 3, "band_policy": "smart", **SHORT,
     "bands": {"mmwave": {"beam": "steered"}}},
    {"scenario": "tiny", "n_uavs": 2, "band_policy": "blind", **SHORT,
     "bands": {"mmwave": {"beam": "steered"}}, "network": {"coupling": "full_buffer"}},
    # blind's whole state in the observation (the pending switch)
    {"scenario": "tiny", "n_uavs": 2, "band_policy": "blind", **SHORT,
     "obs_features": ("position", "band", "pending")},
    # ergodic rate (M draws per step), every optional observation feature
    {"scenario": "tiny", "n_uavs": 3, "band_policy": "smart", **SHORT,
     "channel": {"rate": "ergodic", "ergodic_draws": 3},
     "obs_features": ("position", "band", "destination", "offset", "rate", "time",
                      "neighbours")},
    # no fading
    {"scenario": "tiny", "n_uavs": 2, "band_policy": "optimal", **SHORT,
     "channel": {"fading": False}},
    # m differing by LoS (a second set of draws) and a non-integer m (NumPy's Gamma sampler)
    {"scenario": "tiny", "n_uavs": 2, "band_policy": "smart", **SHORT,
     "bands": {"sub6": {"nakagami_m_los": 1.5}, "mmwave": {"nakagami_m_nlos": 2.0}}},
])
def test_rows_replay_the_parallel_env_variants(kwargs):
    _replay(kwargs, n_rows=2, n_steps=16)


def test_reset_options_place_the_rows_like_the_parallel_env():
    # one row placed next to its destination (arrives at once), one with a band, one drawn;
    # the rows' later episodes are drawn from their seeds
    options = [{"start": {"uav_0": (310.0, 320.0, 70.0)}, "destination": {"uav_1": (
        0.0, 0.0, 60.0)}}, {"band": {"uav_1": "mmwave"}}, None]
    counts = _replay({"scenario": "tiny", "n_uavs": 2, "band_policy": "smart", **SHORT},
                     n_rows=3, n_steps=16, options=options)
    assert counts[2] >= 2
    venv = multiuav.vector_env("tiny", num_envs=3, n_uavs=2)
    _, infos = venv.reset(seed=1, options=options)
    assert infos["position_m"][0, 0].tolist() == [310.0, 320.0, 70.0]
    assert infos["destination_m"][0, 1].tolist() == [0.0, 0.0, 60.0]
    assert infos["band"][1].tolist() == [0, 1]
    # one dict for every row
    _, infos = venv.reset(seed=1, options={"band": {"uav_0": "mmwave"}})
    assert infos["band"][:, 0].tolist() == [1, 1, 1]


def test_a_batch_on_the_fixed_beam_kernel_replays_the_parallel_env():
    # 40 rows of 4: the batch evaluates its links with coupling.fixed_beam_activity, each
    # ParallelEnv (4 slots) with coupling.coupled_activity
    from multiuav.sim.coupling import FIXED_BEAM_KERNEL_MIN_SLOTS

    assert 4 < FIXED_BEAM_KERNEL_MIN_SLOTS <= 160
    _replay({"scenario": "tiny", "n_uavs": 4, "band_policy": "optimal", **SHORT},
            n_rows=40, n_steps=12)


@pytest.mark.parametrize("n_uavs", [1, 3])
def test_many_rows_reset_together_replay_the_parallel_env(n_uavs):
    # resets of >= 8 rows hash their seeds together (multiuav.seeding.named_pcg64_states)
    counts = _replay({"scenario": "tiny", "n_uavs": n_uavs, "band_policy": "blind", **SHORT},
                     n_rows=10, n_steps=14)
    assert counts[2] >= 8


def test_seeds_of_later_episodes_are_documented_and_reproducible():
    env = multiuav.vector_env("tiny", num_envs=2, **SHORT)
    env.reset(seed=3)
    assert env.episode_seeds.tolist() == [3, 4]
    rngs = [np.random.default_rng(3), np.random.default_rng(4)]
    want = [[3], [4]]
    for _ in range(40):
        _, _, _, _, infos = env.step(np.zeros((2, 1), dtype=np.int64))
        for b in np.flatnonzero(infos["_final_obs"]):
            want[b].append(next_episode_seed(rngs[b]))
        assert [w[-1] for w in want] == env.episode_seeds.tolist()
    assert min(len(w) for w in want) > 2
    again = multiuav.vector_env("tiny", num_envs=2, **SHORT)
    again.reset(seed=[3, 4])
    assert again.episode_seeds.tolist() == [3, 4]


@pytest.mark.parametrize("actions, match", [
    (np.zeros((2, 2), dtype=np.int64), r"shape \(num_envs, n_uavs\) = \(3, 2\)"),
    (np.zeros((3, 2)), "integer array"),
    (np.zeros((3, 2), dtype=bool), "integer array"),
    (np.full((3, 2), 12), r"row 0, uav_0 out of range \[0, 12\): 12"),
    (np.array([[0, 0], [0, -1], [0, 0]]), r"row 1, uav_1 out of range"),
])
def test_bad_actions_raise_value_errors_naming_them(actions, match):
    env = multiuav.vector_env("tiny", num_envs=3, n_uavs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_bad_arguments_raise_value_errors():
    with pytest.raises(ValueError, match="num_envs"):
        multiuav.vector_env("tiny", num_envs=0)
    env = multiuav.vector_env("tiny", num_envs=2)
    with pytest.raises(ValueError, match="one seed per row"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="non-negative"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="reset option 'start': unknown agent 'uav_7'"):
        env.reset(seed=0, options={"start": {"uav_7": (0.0, 0.0, 60.0)}})
    with pytest.raises(ValueError, match=r"one dict \(or None\) per row \(2\), got 3"):
        env.reset(seed=0, options=[None, None, None])
    with pytest.raises(ValueError, match="reset options must be a dict"):
        env.reset(seed=0, options="start")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 1), dtype=np.int64))


def test_gymnasium_vector_entry_point_matches_sync_vector_env():
    # Gymnasium's own SyncVectorEnv (same-step autoreset) over the single-UAV env is the
    # reference: the batched VectorEnv must return the same thing step by step.
    kwargs = {"scenario": "tiny", "band_policy": "smart", **SHORT}
    venv = gym.make_vec("multiuav/SingleUAV-v1", num_envs=3,
                        vectorization_mode="vector_entry_point", **kwargs)
    ref = gym.vector.SyncVectorEnv(
        [lambda: gym.make("multiuav/SingleUAV-v1", **kwargs) for _ in range(3)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    assert venv.single_observation_space == ref.single_observation_space
    assert venv.single_action_space == ref.single_action_space
    assert venv.observation_space == ref.observation_space
    assert venv.action_space == ref.action_space
    obs, _ = venv.reset(seed=5)
    ref_obs, _ = ref.reset(seed=[5, 6, 7])
    np.testing.assert_array_equal(obs, ref_obs)
    rng = np.random.default_rng(0)
    n_final = 0
    for _ in range(30):
        a = rng.integers(0, 12, size=3)
        out, want = venv.step(a), ref.step(a)
        for x, y in zip(out[:4], want[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        assert venv.observation_space.contains(out[0])
        if "_final_obs" in want[4]:
            mask = want[4]["_final_obs"]
            np.testing.assert_array_equal(out[4]["_final_obs"], mask)
            for i in np.flatnonzero(mask):
                np.testing.assert_array_equal(out[4]["final_obs"][i], want[4]["final_obs"][i])
                final = want[4]["final_info"]
                assert out[4]["final_info"]["rate_bps"][i] == final["rate_bps"][i]
                assert out[4]["final_info"]["n_failures"][i] == final["n_failures"][i]
                n_final += 1
        else:
            assert "_final_obs" not in out[4]
    assert n_final >= 3
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 1), dtype=np.int64))


def test_manual_example_runs():
    import doctest

    import multiuav.envs.vector as module

    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
