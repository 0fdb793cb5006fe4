"""PettingZoo ``ParallelEnv`` → Stable-Baselines3 ``VecEnv`` for parameter-shared DQN.

Each UAV of each env copy is one SB3 env *slot*: ``num_envs = n_copies × N``, and one shared
Q-network acts for all slots. The stock recipe (``supersuit.pettingzoo_env_to_vec_env_v1`` +
``black_death_v3`` + ``concat_vec_envs_v1`` + SB3 ``DQN``) gets five things wrong; here is
what this module does instead, and why.

1. *Vanilla DQN.* SB3's ``DQN`` bootstraps from ``max_a Q_target``, which over-estimates; use
   :class:`train.double_dqn.DoubleDQN` (also: per-slot ε-greedy, SB3 flips one coin for all
   slots).
2. *Hidden terminations.* ``MarkovVectorEnv`` asserts that every agent stays alive, so the
   recipe needs ``black_death_v3``, which reports an agent that finished as alive with zero
   observations until all agents are done (its own ``done`` never shows, and the episode ends
   one step late). :class:`SlotPaddingWrapper` instead reports each agent's real termination or
   truncation at its own step, with its real final observation, and afterwards gives the slot a
   flagged padding row (``info["padding"] = True``), so ``MarkovVectorEnv`` runs without
   black death.
3. *Lost terminal observations and time limits.* With the recipe SB3 receives all-zero
   terminal observations and never ``TimeLimit.truncated``, so the K-move limit is stored as a
   true terminal. :class:`MultiAgentVecEnv` puts the real final observation in
   ``infos[i]["terminal_observation"]`` and sets ``infos[i]["TimeLimit.truncated"] =
   truncated and not terminated``, so SB3's replay buffer (``handle_timeout_termination``)
   bootstraps through a timeout.
4. *Seeding.* ``DQN(..., seed=0)`` calls ``env.seed``, which ``ConcatVecEnv`` lacks
   (AttributeError), and ``concat_vec_envs_v1`` cloudpickles one env into every copy, so all
   copies share one random state and play the same episodes. :class:`MultiAgentVecEnv` builds
   each copy with its own factory call, implements ``seed``, and resets copy ``c`` with
   :func:`copy_seed` ``(seed, c)``.
5. *Padding in the replay buffer.* With black death about a third of the stored transitions
   were rows of agents that had already finished. :class:`SlotReplayBuffer` drops rows flagged
   ``padding``; its ``buffer_size`` and ``size()`` count real transitions.

>>> import multiuav
>>> from train.double_dqn import DoubleDQN
>>> venv = make_vec_env(lambda: multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind"),
...                     n_copies=2, seed=0)
>>> venv.num_envs
4
>>> model = DoubleDQN("MlpPolicy", venv, replay_buffer_class=SlotReplayBuffer, seed=0)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseParallelWrapper
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn
from supersuit import pettingzoo_env_to_vec_env_v1

from multiuav.seeding import TRAINING_SEED_END, TRAINING_SEED_MIN

__all__ = [
    "MultiAgentVecEnv",
    "SlotPaddingWrapper",
    "SlotReplayBuffer",
    "copy_seed",
    "make_vec_env",
]




def copy_seed(seed: int, copy_index: int) -> int:
    """The reset seed of env copy ``copy_index`` for base seed ``seed``.

    From the first 63 bits of the ``copy_index``-th child of ``numpy.random.SeedSequence(seed)``
    (``SeedSequence(seed, spawn_key=(copy_index,))``), mapped into [2**32, 2**63). Unlike
    ``seed + copy_index`` the streams of different base seeds do not overlap (seed 0, copy 1 is
    not seed 1, copy 0). To replay copy ``c`` with a bare env:
    ``env.reset(seed=copy_seed(seed, c))``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(copy_index, bool) or not isinstance(copy_index, int | np.integer) \
            or copy_index < 0:
        raise ValueError(f"copy_index must be a non-negative integer, got {copy_index!r}")
    seq = np.random.SeedSequence(int(seed), spawn_key=(int(copy_index),))
    value = int(seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    # Training episode seeds are >= 2**32, so evaluation seeds < 2**32 never collide with them.
    return TRAINING_SEED_MIN + value % (TRAINING_SEED_END - TRAINING_SEED_MIN)


class SlotPaddingWrapper(BaseParallelWrapper):
    """Keeps every possible agent as a slot until the whole episode ends.

    ``agents`` is ``possible_agents`` from ``reset`` until the step after which no agent is
    flying (then ``[]``). Actions for agents that have finished are ignored.

    An agent that terminates or truncates at step t reports it at step t with its real
    observation, reward and info; its info also holds ``terminal_observation`` (a copy of that
    observation) and ``final_info`` (a copy of the env's info for that step; see below).
    On every later step of the episode its slot is *padding*: observation = its final
    observation, reward 0, terminated False, truncated False, info ``{"padding": True}``.

    On the step that ends the episode (no agent flying afterwards), ``rewards`` /
    ``terminations`` / ``truncations`` hold only the agents that acted in that step; padding
    slots are left out (``MarkovVectorEnv`` reads them as 0 / False through ``dict.get``)
    because ``MarkovVectorEnv`` decides that the episode is over from
    ``all(terminated | truncated)`` over those dicts' values (markov_vector_wrapper.py:75): an
    explicit False for a padding slot would keep it from ever resetting. ``observations`` and
    ``infos`` always hold every slot.

    ``final_info`` exists because ``MarkovVectorEnv`` merges the *reset* infos of the next
    episode into the infos of the step that ends an episode (``{**inf, **reset_inf}``,
    markov_vector_wrapper.py:101), which overwrites ``arrived``, ``n_failures``,
    ``n_switches``, ``position_m``… of the agents that finish in that step.
    """

    def __init__(self, env: ParallelEnv):
        super().__init__(env)
        self.possible_agents = list(env.possible_agents)
        self.agents: list = []
        self.last_reset_infos: dict = {}
        self._final_obs: dict = {}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self._final_obs = {}
        self.agents = list(self.possible_agents)
        self.last_reset_infos = {agent: dict(info) for agent, info in infos.items()}
        return obs, infos

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        live = list(self.env.agents)
        obs, rewards, terms, truncs, infos = self.env.step(
            {agent: actions[agent] for agent in live if agent in actions}
        )
        flying = set(self.env.agents)
        over = not flying
        out_obs, out_rew, out_term, out_trunc, out_info = {}, {}, {}, {}, {}
        acted = set(live)
        for agent in self.possible_agents:
            if agent in acted:
                info = dict(infos.get(agent, {}))
                term, trunc = bool(terms.get(agent, False)), bool(truncs.get(agent, False))
                if term or trunc or agent not in flying:
                    self._final_obs[agent] = np.array(obs[agent], copy=True)
                    info["final_info"] = dict(infos.get(agent, {}))
                    info["terminal_observation"] = np.array(obs[agent], copy=True)
                out_obs[agent] = obs[agent]
                out_rew[agent] = rewards[agent]
                out_term[agent], out_trunc[agent] = term, trunc
                out_info[agent] = info
            else:
                out_obs[agent] = np.array(self._final_obs[agent], copy=True)
                out_info[agent] = {"padding": True}
                if not over:
                    out_rew[agent], out_term[agent], out_trunc[agent] = 0.0, False, False
        self.agents = [] if over else list(self.possible_agents)
        return out_obs, out_rew, out_term, out_trunc, out_info


class MultiAgentVecEnv(VecEnv):
    """``n_copies`` multi-agent envs as one SB3 ``VecEnv`` of ``n_copies × N`` slots.

    ``env_fn()`` must return a new ``ParallelEnv`` (``possible_agents`` of the same length and
    spaces every call); it is wrapped in :class:`SlotPaddingWrapper` (unless it already is one)
    and converted by ``supersuit.pettingzoo_env_to_vec_env_v1``. Slot ``i`` is agent
    ``possible_agents[i % N]`` of copy ``i // N``.

    Per step: ``dones = terminated | truncated`` per slot; for a done slot, ``infos[i]`` is the
    env's info of the agent's last step plus ``terminal_observation`` (the real final
    observation), ``TimeLimit.truncated`` (``truncated and not terminated``), ``is_success``
    (``arrived``) and ``episode = {"r": return, "l": moves, "arrived", "failures",
    "switches"}`` (SB3's ``ep_info_buffer`` reads ``r`` and ``l``); a padding slot (its agent
    has finished, the copy's episode has not) has ``infos[i] == {"padding": True}``, reward 0,
    done False. A copy starts a new episode right after the step that ends its episode (the
    new observations are returned; the reset infos go to ``reset_infos``).

    Seeding: :meth:`seed` ``(s)`` makes the next :meth:`reset` reset copy ``c`` with
    :func:`copy_seed` ``(s, c)``; later episodes of a copy continue unseeded from that copy's
    own generator. ``seed=None`` (or no ``seed`` call) resets without a seed (each env then
    draws fresh entropy, or continues its own generator). :meth:`set_options` passes reset
    options (e.g. multiuav's ``{"start": {...}}``) to the next :meth:`reset` only.

    ``get_attr`` / ``set_attr`` / ``env_method`` act on the env ``env_fn`` returned for each
    slot's copy; ``set_attr`` and ``env_method`` run once per distinct copy among ``indices``
    (``env_method`` returns that copy's result for each of its slots).
    """

    def __init__(self, env_fn: Callable[[], ParallelEnv], n_copies: int = 1,
                 seed: int | None = None):
        if isinstance(n_copies, bool) or not isinstance(n_copies, int | np.integer) or n_copies < 1:
            raise ValueError(f"n_copies must be a positive integer, got {n_copies!r}")
        self.n_copies = n_copies = int(n_copies)
        self.wrappers: list[SlotPaddingWrapper] = []
        self.envs: list[ParallelEnv] = []
        for _ in range(n_copies):
            env = env_fn()
            wrapper = env if isinstance(env, SlotPaddingWrapper) else SlotPaddingWrapper(env)
            self.wrappers.append(wrapper)
            self.envs.append(wrapper.env)
        if len({id(env) for env in self.envs}) != n_copies:
            raise ValueError("env_fn returned the same env object twice; it must build a new "
                             "env on every call")
        self.vec_envs = [pettingzoo_env_to_vec_env_v1(w) for w in self.wrappers]
        first = self.vec_envs[0]
        self.n_agents = first.num_envs
        for venv in self.vec_envs[1:]:
            if (venv.num_envs != self.n_agents or venv.observation_space != first.observation_space
                    or venv.action_space != first.action_space):
                raise ValueError("env_fn must return envs with the same agents and spaces")
        super().__init__(n_copies * self.n_agents, first.observation_space, first.action_space)
        self._copy_seeds: list[int | None] = [None] * n_copies
        self._copy_options: list[dict | None] = [None] * n_copies
        self._returns = np.zeros(self.num_envs, dtype=np.float64)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ seeding, reset
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds for the next :meth:`reset`; returns the seed of each slot (its copy's)."""
        if seed is None:
            self._copy_seeds = [None] * self.n_copies
        else:
            self._copy_seeds = [copy_seed(seed, c) for c in range(self.n_copies)]
        return [s for s in self._copy_seeds for _ in range(self.n_agents)]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Reset options for the next :meth:`reset`: one dict for every copy, or a list with
        one dict per copy."""
        if options is None or isinstance(options, dict):
            self._copy_options = [options or None] * self.n_copies
            return
        options = list(options)
        if len(options) != self.n_copies:
            raise ValueError(f"expected one options dict per copy ({self.n_copies}), "
                             f"got {len(options)}")
        self._copy_options = [opt or None for opt in options]

    def reset(self) -> np.ndarray:
        parts = []
        for c, venv in enumerate(self.vec_envs):
            obs, infos = venv.reset(seed=self._copy_seeds[c], options=self._copy_options[c])
            parts.append(obs)
            self.reset_infos[self._slots(c)] = [dict(info) for info in infos]
        self._copy_seeds = [None] * self.n_copies
        self._copy_options = [None] * self.n_copies
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return np.concatenate(parts)

    # ------------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"expected {self.num_envs} actions, got shape {actions.shape}")
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        actions, self._actions = self._actions, None
        obs_parts, rewards, dones, out_infos = [], [], [], []
        for c, venv in enumerate(self.vec_envs):
            obs, rew, term, trunc, infos = venv.step(actions[self._slots(c)])
            term, trunc = term.astype(bool), trunc.astype(bool)
            done = term | trunc
            obs_parts.append(obs)
            rewards.append(rew)
            dones.append(done)
            for j, info in enumerate(infos):
                i = c * self.n_agents + j
                if info.get("padding"):
                    out_infos.append({"padding": True})
                    continue
                self._returns[i] += float(rew[j])
                self._lengths[i] += 1
                if not done[j]:
                    out_infos.append(info)
                    continue
                out = dict(info.get("final_info", info))
                out["terminal_observation"] = info["terminal_observation"]
                out["TimeLimit.truncated"] = bool(trunc[j] and not term[j])
                arrived = bool(out.get("arrived", term[j]))
                out["is_success"] = arrived
                out["episode"] = {
                    "r": float(self._returns[i]), "l": int(self._lengths[i]),
                    "arrived": arrived, "failures": int(out.get("n_failures", 0)),
                    "switches": int(out.get("n_switches", 0)),
                }
                self._returns[i], self._lengths[i] = 0.0, 0
                out_infos.append(out)
            if all(done[j] or infos[j].get("padding") for j in range(self.n_agents)):
                # the copy's episode ended and MarkovVectorEnv has reset it
                reset_infos = self.wrappers[c].last_reset_infos
                self.reset_infos[self._slots(c)] = [
                    dict(reset_infos.get(agent, {})) for agent in self.wrappers[c].possible_agents
                ]
        return (np.concatenate(obs_parts), np.concatenate(rewards).astype(np.float32),
                np.concatenate(dones), out_infos)

    # ------------------------------------------------------------------ attributes
    def _slots(self, c: int) -> slice:
        return slice(c * self.n_agents, (c + 1) * self.n_agents)

    def _copy_indices(self, indices: VecEnvIndices) -> list[int]:
        slots = list(self._get_indices(indices))
        for i in slots:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"slot index {i} out of range [0, {self.num_envs})")
        return [i // self.n_agents for i in slots]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[c], attr_name) for c in self._copy_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for c in dict.fromkeys(self._copy_indices(indices)):
            setattr(self.envs[c], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        copies = self._copy_indices(indices)
        results = {c: getattr(self.envs[c], method_name)(*method_args, **method_kwargs)
                   for c in dict.fromkeys(copies)}
        return [results[c] for c in copies]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Whether the copy's env chain (``SlotPaddingWrapper`` → … → base env, followed
        through ``.env``) contains a ``wrapper_class``; gymnasium wrappers such as SB3's
        ``Monitor`` never do."""
        def wrapped(c: int) -> bool:
            obj = self.wrappers[c]
            while obj is not None:
                if isinstance(obj, wrapper_class):
                    return True
                obj = vars(obj).get("env")
            return False
        return [wrapped(c) for c in self._copy_indices(indices)]

    def close(self) -> None:
        for venv in self.vec_envs:
            venv.close()


class SlotReplayBuffer(ReplayBuffer):
    """A ``ReplayBuffer`` that keeps padding rows (``info["padding"]``) out.

    It stores transitions flat (internally ``n_envs = 1``): ``buffer_size`` and ``size()``
    count real transitions, and each real row of an ``add`` call is stored by
    ``ReplayBuffer.add``, so ``handle_timeout_termination`` works as in SB3 (``timeouts`` from
    ``info["TimeLimit.truncated"]``; sampled ``dones`` are ``done × (1 − timeout)``).
    ``optimize_memory_usage`` is not supported (it takes row t+1 as the next observation of
    row t, which interleaved slots break). ``n_slots``: the number of env slots per ``add``.

    ``n_steps > 1`` stores n-step transitions, accumulated per slot (SB3's
    ``NStepReplayBuffer`` cannot be used: it reads consecutive rows of one env column, and the
    rows here are flat): row (s_t, a_t) holds R = Σ_{k<m} γ^k r_{t+k}, the observation after the
    m-th step and discount γ^m, with m = n, or fewer when the slot's episode ends first (then
    done and timeout are those of the last step, so truncations still bootstrap). The target
    uses the stored discount (``DoubleDQN.double_q_target`` reads ``discounts``).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: Any = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_steps: int = 1,
        gamma: float = 0.99,
    ):
        if optimize_memory_usage:
            raise ValueError("SlotReplayBuffer does not support optimize_memory_usage=True")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
        super().__init__(buffer_size, observation_space, action_space, device=device, n_envs=1,
                         optimize_memory_usage=False,
                         handle_timeout_termination=handle_timeout_termination)
        self.n_slots = n_envs
        self.n_padding_dropped = 0
        self.n_steps, self.gamma = n_steps, gamma
        self.discounts = np.full((self.buffer_size, 1), gamma, dtype=np.float32)
        self._pending: list[list] = [[] for _ in range(n_envs)]  # per slot: (obs, act, reward)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        n = len(infos)
        obs, next_obs = np.asarray(obs), np.asarray(next_obs)
        action = np.asarray(action).reshape((n, self.action_dim))
        reward, done = np.asarray(reward).reshape(n), np.asarray(done).reshape(n)
        for i, info in enumerate(infos):
            if info.get("padding", False):
                self.n_padding_dropped += 1
                continue
            if self.n_steps == 1:
                self._store(obs[i], next_obs[i], action[i], reward[i], done[i], info, 1)
                continue
            pending = self._pending[i]
            pending.append((obs[i].copy(), action[i].copy(), float(reward[i])))
            if done[i]:  # the slot's episode ended: flush every pending start
                while pending:
                    self._store_n_step(pending, next_obs[i], done[i], info)
                    pending.pop(0)
            elif len(pending) == self.n_steps:
                self._store_n_step(pending, next_obs[i], False, {})
                pending.pop(0)

    def _store_n_step(self, pending, next_obs, done, info) -> None:
        rewards = np.array([p[2] for p in pending])
        ret = float((rewards * self.gamma ** np.arange(len(rewards))).sum())
        first_obs, first_action, _ = pending[0]
        self._store(first_obs, next_obs, first_action, ret, done, info, len(pending))

    def _store(self, obs, next_obs, action, reward, done, info, n_used: int) -> None:
        self.discounts[self.pos] = self.gamma ** n_used
        super().add(obs[None], next_obs[None], np.reshape(action, (1, self.action_dim)),
                    np.array([reward]), np.array([done]), [info])

    def _get_samples(self, batch_inds, env=None):
        samples = super()._get_samples(batch_inds, env)
        if self.n_steps == 1:
            return samples
        return samples._replace(discounts=self.to_torch(self.discounts[batch_inds]))


def make_vec_env(env_fn: Callable[[], ParallelEnv], n_copies: int = 1,
                 seed: int | None = 0) -> MultiAgentVecEnv:
    """``MultiAgentVecEnv(env_fn, n_copies, seed)``: ``env_fn()`` returns a new multiuav
    ``ParallelEnv``; the first reset of copy ``c`` uses :func:`copy_seed` ``(seed, c)``."""
    return MultiAgentVecEnv(env_fn, n_copies=n_copies, seed=seed)
