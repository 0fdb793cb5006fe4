"""RLlib (``ray[rllib]``): the env creator, registered under ``"multiuav"`` (needs the
``rllib`` extra).

>>> from multiuav.integrations.rllib import register
>>> register()  # RLlib's register_env("multiuav", make_env)
'multiuav'

Then, for PPO with one policy shared by every UAV (``examples/rllib_ppo.py``)::

    config = (PPOConfig()
              .environment("multiuav", env_config={"scenario": "paper-multi", "n_uavs": 4})
              .multi_agent(policies={"shared"},
                           policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared"))

``env_config`` holds the arguments of :func:`multiuav.parallel_env` (``scenario``,
``n_uavs``, ``band_policy``, ``threshold``, ``obs_features``, …, scenario overrides) and
``action_mask`` (default False). With ``action_mask=True`` every observation is RLlib's dict
``{"observations": <the Box row>, "action_mask": float32 (n_actions,)}``, the form of RLlib's
``ActionMaskingTorchRLModule`` (1 where the move stays in the area and the height band).

:class:`MultiUAVRLlibEnv` is RLlib's ``ParallelPettingZooEnv`` with the episode end of UAVs
that finish at different steps: ``"__all__"`` is set when no UAV is left (RLlib's own test,
every live agent terminated or every one truncated, misses a step where one UAV arrives and
another runs out of moves, and the next step then finds no agent), terminated when every UAV
arrived and truncated otherwise.
"""

from __future__ import annotations

from multiuav.extras import require_extra

require_extra("rllib", "multiuav.integrations.rllib")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # noqa: E402
from ray.tune.registry import register_env  # noqa: E402

from multiuav.envs.parallel import MultiUAVParallelEnv  # noqa: E402

__all__ = ["ENV_NAME", "MultiUAVRLlibEnv", "make_env", "register"]

#: The name :func:`register` gives the env creator.
ENV_NAME = "multiuav"


class MultiUAVRLlibEnv(ParallelPettingZooEnv):
    """RLlib's ParallelPettingZooEnv over :class:`~multiuav.envs.parallel.MultiUAVParallelEnv`
    (module docstring: the episode end and the masked observations)."""

    def __init__(self, env: MultiUAVParallelEnv, rllib_mask: bool = False) -> None:
        self._rllib_mask = rllib_mask
        super().__init__(env)
        if rllib_mask:
            inner = env.obs_codec.space
            n = env.action_codec.n
            space = gymnasium.spaces.Dict({
                "observations": inner,
                "action_mask": gymnasium.spaces.Box(0.0, 1.0, (n,), dtype=np.float32)})
            self.observation_space = gymnasium.spaces.Dict(
                {aid: space for aid in env.possible_agents})

    def _obs(self, obs: dict) -> dict:
        if not self._rllib_mask:
            return obs
        return {a: {"observations": o["observation"],
                    "action_mask": o["action_mask"].astype(np.float32)} for a, o in obs.items()}

    def reset(self, *, seed=None, options=None):
        obs, infos = super().reset(seed=seed, options=options)
        return self._obs(obs), infos

    def step(self, action_dict):
        obs, rewards, terminated, truncated, infos = self.par_env.step(action_dict)
        ended = not self.par_env.agents
        arrived = ended and bool(self.par_env.state.arrived.all())
        terminated["__all__"] = arrived
        truncated["__all__"] = ended and not arrived
        return self._obs(obs), rewards, terminated, truncated, infos

    def render(self):
        return self.par_env.render()


def make_env(env_config: dict | None = None) -> MultiUAVRLlibEnv:
    """RLlib's env creator: :class:`MultiUAVRLlibEnv` of ``multiuav.parallel_env(
    **env_config)`` (``action_mask``: RLlib's masked dict observations)."""
    config = dict(env_config or {})
    mask = config.pop("action_mask", False)
    if not isinstance(mask, bool):
        raise ValueError(f"env_config['action_mask'] must be True or False, got {mask!r}")
    return MultiUAVRLlibEnv(MultiUAVParallelEnv(action_mask=mask, **config), rllib_mask=mask)


def register(name: str = ENV_NAME) -> str:
    """``register_env(name, make_env)``; returns the name."""
    register_env(name, make_env)
    return name
