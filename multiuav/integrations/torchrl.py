"""A batched TorchRL env on :mod:`multiuav.vector_env`: B episodes of N UAVs in one
:class:`torchrl.envs.EnvBase`, one agent group, as VMAS does (needs the ``torchrl`` extra).

>>> from multiuav.integrations.torchrl import MultiUAVTorchEnv
>>> env = MultiUAVTorchEnv("tiny", num_envs=4, n_uavs=2, band_policy="blind", seed=0)
>>> td = env.rollout(5)
>>> tuple(td["uav", "observation"].shape), tuple(td["next", "uav", "reward"].shape)
((4, 5, 2, 3), (4, 5, 2, 1))

Layout (``batch_size = [B]``; the group is ``uav`` unless ``group=`` names another):

* ``(uav, observation)`` (B, N, D): the env's observation of each UAV;
* ``(uav, action_mask)`` (B, N, A) bool: the actions whose move is not blocked;
* ``(uav, mask)`` (B, N) bool: the UAV flies (acts at the next step);
* ``(uav, action)`` (B, N) int64: the action, categorical in ``[0, A)``;
* ``(uav, reward)`` (B, N, 1): the step's reward (0 once the UAV finished);
* ``(uav, done | terminated | truncated)`` (B, N, 1): per UAV, terminated = arrived,
  truncated = K moves flown; True from the step it finishes until its episode ends;
* ``(uav, info, <key>)`` (B, N): ``failure``, ``switched``, ``blocked_move``, ``band``,
  ``rate_bps``, ``sinr_db``, ``arrived``, ``n_failures`` of the step;
* ``done | terminated | truncated`` (B, 1): the episode, done when no UAV of the row flies,
  terminated when every UAV arrived, truncated when one ran out of moves.

This is the layout of TorchRL's ``PettingZooWrapper(use_mask=True, done_on_any=False,
categorical_actions=True)`` over :class:`~multiuav.envs.parallel.MultiUAVParallelEnv`, so a
BenchMARL or TorchRL pipeline written for one runs on the other; row b replays the ParallelEnv
episode of seed ``seed + b`` (and its later episodes) bit for bit.

Resets: a row whose episode ended is reset by TorchRL's ``_reset`` signal (collectors and
``rollout(break_when_any_done=False)`` send it); the vector env has already drawn that row's
next episode, so the reset returns it and no episode is skipped. A ``_reset`` for a row still
flying starts its next episode at once (:meth:`~multiuav.envs.vector.MultiUAVVectorEnv.
reset_rows`). Actions of UAVs that have finished are ignored. ``set_seed(s)`` (or ``seed=``)
reseeds every row: the next reset starts row b at episode seed s + b.
"""

from __future__ import annotations

from multiuav.extras import require_extra

require_extra("torchrl", "multiuav.integrations.torchrl")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tensordict import TensorDict, TensorDictBase  # noqa: E402
from torchrl.data import Bounded, Categorical, Composite, Unbounded  # noqa: E402
from torchrl.envs import EnvBase  # noqa: E402

from multiuav.envs.vector import MultiUAVVectorEnv  # noqa: E402

__all__ = ["INFO_KEYS", "MultiUAVTorchEnv"]

#: The per-step infos under ``(group, "info")`` and their dtypes.
INFO_KEYS: dict[str, torch.dtype] = {
    "failure": torch.bool, "switched": torch.bool, "blocked_move": torch.bool,
    "band": torch.int64, "rate_bps": torch.float32, "sinr_db": torch.float32,
    "arrived": torch.bool, "n_failures": torch.int64,
}


