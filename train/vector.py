"""The batched env as a Stable-Baselines3 ``VecEnv``: one row per UAV slot of every episode.

:class:`BatchedVecEnv` wraps :class:`multiuav.envs.vector.MultiUAVVectorEnv` (B episodes of
N UAVs stepped as one batch) with the contract of :class:`train.bridge.MultiAgentVecEnv`, the
SuperSuit bridge, which stays the reference path (``TrainConfig.env_backend = "supersuit"``):

* ``num_envs = B × N`` slots, slot ``i`` = UAV ``i % N`` of episode row ``i // N`` (the bridge's
  copy ``c`` is row ``c``); one shared Q-network acts for all of them.
* Per slot and step: ``done = terminated | truncated`` at the UAV's own step; a done slot's
  info holds the step's numeric infos (keys of the vector env), ``terminal_observation``,
  ``TimeLimit.truncated`` (``truncated and not terminated``), ``is_success`` (``arrived``) and
  ``episode = {"r", "l", "arrived", "failures", "switches"}``.
* A slot whose UAV has finished while others of its episode fly is *padding*: its observation
  is its final one, reward 0, done False, info ``{"padding": True}`` (the replay buffer drops
  it). The row starts its next episode in the step that ends its episode (the new
  observations are returned).
* Seeding as the bridge: :meth:`seed` ``(s)`` makes the next :meth:`reset` start row ``c``
  with :func:`train.bridge.copy_seed` ``(s, c)``; later episodes of a row follow the vector
  env's documented seeds, which are the ParallelEnv's unseeded resets — the very episodes a
  bridge copy plays. So for the same seeds both backends produce the same transitions
  (tested on ``tiny``: same replay contents, same network).
* Reset options as the bridge: :meth:`set_options` (one dict for every row, or one per row:
  multiuav's ``{"start": ..., "destination": ..., "band": ...}``) applies to the next
  :meth:`reset` only (the vector env's ``reset(options=...)``; auto-resets take none).

One difference: the info of a live, not-done slot is ``{}`` (the bridge copies the
ParallelEnv's per-agent info dict there); every slot's numeric infos of the last step are in
:attr:`BatchedVecEnv.last_infos` (the vector env's ``(B, N)`` arrays).

:class:`FlatSlotReplayBuffer` is :class:`train.bridge.SlotReplayBuffer` with one vectorised
write per ``add`` for one-step returns (the same contents, row order and ring position).
A config's training ``VecEnv`` of either backend: :func:`train.envs.make_train_vec_env`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from multiuav.envs.vector import MultiUAVVectorEnv
from train.bridge import MultiAgentVecEnv, SlotReplayBuffer, copy_seed

__all__ = ["BatchedVecEnv", "FlatSlotReplayBuffer"]

_NOT_INFO = ("final_obs", "_final_obs", "episode_seed", "active")


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` of every UAV slot of a :class:`MultiUAVVectorEnv` (module docstring)."""

    def __init__(self, vector: MultiUAVVectorEnv, seed: int | None = None) -> None:
        if not isinstance(vector, MultiUAVVectorEnv):
            raise ValueError(f"expected a MultiUAVVectorEnv, got {type(vector).__name__}")
        self.vector = vector
        self.n_copies, self.n_agents = vector.num_envs, vector.n_uavs
        super().__init__(self.n_copies * self.n_agents, vector.single_observation_space,
                         vector.single_action_space)
        self._copy_seeds: list[int] | None = None
        self._copy_options: list[dict | None] | None = None
        self._returns = np.zeros(self.num_envs, dtype=np.float64)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._final_obs = np.zeros((self.num_envs, *vector.single_observation_space.shape),
                                   dtype=np.float32)
        self._actions: np.ndarray | None = None
        self.last_infos: dict = {}
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ seeding, reset
    def seed(self, seed: int | None = None):
        """Seeds for the next :meth:`reset`; returns the seed of each slot (its row's)."""
        if seed is None:
            self._copy_seeds = None
            return [None] * self.num_envs
        self._copy_seeds = [copy_seed(seed, c) for c in range(self.n_copies)]
        return [s for s in self._copy_seeds for _ in range(self.n_agents)]

    # one dict for every row (episode copy) or one per row, for the next reset only
    set_options = MultiAgentVecEnv.set_options

    def reset(self) -> np.ndarray:
        options, self._copy_options = self._copy_options, None
        obs, infos = self.vector.reset(seed=self._copy_seeds, options=options)
        self._copy_seeds = None
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self.last_infos = infos
        self.reset_infos = [self._slot_info(infos, i) for i in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1)

    # ------------------------------------------------------------------ stepping
    step_async = MultiAgentVecEnv.step_async  # checks (num_envs,) and keeps the actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        actions, self._actions = self._actions, None
        b, n = self.n_copies, self.n_agents
        obs, rew, term, trunc, infos = self.vector.step(
            actions.reshape(b, n).astype(np.int64, copy=False))
        self.last_infos = infos
        s = self.num_envs
        obs = obs.reshape(s, -1)
        active = infos["active"].reshape(s)
        reward = rew.reshape(s).astype(np.float32)
        term, trunc = term.reshape(s), trunc.reshape(s)
        done = term | trunc
        row_ended = np.repeat(infos["_final_obs"], n)
        # The observation after this step of every slot that acted (the episode's, not the
        # next one's), kept as the padding observation of slots that have finished.
        last = np.where(row_ended[:, None], infos["final_obs"].reshape(s, -1), obs)
        self._final_obs[done] = last[done]
        padding = ~active
        keep = padding & ~row_ended
        if keep.any():
            obs[keep] = self._final_obs[keep]
        self._returns += np.where(active, reward, 0.0)
        self._lengths += active
        out: list[dict] = [{"padding": True} if p else {} for p in padding.tolist()]
        for i in np.flatnonzero(done).tolist():
            info = self._slot_info(infos, i)
            info["terminal_observation"] = last[i].copy()
            info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            arrived = bool(info["arrived"])
            info["is_success"] = arrived
            info["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i]),
                               "arrived": arrived, "failures": int(info["n_failures"]),
                               "switches": int(info["n_switches"])}
            self._returns[i], self._lengths[i] = 0.0, 0
            out[i] = info
        return obs, reward, done, out

    def _slot_info(self, infos: dict, i: int) -> dict:
        b, u = divmod(i, self.n_agents)
        return {key: value[b, u].tolist() if value.ndim > 2 else value[b, u].item()
                for key, value in infos.items() if key not in _NOT_INFO}

    # ------------------------------------------------------------------ attributes
    def _check_indices(self, indices: VecEnvIndices) -> list[int]:
        slots = list(self._get_indices(indices))
        for i in slots:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"slot index {i} out of range [0, {self.num_envs})")
        return slots

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per slot in ``indices`` (one env holds all)."""
        return [getattr(self.vector, attr_name) for _ in self._check_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._check_indices(indices)
        setattr(self.vector, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Calls the vector env's method once; its result is returned for every slot."""
        slots = self._check_indices(indices)
        result = getattr(self.vector, method_name)(*method_args, **method_kwargs)
        return [result for _ in slots]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [isinstance(self.vector, wrapper_class) for _ in self._check_indices(indices)]

    def close(self) -> None:
        self.vector.close()


