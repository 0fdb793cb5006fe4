"""RLlib's env creator (multiuav.integrations.rllib): the episode end of UAVs that finish at
different steps, the masked observations, and the registration. PPO with a shared policy runs
in examples/rllib_ppo.py (tests/test_examples.py)."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.integrations.rllib import ENV_NAME, MultiUAVRLlibEnv, make_env, register
from tests.integrations.scripted import act, shortest_path


def _fly(env: MultiUAVRLlibEnv, seed: int):
    """Shortest path until ``__all__``; returns the per-agent step of its done flag and the
    last step's flags."""
    policy = shortest_path(env.par_env)
    obs, _ = env.reset(seed=seed)
    finished_at, t = {}, 0
    while True:
        t += 1
        live = list(env.par_env.agents)
        actions = {a: int(act(policy, np.asarray(obs[a])[None])[0]) for a in live}
        obs, rewards, term, trunc, _ = env.step(actions)
        # the agents that acted get their (final) observation and flags, and nobody else
        assert set(obs) == set(rewards) == set(live)
        for agent in live:
            if term[agent] or trunc[agent]:
                assert agent not in finished_at
                finished_at[agent] = t
        if term["__all__"] or trunc["__all__"]:
            return finished_at, term, trunc
        assert env.par_env.agents  # the episode goes on while a UAV flies


def test_uavs_that_arrive_at_different_steps():
    env = make_env({"scenario": "paper-multi", "n_uavs": 3, "band_policy": "blind"})
    finished_at, term, trunc = _fly(env, seed=3)
    assert sorted(finished_at) == ["uav_0", "uav_1", "uav_2"]
    assert len(set(finished_at.values())) > 1  # they arrive apart
    assert term["__all__"] and not trunc["__all__"]  # every UAV arrived
    assert not env.par_env.agents
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


def test_arrival_and_truncation_at_the_same_step_end_the_episode():
    """RLlib's own wrapper reports neither ``__all__`` here (one terminated, one truncated), and
    its next step finds no agent."""
    env = make_env({"scenario": "tiny", "n_uavs": 2, "band_policy": "sub6",
                    "episode": {"max_moves": 3}})
    dest = env.par_env.scenario.episode.destination_m
    start = (dest[0] - 30.0, dest[1], dest[2])  # three moves away: arrives at step 3
    env.par_env.reset(seed=0, options={"start": {"uav_0": start,
                                                          "uav_1": (0.0, 0.0, 60.0)}})
    for t in range(3):
        _, _, term, trunc, _ = env.step({"uav_0": 0, "uav_1": 0})
        if t < 2:
            assert not (term["__all__"] or trunc["__all__"])
    assert term["uav_0"] and trunc["uav_1"]
    assert trunc["__all__"] and not term["__all__"]


def test_masked_observations_are_rllibs_form():
    env = make_env({"scenario": "tiny", "n_uavs": 2, "action_mask": True})
    obs, _ = env.reset(seed=0)
    for agent, o in obs.items():
        assert set(o) == {"observations", "action_mask"}
        assert env.observation_space[agent].contains(o)
        assert o["action_mask"].dtype == np.float32 and o["action_mask"].shape == (12,)
    with pytest.raises(ValueError, match="action_mask"):
        make_env({"action_mask": 1})


def test_register_and_render():
    assert register() == ENV_NAME
    env = make_env({"scenario": "tiny", "render_mode": "rgb_array"})
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.par_env.render("rgb_array")  # RLlib's own wrapper passes the mode
