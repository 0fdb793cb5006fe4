"""The batched TorchRL env (multiuav.integrations.torchrl) and TorchRL's PettingZooWrapper with
UAVs that finish at different steps."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import multiuav
from multiuav.integrations.torchrl import INFO_KEYS, MultiUAVTorchEnv
from tests.integrations.scripted import act, shortest_path


@pytest.mark.parametrize(("scenario", "n_uavs", "policy", "b"),
                         [("tiny", 1, "smart", 3), ("paper-multi", 3, "blind", 2)])
def test_specs_pass_check_env_specs(scenario, n_uavs, policy, b):
    env = MultiUAVTorchEnv(scenario, num_envs=b, n_uavs=n_uavs, band_policy=policy, seed=0)
    check_env_specs(env, seed=0)
    assert env.batch_size == torch.Size([b])
    assert env.group_map == {"uav": [f"uav_{i}" for i in range(n_uavs)]}
    assert env.max_cycles == env.vector_env.scenario.episode.max_moves
    assert set(env.observation_spec["uav", "info"].keys()) == set(INFO_KEYS)


def _scripted_rollout(env: MultiUAVTorchEnv, steps: int):
    policy = shortest_path(env.vector_env)

    def pick(td):
        obs = td["uav", "observation"].numpy()
        td["uav", "action"] = torch.as_tensor(act(policy, obs))
        return td

    return env.rollout(steps, pick, break_when_any_done=False)


def test_rows_replay_the_vector_env_and_no_transition_crosses_a_reset():
    """Shortest path on paper-multi, N = 3: the UAVs of a row arrive at different steps. Row b
    is the vector env's row b step for step; each UAV's done flag turns on at the step it
    finishes and stays on until its episode ends; the next observation of every step is the
    following step's observation, except at an episode's end, where the next episode's first
    observation follows."""
    b, n, steps = 2, 3, 400
    env = MultiUAVTorchEnv("paper-multi", num_envs=b, n_uavs=n, seed=5)
    td = _scripted_rollout(env, steps)
    venv = multiuav.vector_env("paper-multi", num_envs=b, n_uavs=n)
    obs, _ = venv.reset(seed=5)
    policy = shortest_path(venv)
    finished = np.zeros((b, n), dtype=bool)
    ends = 0
    arrivals_apart = False
    for t in range(steps):
        np.testing.assert_array_equal(td["uav", "observation"][:, t].numpy(), obs)
        np.testing.assert_array_equal(td["uav", "mask"][:, t].numpy(), ~finished)
        actions = act(policy, obs)
        nxt, rew, term, trunc, infos = venv.step(actions)
        ended = infos["_final_obs"]
        final = np.where(ended[:, None, None], infos["final_obs"], nxt)
        np.testing.assert_array_equal(td["next", "uav", "observation"][:, t].numpy(), final)
        np.testing.assert_array_equal(td["next", "uav", "reward"][:, t, :, 0].numpy(),
                                      rew.astype(np.float32))
        newly = term | trunc
        assert not (newly & finished).any()  # a UAV finishes once
        finished |= newly
        np.testing.assert_array_equal(td["next", "uav", "done"][:, t, :, 0].numpy(), finished)
        np.testing.assert_array_equal(td["next", "done"][:, t, 0].numpy(), ended)
        # an episode whose last step does not finish every UAV had them finish apart
        arrivals_apart |= bool((ended & ~newly.all(axis=1)).any())
        if t + 1 < steps:  # the next step starts where this one left off, or at a reset
            np.testing.assert_array_equal(td["uav", "observation"][:, t + 1].numpy(), nxt)
        finished[ended] = False
        ends += int(ended.sum())
        obs = nxt
    assert ends >= 2 and arrivals_apart


def test_a_reset_of_a_flying_row_starts_its_next_episode():
    env = MultiUAVTorchEnv("tiny", num_envs=3, n_uavs=2, seed=0)
    td = env.reset()
    first = td["uav", "observation"].clone()
    td = env.rand_step(td)
    td = env.reset(td.set("_reset", torch.tensor([[False], [True], [False]])))
    got = td["uav", "observation"]
    venv = multiuav.vector_env("tiny", num_envs=3, n_uavs=2)
    venv.reset(seed=0)
    want = venv.reset_rows([1])[0]
    np.testing.assert_array_equal(got[1].numpy(), want)
    assert not torch.equal(got[1], first[1])


def test_bad_arguments():
    with pytest.raises(ValueError, match="group must be"):
        MultiUAVTorchEnv("tiny", group="done")
    with pytest.raises(ValueError, match="seed must be"):
        MultiUAVTorchEnv("tiny").set_seed(-1)


def test_pettingzoo_wrapper_with_uavs_that_finish_at_different_steps():
    """TorchRL's PettingZooWrapper over the ParallelEnv (done_on_any=False): TorchRL sends an
    action for every agent, those of finished UAVs are ignored; each UAV's done flag is its own
    and no transition crosses a reset."""
    pz = multiuav.parallel_env("paper-multi", n_uavs=3, band_policy="blind")
    env = PettingZooWrapper(pz, use_mask=True, categorical_actions=True, seed=0,
                            done_on_any=False)
    policy = shortest_path(pz)

    def pick(td):
        td["uav", "action"] = torch.as_tensor(act(policy, td["uav", "observation"].numpy()))
        return td

    td = env.rollout(600, pick, break_when_any_done=False)
    done = td["next", "uav", "done"][..., 0]
    root = td["next", "done"][:, 0]
    term = td["next", "uav", "terminated"][..., 0]
    ends = torch.nonzero(root).flatten().tolist()
    assert len(ends) >= 3
    start = 0
    apart = 0
    for end in ends:
        first = [int(torch.nonzero(done[start:end + 1, u]).flatten()[0]) for u in range(3)]
        apart += len(set(first)) > 1
        for u, f in enumerate(first):  # on from the step it finishes to the episode's end
            assert bool(done[start + f:end + 1, u].all())
            assert bool(term[start + f, u])  # the shortest path arrives
        obs, nxt = td["uav", "observation"], td["next", "uav", "observation"]
        live = td["uav", "mask"]
        for t in range(start, end):  # within the episode, next is the following step
            keep = live[t + 1]
            assert torch.equal(nxt[t][keep], obs[t + 1][keep])
        start = end + 1
    assert apart >= 1


def test_pettingzoo_wrapper_reads_the_action_mask():
    """The dict observations of ``action_mask=True`` are PettingZoo's form: TorchRL moves the
    mask to ``(group, "action_mask")``. (TorchRL 0.11's wrapper reads every agent's mask at
    every step, so it raises once an agent has finished: with masks and UAVs that finish
    early, use MultiUAVTorchEnv.)"""
    pz = multiuav.parallel_env("tiny", n_uavs=2, action_mask=True)
    env = PettingZooWrapper(pz, use_mask=True, categorical_actions=True, seed=0,
                            done_on_any=False)
    check_env_specs(env, seed=0)
    td = env.rollout(10, break_when_any_done=False)
    mask = td["uav", "action_mask"]
    assert mask.dtype == torch.bool and mask.shape == (10, 2, 12)
    assert bool(mask.any(-1).all())