class FlatSlotReplayBuffer(SlotReplayBuffer):
    """:class:`~train.bridge.SlotReplayBuffer` with a vectorised ``add`` for ``n_steps = 1``:
    the real (non-padding) rows of a call are written in one slice assignment each, in slot
    order, at the ring positions that one ``ReplayBuffer.add`` per row would use."""

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        if self.n_steps != 1:
            return super().add(obs, next_obs, action, reward, done, infos)
        n = len(infos)
        real = np.array([not info.get("padding", False) for info in infos], dtype=bool)
        k = int(real.sum())
        self.n_padding_dropped += n - k
        if k == 0:
            return None
        if k > self.buffer_size:  # only the last buffer_size rows would survive
            drop = np.flatnonzero(real)[: k - self.buffer_size]
            self.pos = (self.pos + len(drop)) % self.buffer_size
            self.full = True
            real[drop] = False
            k = self.buffer_size
        at = (self.pos + np.arange(k)) % self.buffer_size
        self.observations[at, 0] = np.asarray(obs)[real]
        self.next_observations[at, 0] = np.asarray(next_obs)[real]
        self.actions[at, 0] = np.asarray(action).reshape(n, self.action_dim)[real]
        self.rewards[at, 0] = np.asarray(reward).reshape(n)[real]
        self.dones[at, 0] = np.asarray(done).reshape(n)[real]
        self.discounts[at, 0] = self.gamma
        if self.handle_timeout_termination:
            self.timeouts[at, 0] = [infos[i].get("TimeLimit.truncated", False)
                                    for i in np.flatnonzero(real).tolist()]
        if self.pos + k >= self.buffer_size:
            self.full = True
        self.pos = (self.pos + k) % self.buffer_size
        return None

