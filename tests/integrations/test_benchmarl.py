"""BenchMARL on the batched env (multiuav.integrations.benchmarl): IPPO, MAPPO, IQL and QMIX
each run two training iterations on ``tiny`` (2 UAVs) with one shared policy."""

from __future__ import annotations

import pytest
import torch

from multiuav.integrations.benchmarl import (
    MultiUAVTask,
    experiment,
    experiment_config,
)
from multiuav.integrations.torchrl import MultiUAVTorchEnv


def _small(folder, **more):
    return dict(max_n_iters=2, evaluation=False, save_folder=str(folder),
                on_policy_collected_frames_per_batch=600, on_policy_n_envs_per_worker=10,
                on_policy_n_minibatch_iters=2, on_policy_minibatch_size=100,
                off_policy_collected_frames_per_batch=600, off_policy_n_envs_per_worker=10,
                off_policy_n_optimizer_steps=5, off_policy_train_batch_size=64, **more)


@pytest.mark.parametrize("algorithm", ["ippo", "mappo", "iql", "qmix"])
def test_two_iterations_train(algorithm, tmp_path):
    exp = experiment(algorithm, MultiUAVTask.TINY, seed=0, **_small(tmp_path))
    assert exp.config.share_policy_params  # one policy for every UAV
    before = [p.detach().clone() for p in exp.policy.parameters()]
    exp.run()
    assert exp.n_iters_performed == 2 and exp.total_frames == 1200
    after = list(exp.policy.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))


def test_tasks_and_their_envs():
    for member in MultiUAVTask:
        task = member.get_from_yaml()
        assert task.config["scenario"] in ("tiny", "paper", "paper-multi")
    env = MultiUAVTask.PAPER_MULTI.get_from_yaml().get_env_fun(4, False, 0, "cpu")()
    assert isinstance(env, MultiUAVTorchEnv) and env.batch_size == (4,) and env.n_agents == 4
    task = MultiUAVTask.TINY.get_from_yaml()
    assert task.max_steps(env) == env.max_cycles
    assert set(task.observation_spec(env)["uav"].keys()) == {"observation"}
    assert set(task.action_mask_spec(env)["uav"].keys()) == {"action_mask"}
    with pytest.raises(ValueError, match="discrete actions only"):
        task.get_env_fun(2, True, 0, "cpu")
    batch = env.rollout(300, break_when_any_done=False)  # every UAV finishes (K = 200)
    logged = task.log_info(batch)
    assert 0.0 <= logged["multiuav/failure_pct"] <= 100.0
    assert 0.0 <= logged["multiuav/arrival"] <= 1.0


def test_bad_input(tmp_path):
    with pytest.raises(ValueError, match="unknown ExperimentConfig field 'max_iters'"):
        experiment_config(max_iters=3)
    with pytest.raises(ValueError, match="algorithm must be one of"):
        experiment("ppo")
    bad = tmp_path / "bad.yaml"
    bad.write_text("- a list\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        MultiUAVTask.TINY.get_from_yaml(str(bad))
