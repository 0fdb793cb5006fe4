"""A real MARL client: TorchRL's PettingZooWrapper (the env backend of BenchMARL).

TorchRL builds a tensor spec of every info value, so the env's v1 contract (every info value
numeric) is what makes it work; with v0's strings and dicts the wrapper raised ``TypeError:
new(): invalid data type 'str'``. Installed by ``make`` (the ``torchrl`` extra).
"""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")
envs = pytest.importorskip("torchrl.envs",
                           reason="TorchRL is not installed (pip install -e '.[torchrl]')")

import multiuav  # noqa: E402
from multiuav.envs.parallel import INFO_KEYS  # noqa: E402


@pytest.mark.parametrize(("n_uavs", "policy"), [(1, "smart"), (4, "blind")])
def test_pettingzoo_wrapper_specs_and_rollout(n_uavs, policy):
    from torchrl.envs.utils import check_env_specs

    env = envs.PettingZooWrapper(
        multiuav.parallel_env("tiny", n_uavs=n_uavs, band_policy=policy),
        use_mask=True, categorical_actions=True, seed=0)
    check_env_specs(env, seed=0)
    group = next(iter(env.group_map))  # one group: every agent shares the spaces
    assert env.group_map[group] == [f"uav_{i}" for i in range(n_uavs)]
    info_keys = set(env.observation_spec[group, "info"].keys())
    assert info_keys == set(INFO_KEYS)

    torch.manual_seed(0)
    # 300 steps cross several episodes (tiny: K = 60 moves), so auto-reset is exercised.
    td = env.rollout(300, break_when_any_done=False)
    assert td.batch_size == torch.Size([300])
    done = td["next", "done"].squeeze(-1)
    assert int(done.sum()) >= 300 // 60
    info = td["next", group, "info"]
    assert info["position_m"].shape == (300, n_uavs, 3)
    band = info["band"]
    assert bool(((band == 0) | (band == 1)).all())
    rate = info["rate_bps"]
    assert bool((rate >= 0).all()) and float(rate.max()) > 0
