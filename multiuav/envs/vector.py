"""``multiuav.vector_env``: B independent episodes of N UAVs each, stepped as one batch.

The batched form of :class:`~multiuav.envs.parallel.MultiUAVParallelEnv` (whose docstring is
the manual: spaces, actions, reward, episode end). It holds the B episodes in one
:class:`~multiuav.sim.core.BatchState` and steps them with
:meth:`~multiuav.sim.core.Simulator.step_batch`, the very code the ParallelEnv steps (the
ParallelEnv is the B = 1 case), so row b replays the ParallelEnv episode of the same seed
bit for bit.

API
    ``env = multiuav.vector_env("paper", num_envs=B, n_uavs=N, band_policy="smart",
    threshold="T3", **overrides)``

    ``obs, infos = env.reset(seed=s)``: obs float32 ``(B, N, obs_dim)``.

    ``obs, rewards, terminated, truncated, infos = env.step(actions)``: ``actions`` an integer
    array ``(B, N)`` (every entry in ``[0, n_actions)``; entries of inactive slots are
    ignored); rewards float64 and terminated / truncated bool, ``(B, N)``.

    ``env.legal_actions()``: ``(B, N, n_actions)`` bool, False where the action's move is
    blocked (the ParallelEnv's ``action_mask``). ``env.reset_rows(rows)``: the next episode of
    those rows now (a client's partial reset), their first observations. ``env.max_cycles``:
    K.

Seeds
    ``reset(seed=s)``: row b's first episode has seed ``s + b``; ``reset(seed=[s_0, …])`` gives
    every row its own. Later episodes of a row follow the ParallelEnv's rule for a reset
    without a seed: row b owns ``numpy.random.default_rng(s + b)`` and each of its later
    episodes has seed ``int(rng.integers(2**32, 2**63 - 1))``, drawn in order. So row b is
    exactly ``multiuav.parallel_env(<same arguments>)`` after ``reset(seed=s + b)``, then
    ``reset()`` (no seed) each time the episode ends. ``reset()`` without a seed continues
    every row's generator (fresh OS entropy the first time). ``env.episode_seeds`` (B,) are the
    seeds of the episodes in flight.

Slots and the ``active`` mask
    Slot (b, u) is UAV ``uav_u`` of row b. A UAV acts while it flies; after it arrives or
    truncates, until its episode ends, its slot is inactive: reward 0, terminated / truncated
    False, ``infos["active"][b, u]`` False and every per-step info 0 / False (the state infos
    ``position_m`` … ``n_failures`` keep its final values). Its observation is encoded from its
    frozen state (the ``time`` and ``neighbours`` features move on, ``rate`` reads 0): mask it
    with ``active``.

Auto-reset (Gymnasium ``AutoresetMode.SAME_STEP``)
    When no UAV of row b flies after a step, row b starts its next episode within that step:
    the returned ``obs[b]`` is the new episode's first observation, ``infos["final_obs"][b]``
    ``(N, obs_dim)`` the last observation of the one that ended and ``infos["_final_obs"][b]``
    True. Rewards, terminations, truncations and every other info of that step describe the
    step taken (the final step of the ended episode: its final infos); ``infos["episode_seed"]``
    (B,) is the seed of the episode each row's step belongs to. The start infos of an
    auto-reset episode are not reported (``reset()`` reports them).

Infos (numeric arrays, ``(B, N)`` unless stated) — the ParallelEnv's per-agent infos
    ``active`` (acted this step), ``rate_bps``, ``sinr_db``, ``band`` (0 sub-6, 1 mmWave),
    ``serving_du``, ``serving_sector``, ``los``, ``failure``, ``switched``, ``blocked_move``,
    ``reward_<term>`` for each term of :data:`multiuav.sim.reward.REWARD_TERMS`,
    ``rate_bps_sub6``, ``rate_bps_mmwave`` (the ParallelEnv's ``rates_bps``), ``position_m``
    and ``destination_m`` ``(B, N, 3)``, ``arrived``, ``n_switches``, ``n_failures``; and
    ``episode_seed`` (B,), ``final_obs``, ``_final_obs`` (above). ``reset`` returns the same
    keys for the start positions (``failure`` there is informational).

Reset options
    ``reset(seed=s, options=...)`` takes the ParallelEnv's options (``{"start": {agent:
    (x, y, h)}, "destination": {...}, "band": {agent: name}}``, metres and band names; same
    checks and errors): one dict for every row, or a sequence of one dict (or None) per row.
    They place the episodes this reset starts only; auto-reset episodes are drawn from their
    seeds (as a ParallelEnv's ``reset()`` without options). Row b with options o is
    ``parallel_env(...).reset(seed=s + b, options=o)``.

Bad input
    Actions of the wrong shape, a non-integer dtype or an out-of-range entry, bad seeds, bad
    reset options, ``num_envs`` < 1 → ``ValueError`` naming it.

Memory
    Each episode in flight pre-draws its fading, (K+1) × 2 × N × C float32 gains (K = 200,
    C = 15 for ``paper``: 24 KiB per UAV; doubled when m differs between LoS and NLoS, × M for
    the ergodic rate), which dominates the batch state (README "Batched env").

>>> import multiuav, numpy as np
>>> env = multiuav.vector_env("tiny", num_envs=3, n_uavs=2, band_policy="blind")
>>> obs, infos = env.reset(seed=0)
>>> obs.shape, infos["rate_bps"].shape
((3, 2, 3), (3, 2))
>>> obs, rew, term, trunc, infos = env.step(np.zeros((3, 2), dtype=np.int64))
"""