class MultiUAVTorchEnv(EnvBase):
    """B episodes of N UAVs as one batched TorchRL env (module docstring: the layout).

    Args: ``scenario``, ``num_envs`` B, ``n_uavs`` N, ``band_policy``, ``threshold``,
    ``obs_features``, ``n_neighbours``, ``cache_dir``, ``**overrides`` as for
    :func:`multiuav.vector_env`; ``group`` the agent group's name (``"uav"``); ``seed`` the
    first episode seed (row b: seed + b; None: fresh entropy); ``device`` (``"cpu"``).
    Attributes: ``group_map`` ``{group: ["uav_0", …]}``, ``max_cycles`` (K), ``n_agents``,
    ``vector_env`` (the :class:`~multiuav.envs.vector.MultiUAVVectorEnv` stepped).
    """

    batch_locked = True

    def __init__(self, scenario="paper", num_envs: int = 1, n_uavs: int = 1,
                 band_policy: str = "smart", threshold: str | None = None,
                 obs_features=None, n_neighbours: int = 2, cache_dir=None,
                 group: str = "uav", seed: int | None = None, device="cpu", **overrides):
        if not isinstance(group, str) or not group or group in ("done", "terminated",
                                                                  "truncated", "_reset"):
            raise ValueError(f"group must be a non-empty name other than the done keys, got "
                             f"{group!r}")
        venv = MultiUAVVectorEnv(scenario, num_envs, n_uavs, band_policy, threshold,
                                 obs_features, n_neighbours, cache_dir, **overrides)
        super().__init__(batch_size=torch.Size([venv.num_envs]), device=device)
        self.vector_env = venv
        self.group = group
        self.n_agents = venv.n_uavs
        self.group_map = {group: list(venv.possible_agents)}
        self.max_cycles = venv.max_cycles
        self._make_specs()
        self._seed = seed
        self._started = False
        shape = (venv.num_envs, venv.n_uavs)
        self._obs = np.zeros((*shape, venv.single_observation_space.shape[0]), np.float32)
        self._pending = np.zeros(venv.num_envs, dtype=bool)  # next episode already drawn
        self._next_obs = np.zeros_like(self._obs)
        self._term = np.zeros(shape, dtype=bool)
        self._trunc = np.zeros(shape, dtype=bool)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        venv, g = self.vector_env, self.group
        b, n = venv.num_envs, venv.n_uavs
        box = venv.single_observation_space
        n_act = venv.single_action_space.n
        agents = (b, n)

        def flag(*shape):
            return Categorical(2, shape=torch.Size(shape), dtype=torch.bool, device=self.device)

        low = torch.as_tensor(np.broadcast_to(box.low, (*agents, box.shape[0])).copy())
        high = torch.as_tensor(np.broadcast_to(box.high, (*agents, box.shape[0])).copy())
        info = Composite({k: (flag(*agents) if dt is torch.bool else
                              Unbounded(shape=agents, dtype=dt, device=self.device))
                          for k, dt in INFO_KEYS.items()}, shape=agents)
        self.observation_spec = Composite({g: Composite({
            "observation": Bounded(low, high, shape=(*agents, box.shape[0]),
                                   dtype=torch.float32, device=self.device),
            "action_mask": flag(*agents, n_act),
            "mask": flag(*agents),
            "info": info,
        }, shape=agents)}, shape=(b,))
        self.action_spec = Composite({g: Composite({
            "action": Categorical(n_act, shape=agents, dtype=torch.int64, device=self.device),
        }, shape=agents)}, shape=(b,))
        self.reward_spec = Composite({g: Composite({
            "reward": Unbounded(shape=(*agents, 1), dtype=torch.float32, device=self.device),
        }, shape=agents)}, shape=(b,))
        self.done_spec = Composite({
            "done": flag(b, 1), "terminated": flag(b, 1), "truncated": flag(b, 1),
            g: Composite({"done": flag(*agents, 1), "terminated": flag(*agents, 1),
                          "truncated": flag(*agents, 1)}, shape=agents),
        }, shape=(b,))

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None):
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                                 or seed < 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self._seed = seed
        self._started = False
        return None if seed is None else seed + self.vector_env.num_envs

    # ------------------------------------------------------------------ reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        venv = self.vector_env
        rows = None
        if tensordict is not None and self._started:
            reset = tensordict.get("_reset", None)
            if reset is not None:
                rows = np.flatnonzero(reset.reshape(venv.num_envs, -1).any(-1).cpu().numpy())
        if rows is None:  # a full reset: every row from the seeds
            obs, _ = venv.reset(seed=self._seed)
            self._seed = None  # later full resets continue the rows' generators
            self._started = True
            self._obs[:] = obs
            self._pending[:] = False
            self._term[:] = False
            self._trunc[:] = False
        else:
            drawn = rows[self._pending[rows]]
            self._obs[drawn] = self._next_obs[drawn]
            fresh = rows[~self._pending[rows]]
            if fresh.size:
                self._obs[fresh] = venv.reset_rows(fresh)
            self._pending[rows] = False
            self._term[rows] = False
            self._trunc[rows] = False
        return self._output(rewards=None, infos=None)

    # ------------------------------------------------------------------ step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        venv = self.vector_env
        if self._pending.any():
            rows = np.flatnonzero(self._pending).tolist()
            raise RuntimeError(f"rows {rows} finished their episodes and were not reset; call "
                               "reset() with their '_reset' entries (collectors and rollout() "
                               "do)")
        actions = tensordict.get((self.group, "action")).cpu().numpy().astype(np.int64)
        obs, rewards, term, trunc, infos = venv.step(actions)
        ended = infos["_final_obs"]
        self._term |= term
        self._trunc |= trunc
        if ended.any():
            self._next_obs[ended] = obs[ended]
            self._pending |= ended
            obs = np.where(ended[:, None, None], infos["final_obs"], obs)
        self._obs[:] = obs
        return self._output(rewards, infos)

    def _output(self, rewards, infos) -> TensorDict:
        venv, g = self.vector_env, self.group
        b, n = venv.num_envs, venv.n_uavs
        dev = self.device
        agent_done = self._term | self._trunc
        row_done = agent_done.all(axis=1)
        row_term = row_done & self._term.all(axis=1)
        flying = ~agent_done
        legal = venv.legal_actions()  # an ended row's: its next start (no UAV of it acts)
        group = {
            "observation": torch.as_tensor(self._obs.copy(), device=dev),
            "action_mask": torch.as_tensor(legal, device=dev),
            "mask": torch.as_tensor(flying, device=dev),
            "done": torch.as_tensor(agent_done[..., None], device=dev),
            "terminated": torch.as_tensor(self._term[..., None].copy(), device=dev),
            "truncated": torch.as_tensor(self._trunc[..., None].copy(), device=dev),
        }
        if infos is None:
            group["info"] = self.observation_spec[g, "info"].zero()
        else:
            group["info"] = {k: torch.as_tensor(np.asarray(infos[k]), dtype=dt, device=dev)
                             for k, dt in INFO_KEYS.items()}
        if rewards is not None:
            group["reward"] = torch.as_tensor(rewards[..., None], dtype=torch.float32,
                                              device=dev)
        return TensorDict({
            g: TensorDict(group, batch_size=(b, n), device=dev),
            "done": torch.as_tensor(row_done[:, None], device=dev),
            "terminated": torch.as_tensor(row_term[:, None], device=dev),
            "truncated": torch.as_tensor((row_done & ~row_term)[:, None], device=dev),
        }, batch_size=(b,), device=dev)
