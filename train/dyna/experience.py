"""The states the model-based learner fits its Q-network on.

:class:`StateStore` keeps the (point, model state) pairs the flights visited recently, the
start points they saw, and the on-policy states: those the greedy network itself visits when
flown in the learned model from observed starts (DAgger-like: the network is corrected where
its own policy goes; rollouts that loop weighted ``loop_weight``, the states on their cycles
``cycle_weight``, each state also by the rollouts through it to the power ``visit_power``).
A minibatch draws ``onpolicy_fraction`` of its states from those, the rest from the flights'.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from train.dyna.config import DynaConfig
from train.dyna.model import LearnedModel

__all__ = ["StateStore"]


class StateStore:
    """Recent flight states, observed starts and on-policy states of one learner.

    Args:
        model: the learned model (its problem, rule and model step).
        obs_codec: the env's :class:`~multiuav.envs.codec.ObservationCodec` (what the
            network sees of a (point, model state)).
        config: the learner's settings.  rng: the generator of every draw.
    """

    def __init__(self, model: LearnedModel, obs_codec, config: DynaConfig,
                 rng: np.random.Generator) -> None:
        self.model, self.codec, self.config, self.rng = model, obs_codec, config, rng
        self.lattice = model.problem.lattice
        size = config.state_buffer
        self.size, self.full, self.head = size, False, 0
        self.point = np.zeros(size, dtype=np.intp)
        self.state = np.zeros(size, dtype=np.int64)  # model state (band [+ 2 pending])
        self.is_start = np.zeros(self.lattice.n_points, dtype=bool)  # start points seen
        self.onpolicy = None  # (point, model state, cumulative sampling probability)
        self.onpolicy_arrival = float("nan")
        self.last_refresh: dict = {}  # what the last refresh found (onpolicy.csv columns)

    def add_starts(self, points: NDArray) -> None:
        self.is_start[points] = True

    @property
    def starts(self) -> NDArray:
        """Distinct start points the flights saw (flat lattice indices, sorted)."""
        return np.flatnonzero(self.is_start)

    def add(self, point: NDArray, state: NDArray) -> None:
        """Keep the (point, model state) pairs of one flight step (a ring buffer)."""
        n = len(point)
        idx = (self.head + np.arange(n)) % self.size
        self.point[idx], self.state[idx] = point, state
        self.full = self.full or self.head + n >= self.size
        self.head = (self.head + n) % self.size

    def encode(self, point: NDArray, state: NDArray) -> NDArray:
        """The env's observation of one UAV at these (point, model state) states."""
        pos = self.lattice.coords[point]
        band, pending = self.model.rule.band_pending(np.asarray(state))
        return self.codec.encode(pos, pos, band, None, 0, np.ones(len(point), dtype=bool),
                                 pending=pending)

    # ------------------------------------------------------------------ on-policy states
    def _rollouts(self, greedy: Callable, rng: np.random.Generator, n: int | None = None):
        """Fly ``greedy`` from ``n`` (default ``onpolicy_starts``) observed starts (drawn
        with ``rng``) in the learned model for up to K moves: the visited points, model
        states and rollout index per step, and which rollouts did not arrive."""
        model, n_points = self.model, self.lattice.n_points
        dest = model.problem.dest_point
        point = rng.choice(self.starts, size=n or self.config.onpolicy_starts)
        state = np.full(len(point), model.start_state, dtype=np.int64)
        live = np.arange(len(point))
        seen_p, seen_s, seen_r = [], [], []
        # greedy is a function of (point, state): ask it once per distinct pair, since the
        # rollouts' paths merge (the same actions as asking at every visit, for less)
        memo = np.full(model.n_states * n_points, -1, dtype=np.int64)
        for _ in range(model.problem.max_moves):
            seen_p.append(point[live]), seen_s.append(state[live]), seen_r.append(live)
            key = state[live] * n_points + point[live]
            new = np.unique(key[memo[key] < 0])
            if new.size:
                memo[new] = greedy(new % n_points, new // n_points)
            point[live], state[live] = model.step(point[live], state[live], memo[key], rng)
            live = live[point[live] != dest]
            if live.size == 0:
                break
        looped = np.zeros(len(point), dtype=bool)
        looped[live] = True
        return seen_p, seen_s, seen_r, looped

    def model_arrival(self, greedy: Callable, rng: np.random.Generator, n: int) -> float:
        """Share of ``n`` rollouts of ``greedy`` in the learned model that arrive within K
        moves (a diagnostic: draws from ``rng``, changes nothing)."""
        return 1.0 - float(self._rollouts(greedy, rng, n)[3].mean())

    def refresh_onpolicy(self, greedy: Callable) -> None:
        """Fly ``greedy(point, state) -> actions`` from ``onpolicy_starts`` observed starts
        (the initial band, nothing pending) in the learned model for up to K moves; keep the
        visited states, those of rollouts that do not arrive weighted by ``loop_weight``,
        those on their cycles by ``cycle_weight``."""
        cfg, n_states, n_points = self.config, self.model.n_states, self.lattice.n_points
        seen_p, seen_s, seen_r, looped = self._rollouts(greedy, self.rng)
        key = np.concatenate(seen_p) * n_states + np.concatenate(seen_s)
        rollout = np.concatenate(seen_r)
        # a state a rollout visits twice lies on its cycle
        _, pair_inverse, pair_count = np.unique(rollout * (n_states * n_points) + key,
                                                return_inverse=True, return_counts=True)
        on_cycle = pair_count[pair_inverse] >= 2
        unique, inverse, visits = np.unique(key, return_inverse=True, return_counts=True)
        weight = np.ones(len(unique))
        np.maximum.at(weight, inverse, np.where(on_cycle, cfg.cycle_weight, np.where(
            looped[rollout], cfg.loop_weight, 1.0)))
        if cfg.visit_power:
            weight *= visits.astype(float) ** cfg.visit_power
        self.onpolicy = (unique // n_states, unique % n_states,
                         np.cumsum(weight) / weight.sum())
        self.onpolicy_arrival = 1.0 - float(looped.mean())
        cycle_keys = np.unique(key[on_cycle])
        self.last_refresh = {
            "cycle_states": len(cycle_keys), "model_arrival": self.onpolicy_arrival,
            # median lattice distance of the cycle states to the goal
            "cycle_distance": (float(np.median(self.model.distance[cycle_keys // n_states]))
                               if len(cycle_keys) else float("nan"))}

    def sample_states(self, n: int) -> tuple[NDArray, NDArray]:
        """``n`` (point, model state) pairs: ``onpolicy_fraction`` of them from the on-policy
        rollouts, the rest from the flights' recent states."""
        stored = self.size if self.full else self.head
        n_on = round(self.config.onpolicy_fraction * n) if self.onpolicy is not None else 0
        idx = self.rng.integers(stored, size=n - n_on)
        point, state = self.point[idx], self.state[idx]
        if n_on:
            op_point, op_state, cdf = self.onpolicy
            j = np.minimum(np.searchsorted(cdf, self.rng.random(n_on), side="right"),
                           len(cdf) - 1)
            point = np.concatenate([point, op_point[j]])
            state = np.concatenate([state, op_state[j]])
        return point, state