from __future__ import annotations

import numbers
from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.envs.codec import ActionCodec, ObservationCodec, default_features
from multiuav.envs.parallel import MultiUAVParallelEnv
from multiuav.scenarios import get_scenario
from multiuav.seeding import next_episode_seed
from multiuav.sim.core import BatchState, Simulator, StepResult
from multiuav.sim.reward import REWARD_TERMS

__all__ = ["AUTORESET_MODE", "MultiUAVVectorEnv", "SingleUAVVectorEnv", "next_episode_seed"]

#: Gymnasium's autoreset mode this env follows (``gymnasium.vector.AutoresetMode.SAME_STEP``).
AUTORESET_MODE = "SameStep"

class MultiUAVVectorEnv:
    """B independent ``multiuav_v1`` episodes of N UAVs each (module docstring: the manual).

    Args: ``scenario`` (preset name or Scenario), ``num_envs`` B ≥ 1, ``n_uavs`` N ≥ 1,
    ``band_policy``, ``threshold``, ``obs_features``, ``n_neighbours``, ``cache_dir``,
    ``**overrides`` — as for :func:`multiuav.parallel_env`.
    """

    metadata: ClassVar[dict] = {"name": "multiuav_v1_vector", "autoreset_mode": AUTORESET_MODE}
    render_mode = None

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        num_envs: int = 1,
        n_uavs: int = 1,
        band_policy: str = "smart",
        threshold: str | None = None,
        obs_features: tuple[str, ...] | None = None,
        n_neighbours: int = 2,
        cache_dir: str | None = None,
        **overrides,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if threshold is not None:
            overrides = {**overrides, "threshold": threshold}
        self.scenario = get_scenario(scenario, overrides)
        self.band_policy = band_policy
        self.sim = Simulator(self.scenario, n_uavs, band_policy, cache_dir=cache_dir)
        self.num_envs, self.n_uavs = int(num_envs), self.sim.n_uavs
        #: K, the moves after which a UAV truncates (``scenario.episode.max_moves``).
        self.max_cycles = int(self.sim.max_moves)
        self.possible_agents = [f"uav_{i}" for i in range(self.n_uavs)]
        self._slot = {agent: i for i, agent in enumerate(self.possible_agents)}
        features = obs_features if obs_features is not None else default_features(
            self.scenario, band_policy)
        self.obs_codec = ObservationCodec(self.scenario, tuple(features), n_neighbours,
                                          serving_cell=self.sim.links.serving_cell,
                                          n_uavs=self.n_uavs)
        self.action_codec = ActionCodec(band_policy)
        self.single_observation_space = self.obs_codec.space
        self.single_action_space = self.action_codec.space
        shape = (self.num_envs, self.n_uavs)
        box = self.obs_codec.space
        self.observation_space = spaces.Box(
            np.broadcast_to(box.low, (*shape, box.shape[0])),
            np.broadcast_to(box.high, (*shape, box.shape[0])), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete(np.full(shape, self.action_codec.n))
        self.state: BatchState | None = None
        self._rngs: list[np.random.Generator] | None = None
        self._n_sec = self.sim.n_sectors

    # ------------------------------------------------------------------ seeds, reset
    @property
    def episode_seeds(self) -> NDArray:
        """(B,) seeds of the episodes in flight."""
        if self.state is None:
            raise RuntimeError("call reset() first")
        return self.state.episode_seed.copy()

    def _first_seeds(self, seed) -> list[int]:
        b = self.num_envs
        if seed is None:
            if self._rngs is None:
                self._rngs = [np.random.default_rng(s)
                              for s in np.random.SeedSequence().spawn(b)]
            return [next_episode_seed(rng) for rng in self._rngs]
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(b)]
        else:
            try:
                seeds = list(seed)
            except TypeError:
                raise ValueError(f"seed must be a non-negative integer or one per row "
                                 f"({b}), got {seed!r}") from None
            if len(seeds) != b:
                raise ValueError(f"seed: expected one seed per row ({b}), got {len(seeds)}")
        for s in seeds:
            if isinstance(s, bool) or not isinstance(s, numbers.Integral) or not \
                    0 <= s < 2**63:
                raise ValueError(f"seed must be a non-negative integer below 2**63, got {s!r}")
        seeds = [int(s) for s in seeds]
        self._rngs = [np.random.default_rng(s) for s in seeds]
        return seeds

    # the ParallelEnv's parser of reset options (same checks, errors and warnings)
    _parse_options = MultiUAVParallelEnv._parse_options
    _option_slot = MultiUAVParallelEnv._option_slot

    def reset(self, seed=None, options=None):
        """Start an episode in every row; returns ``(obs, infos)`` (module docstring)."""
        b = self.num_envs
        if options is None or isinstance(options, dict):
            per_row = [options] * b
        elif isinstance(options, str | bytes) or not hasattr(options, "__len__"):
            raise ValueError(f"reset options must be a dict or one dict (or None) per row "
                             f"({b}), got {options!r}")
        else:
            per_row = list(options)
            if len(per_row) != b:
                raise ValueError(f"reset options: expected one dict (or None) per row ({b}), "
                                 f"got {len(per_row)}")
        overrides = None
        if any(o is not None for o in per_row):
            overrides = [self._parse_options(o) for o in per_row]
        seeds = self._first_seeds(seed)
        if self.state is None:
            self.state = self.sim.batch_state(self.num_envs)
        self.sim.reset_episodes(self.state, np.arange(self.num_envs), seeds, overrides)
        start = self.sim.start_facts(self.state)
        obs = self._encode(slice(None), start.rate_bps, self.num_envs)
        return obs.reshape(self.num_envs, self.n_uavs, -1), self._start_infos(start)

    def reset_rows(self, rows) -> NDArray:
        """Start the next episode of the given rows now (each from its own seed generator, as
        an auto-reset would); returns their first observations ``(len(rows), N, obs_dim)``.
        The other rows are untouched. For clients that reset rows themselves (TorchRL's
        partial resets)."""
        if self.state is None:
            raise RuntimeError("call reset() before reset_rows()")
        rows = np.asarray(rows, dtype=np.intp).reshape(-1)
        if rows.size and (rows.min() < 0 or rows.max() >= self.num_envs
                          or np.unique(rows).size != rows.size):
            raise ValueError(f"rows must be distinct indices in [0, {self.num_envs}), got "
                             f"{rows.tolist()}")
        if not rows.size:
            return np.zeros((0, self.n_uavs, self.obs_codec.space.shape[0]), np.float32)
        state = self.state
        seeds = [next_episode_seed(self._rngs[r]) for r in rows.tolist()]
        slots = self.sim.reset_episodes(state, rows, seeds)
        rate = state.link.rate_bps[slots, state.band[slots]]
        return self._encode(slots, rate, len(rows)).reshape(len(rows), self.n_uavs, -1)

    def legal_actions(self) -> NDArray:
        """``(B, N, n_actions)`` bool: the actions whose move is not blocked at each UAV's
        current point (the ``action_mask``; a blocked move is allowed and leaves the UAV in
        place)."""
        if self.state is None:
            raise RuntimeError("call reset() first")
        legal = self.action_codec.legal(self.sim.lattice.blocked_moves(self.state.pos))
        return legal.reshape(self.num_envs, self.n_uavs, -1)

    # ------------------------------------------------------------------ step
    def step(self, actions):
        """One move of every flying UAV of every row; auto-resets finished rows."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        raw = self._check_actions(actions)
        moves, switch = self.action_codec.decode(raw)
        state = self.state
        b, n = self.num_envs, self.n_uavs
        result = self.sim.step_batch(state, moves, switch)
        obs = self._encode(slice(None), result.rate_bps, b).reshape(b, n, -1)
        infos = self._step_infos(result)
        rewards = result.reward.reshape(b, n)
        terminated = result.terminated.reshape(b, n)
        truncated = result.truncated.reshape(b, n)
        done = ~state.flying.reshape(b, n).any(axis=1)
        infos["_final_obs"] = done
        infos["final_obs"] = np.zeros_like(obs)
        if done.any():
            rows = np.flatnonzero(done)
            infos["final_obs"][rows] = obs[rows]
            obs[rows] = self.reset_rows(rows)
        return obs, rewards, terminated, truncated, infos

    def _check_actions(self, actions) -> NDArray:
        arr = np.asarray(actions)
        shape = (self.num_envs, self.n_uavs)
        if arr.dtype.kind not in "iu":
            raise ValueError(f"actions must be an integer array of shape {shape}, got dtype "
                             f"{arr.dtype}")
        if arr.shape != shape:
            raise ValueError(f"actions must have shape (num_envs, n_uavs) = {shape}, got "
                             f"{arr.shape}")
        n_act = self.action_codec.n
        bad = (arr < 0) | (arr >= n_act)
        if bad.any():
            row, uav = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"action of row {row}, uav_{uav} out of range [0, {n_act}): "
                             f"{int(arr[row, uav])}")
        return arr.reshape(-1).astype(np.int64, copy=False)

    # ------------------------------------------------------------------ encoding
    def _encode(self, slots, rate_bps, n_episodes: int) -> NDArray:
        s = self.state
        band = s.band[slots]
        ratio = rate_bps / self.sim.threshold_bps[band] if self.obs_codec.uses_rate else None
        return self.obs_codec.encode(s.pos[slots], s.dest[slots], band, ratio, s.t[slots],
                                     s.flying[slots], n_episodes,
                                     pending=s.pending_switch[slots])

    def _state_infos(self) -> dict:
        s = self.state
        shape = (self.num_envs, self.n_uavs)
        step, origin = self.sim.step_m, self.sim.origin_m
        return {
            "position_m": (s.pos * step + origin).reshape(*shape, 3),
            "destination_m": (s.dest * step + origin).reshape(*shape, 3),
            # copies: an auto-reset rewrites the state's rows in place
            "arrived": s.arrived.reshape(shape).copy(),
            "n_switches": s.n_switches.reshape(shape).copy(),
            "n_failures": s.n_failures.reshape(shape).copy(),
            "episode_seed": s.episode_seed.copy(),
        }

    def _step_infos(self, r: StepResult) -> dict:
        shape = (self.num_envs, self.n_uavs)
        act = r.acted
        infos = {
            "active": act.reshape(shape),
            "rate_bps": r.rate_bps.reshape(shape),
            "sinr_db": np.where(act, r.sinr_db, 0.0).reshape(shape),
            "band": np.where(act, self.state.band, 0).reshape(shape),
            "serving_du": np.where(act, r.serving_cell // self._n_sec, 0).reshape(shape),
            "serving_sector": np.where(act, r.serving_cell % self._n_sec, 0).reshape(shape),
            "los": (r.los & act).reshape(shape),
            "failure": r.failure.reshape(shape), "switched": r.switched.reshape(shape),
            "blocked_move": r.blocked.reshape(shape),
        }
        for j, term in enumerate(REWARD_TERMS):
            infos[f"reward_{term}"] = r.terms[:, j].reshape(shape)
        infos["rate_bps_sub6"] = r.rates_bps[:, 0].reshape(shape)
        infos["rate_bps_mmwave"] = r.rates_bps[:, 1].reshape(shape)
        infos.update(self._state_infos())
        return infos

    def _start_infos(self, r: StepResult) -> dict:
        s = self.state
        shape = (self.num_envs, self.n_uavs)
        k = r.serving_cell
        zeros = np.zeros(shape)
        infos = {
            "active": r.acted.reshape(shape), "rate_bps": r.rate_bps.reshape(shape),
            "sinr_db": r.sinr_db.reshape(shape), "band": s.band.reshape(shape),
            "serving_du": (k // self._n_sec).reshape(shape),
            "serving_sector": (k % self._n_sec).reshape(shape), "los": r.los.reshape(shape),
            "failure": r.failure.reshape(shape),
            "switched": np.zeros(shape, bool), "blocked_move": np.zeros(shape, bool),
        }
        for term in REWARD_TERMS:
            infos[f"reward_{term}"] = zeros
        infos["rate_bps_sub6"] = r.rates_bps[:, 0].reshape(shape)
        infos["rate_bps_mmwave"] = r.rates_bps[:, 1].reshape(shape)
        infos.update(self._state_infos())
        return infos

    def close(self) -> None:
        """Nothing to release (no rendering); kept for the Gymnasium / SB3 interfaces."""


class SingleUAVVectorEnv(gymnasium.vector.VectorEnv):
    """``multiuav/SingleUAV-v1`` as a Gymnasium ``VectorEnv`` of ``num_envs`` rows, one UAV each.

    ``gymnasium.make_vec("multiuav/SingleUAV-v1", num_envs=B,
    vectorization_mode="vector_entry_point", scenario=...)``. A view of
    :class:`MultiUAVVectorEnv` with N = 1: row b is ``gymnasium.make("multiuav/SingleUAV-v1",
    ...)`` reset with seed ``s + b`` (then without a seed), the seeds of
    :class:`MultiUAVVectorEnv`. Autoreset ``AutoresetMode.SAME_STEP``: the step that ends row
    b's episode returns its next episode's first observation, with ``infos["final_obs"][b]``
    (object array, Gymnasium's convention) and ``infos["final_info"]`` (the numeric step infos,
    masked by ``infos["_final_info"]``). The other infos are (B,) arrays of the step taken
    (keys of :class:`MultiUAVVectorEnv`), each with its ``_key`` mask (all True).
    """

    metadata: ClassVar[dict] = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, scenario="paper", band_policy: str = "smart",
                 threshold=None, **kwargs) -> None:
        self.vector = MultiUAVVectorEnv(scenario, num_envs=num_envs, n_uavs=1,
                                        band_policy=band_policy, threshold=threshold, **kwargs)
        self.num_envs = self.vector.num_envs
        self.scenario = self.vector.scenario
        self.single_observation_space = self.vector.single_observation_space
        self.single_action_space = self.vector.single_action_space
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space,
                                                               self.num_envs)
        self.render_mode = None

    def reset(self, *, seed=None, options=None):
        obs, infos = self.vector.reset(seed=seed, options=options)
        return obs[:, 0], self._flat(infos)

    def step(self, actions):
        arr = np.asarray(actions)
        if arr.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape (num_envs,) = ({self.num_envs},), got "
                             f"{arr.shape}")
        obs, rew, term, trunc, infos = self.vector.step(arr[:, None])
        done = infos.pop("_final_obs")
        final = infos.pop("final_obs")
        out = self._flat(infos)
        if done.any():
            final_obs = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = final[i, 0]
            out["final_obs"], out["_final_obs"] = final_obs, done
            out["final_info"] = self._flat(infos, mask=done)
            out["_final_info"] = done
        return obs[:, 0], rew[:, 0], term[:, 0], trunc[:, 0], out

    def _flat(self, infos: dict, mask=None) -> dict:
        """(B, 1[, 3]) arrays → (B[, 3]) with Gymnasium's ``_key`` masks."""
        mask = np.ones(self.num_envs, bool) if mask is None else mask
        out = {}
        for key, value in infos.items():
            value = value[:, 0] if value.ndim >= 2 and value.shape[1] == 1 else value
            out[key], out[f"_{key}"] = value, mask
        return out
