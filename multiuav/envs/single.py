"""``multiuav/SingleUAV-v1``: the Gymnasium single-UAV view of the same simulator core."""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym

from multiuav.envs.parallel import MultiUAVParallelEnv

__all__ = ["SingleUAVEnv"]


class SingleUAVEnv(gym.Env):
    """``multiuav/SingleUAV-v1``: one UAV, the Gymnasium API.

    A thin view over :class:`~multiuav.envs.parallel.MultiUAVParallelEnv` with ``n_uavs=1``: the
    same episode for the same seed, the same spaces, reward and info keys (that class's
    docstring is the manual). ``step`` returns ``(obs, reward, terminated, truncated, info)``;
    ``reset(options=...)`` takes the parallel env's options for the one agent (``{"start": (x,
    y, h)}``, not ``{"start": {"uav_0": ...}}``). Version history: v1 = the parallel env's v1
    (the next release: numeric infos, the float32 fading stream), v0 (multiuav 0.1.0) had
    string/dict infos.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, scenario="paper", band_policy: str = "smart", threshold=None,
                 render_mode=None, **kwargs) -> None:
        self.parallel = MultiUAVParallelEnv(scenario, n_uavs=1, band_policy=band_policy,
                                            threshold=threshold, render_mode=render_mode,
                                            **kwargs)
        self.agent = self.parallel.possible_agents[0]
        self.observation_space = self.parallel.observation_space(self.agent)
        self.action_space = self.parallel.action_space(self.agent)
        self.render_mode = render_mode
        self.scenario = self.parallel.scenario

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options:
            options = {k: ({self.agent: v} if k in ("start", "destination", "band") else v)
                       for k, v in options.items()}
        obs, infos = self.parallel.reset(seed=seed, options=options)
        return obs[self.agent], infos[self.agent]

    def step(self, action):
        obs, rew, term, trunc, info = self.parallel.step({self.agent: action})
        a = self.agent
        return obs[a], rew[a], term[a], trunc[a], info[a]

    def render(self):
        return self.parallel.render()

    def close(self):
        self.parallel.close()
