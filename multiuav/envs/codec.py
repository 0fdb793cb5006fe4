"""Action and observation encoding: the only code that knows the layouts (MODEL §9–§10).

Actions
    ``smart``: Discrete(12), move = a mod 6, switch = a div 6 (0 keep, 1 switch band).
    Other policies: Discrete(6), the move only. Moves: 0 +x, 1 −x, 2 +y, 3 −y, 4 up, 5 down.

Observation features (float32, each in the bounds listed; concatenated in this order):

=============== ==== ========================================================= ==========
feature         size meaning                                                   bounds
=============== ==== ========================================================= ==========
``position``    3    x / x_max, y / y_max, (h − h_min) / (h_max − h_min)       [0, 1]
``band``        1    current band (0 sub-6, 1 mmWave)                          {0, 1}
``pending``     1    1 when a band switch is pending for the next step         {0, 1}
                     (``blind``: the last step failed), else 0
``destination`` 3    the destination, normalised like ``position``             [0, 1]
``offset``      3    destination − position, normalised like ``position``      [−1, 1]
``rate``        1    min(R / R_TH, 4) / 4 of the last step on the current band [0, 1]
``time``        1    moves left / K                                            [0, 1]
``neighbours``  5·n  per nearest other flying UAV: Δx / x_max, Δy / y_max,     [−1, 1] ×3,
                     Δh / (h_max − h_min), its band, 1 (0 when absent)         {0,1} ×2
``load``        2·C  per band b and cell j (b-major): the other flying UAVs    [0, 1]
                + 2  of the episode that cell j serves on band b, over N − 1
                     (the cell loads the CU broadcasts); then per band b the
                     others that the cell serving the UAV's point on b serves
                     (either band), over N − 1 (all 0 for N = 1)
=============== ==== ========================================================= ==========

``load`` tells a UAV what its time share would be in every cell (1 + the UAVs there, either
band; the last two entries: in the cells that would serve it where it is) and, under
``network_band``, which cells are active on which band (MODEL §8); it needs the serving-cell
table (``serving_cell``, the simulator's ``links.serving_cell``) and the fleet size
(``n_uavs``).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.sim import lattice
from multiuav.sim.band_rules import band_rule

__all__ = ["FEATURES", "ActionCodec", "ObservationCodec", "default_features"]

FEATURES: tuple[str, ...] = ("position", "band", "pending", "destination", "offset", "rate",
                             "time", "neighbours", "load")
RATE_RATIO_CAP = 4.0


def default_features(scenario: Scenario, band_policy: str) -> tuple[str, ...]:
    """The paper's state: (q, w) for smart (rules that observe the band), q otherwise;
    + destination when it varies."""
    features = ["position"]
    if band_rule(band_policy).observes_band:
        features.append("band")
    if scenario.episode.destination_m is None:
        features.append("destination")
    return tuple(features)


class ActionCodec(lattice.ActionCodec):
    """The action layout of a band rule (:class:`multiuav.sim.lattice.ActionCodec`) with its
    Gymnasium space, ``Discrete(n)``."""

    def __init__(self, band_policy: str) -> None:
        super().__init__(band_rule(band_policy).switch_actions)
        self.space = spaces.Discrete(self.n)


class ObservationCodec:
    """Builds the shared Box once and encodes the simulator state into it."""

    def __init__(self, scenario: Scenario, features: tuple[str, ...], n_neighbours: int,
                 serving_cell: NDArray | None = None, n_uavs: int = 1) -> None:
        if not features:
            raise ValueError(f"obs_features must name at least one feature of {FEATURES} "
                             "(None gives the paper's state)")
        unknown = [f for f in features if f not in FEATURES]
        if unknown:
            raise ValueError(f"unknown observation feature {unknown[0]!r}; known: {FEATURES}")
        if len(set(features)) != len(features):
            raise ValueError(f"observation features repeat: {features}")
        if isinstance(n_neighbours, bool) or not isinstance(n_neighbours, int) or n_neighbours < 0:
            raise ValueError(f"n_neighbours must be an integer >= 0, got {n_neighbours!r}")
        self.features = tuple(f for f in FEATURES if f in features)  # canonical order
        self.uses_rate = "rate" in self.features
        self.n_neighbours = n_neighbours if "neighbours" in features else 0
        self.n_cells = int(scenario.network.n_cells)
        self._serving = None if serving_cell is None else np.asarray(serving_cell)
        self.n_uavs = int(n_uavs)
        dims = scenario.area.shape
        self._strides = np.array([dims[1] * dims[2], dims[2], 1])
        shape = np.array(scenario.area.shape, dtype=float) - 1.0
        self._scale = 1.0 / np.maximum(shape, 1.0)  # lattice index -> [0, 1]
        self._max_moves = scenario.episode.max_moves
        low, high = [], []
        self.slices: dict[str, slice] = {}  # where each feature sits in the observation
        start = 0
        for f in self.features:
            size = {"position": 3, "band": 1, "pending": 1, "destination": 3, "offset": 3,
                    "rate": 1, "time": 1, "neighbours": 5 * self.n_neighbours,
                    "load": 2 * self.n_cells + 2}[f]
            self.slices[f] = slice(start, start + size)
            start += size
            lo = -1.0 if f in ("neighbours", "offset") else 0.0
            if f == "neighbours":
                lo_block = np.tile([-1.0, -1.0, -1.0, 0.0, 0.0], self.n_neighbours)
                low.append(lo_block)
            else:
                low.append(np.full(size, lo))
            high.append(np.ones(size))
        self.space = spaces.Box(
            low=np.concatenate(low).astype(np.float32),
            high=np.concatenate(high).astype(np.float32),
            dtype=np.float32,
        )
        self.size = self.space.shape[0]

    def encode(self, pos, dest, band, rate_ratio, t, flying, n_episodes: int = 1,
               pending=None, load=None) -> NDArray:
        """(N, size) float32 observations of every slot.

        Args: pos, dest (N, 3) lattice indices; band (N,); rate_ratio (N,) R / R_TH (only
        read with the ``rate`` feature); t moves done (an int, or (N,) per slot); flying (N,)
        bool (neighbours are flying UAVs only); n_episodes: the N slots are that many
        episodes of N / n_episodes slots (neighbours are looked for within each episode);
        pending (N,) bool, the switches pending for the next step (only read with the
        ``pending`` feature; None = nothing pending); load (N, 2, C): the load counts of
        :meth:`load_counts` as given (learners encoding stored states) instead of counted
        from the slots.
        """
        n = len(pos)
        if self.features == ("position", "band"):  # the paper's smart state: the hot path
            out = np.empty((n, 4), dtype=np.float32)
            out[:, :3] = pos * self._scale
            out[:, 3] = band
            return out
        parts = []
        for f in self.features:
            if f == "position":
                parts.append(pos * self._scale)
            elif f == "band":
                parts.append(band[:, None])
            elif f == "pending":
                parts.append(np.zeros((n, 1)) if pending is None else
                             np.asarray(pending, dtype=np.float32)[:, None])
            elif f == "destination":
                parts.append(dest * self._scale)
            elif f == "offset":
                parts.append((dest - pos) * self._scale)
            elif f == "rate":
                parts.append(np.minimum(rate_ratio, RATE_RATIO_CAP)[:, None] / RATE_RATIO_CAP)
            elif f == "time":
                if np.ndim(t) == 0:
                    parts.append(np.full((n, 1), max(self._max_moves - t, 0) / self._max_moves))
                else:
                    parts.append((np.maximum(self._max_moves - t, 0) / self._max_moves)[:, None])
            elif f == "neighbours":
                parts.append(self._neighbours(pos, band, flying, n_episodes))
            else:
                point = pos @ self._strides
                counts = self.load_counts(point, band, flying, n_episodes) if load is None \
                    else np.asarray(load).reshape(n, 2, self.n_cells)
                parts.append(self.load_features(point, counts))
        return np.concatenate(parts, axis=1).astype(np.float32)

    def _table(self) -> NDArray:
        if self._serving is None:
            raise ValueError("the load feature needs the serving-cell table: "
                             "ObservationCodec(..., serving_cell=sim.links.serving_cell)")
        return self._serving

    def load_counts(self, point, band, flying, n_episodes: int = 1) -> NDArray:
        """(N, 2, C) int: per slot, the other flying UAVs of its episode that each cell serves
        on each band (flat lattice ``point``, ``band``, ``flying`` (N,); the N slots are
        ``n_episodes`` episodes of N / n_episodes UAVs)."""
        serving = self._table()
        n_slots, c = len(point), self.n_cells
        n = n_slots // n_episodes
        band = np.asarray(band, dtype=np.intp)
        key = band * c + serving[band, point]  # (N,) the slot's (band, cell)
        mine = np.zeros((n_slots, 2 * c), dtype=np.int64)
        mine[np.arange(n_slots), key] = np.asarray(flying, dtype=np.int64)
        per_episode = mine.reshape(n_episodes, n, 2 * c).sum(axis=1, keepdims=True)
        return (per_episode - mine.reshape(n_episodes, n, 2 * c)).reshape(n_slots, 2, c)

    def load_features(self, point, counts) -> NDArray:
        """(N, 2·C + 2) the ``load`` feature from :meth:`load_counts` (module docstring)."""
        serving = self._table()
        counts = np.asarray(counts, dtype=np.float64)
        rows = np.arange(len(point))
        here = np.stack([counts[rows, 0, serving[b, point]] + counts[rows, 1, serving[b, point]]
                         for b in (0, 1)], axis=1)
        scale = 1.0 / max(self.n_uavs - 1, 1)
        return np.concatenate([counts.reshape(len(point), -1), here], axis=1) * scale

    def _neighbours(self, pos, band, flying, n_episodes: int = 1) -> NDArray:
        n_slots, k = len(pos), self.n_neighbours
        n = n_slots // n_episodes  # UAVs per episode
        out = np.zeros((n_episodes, n, k, 5))
        if k == 0 or n == 1:
            return out.reshape(n_slots, 5 * k)
        pos = pos.reshape(n_episodes, n, 3)
        band = band.reshape(n_episodes, n)
        flying = flying.reshape(n_episodes, n)
        # (B, N, N, 3): j relative to i, within each episode
        delta = (pos[:, None, :, :] - pos[:, :, None, :]) * self._scale
        dist = np.linalg.norm(delta, axis=-1)
        dist[np.broadcast_to(~flying[:, None, :], dist.shape)] = np.inf
        dist[:, np.arange(n), np.arange(n)] = np.inf
        order = np.argsort(dist, axis=2, kind="stable")[:, :, :k]  # (B, N, m), m = min(k, N)
        m = order.shape[2]
        ep = np.arange(n_episodes)[:, None, None]
        rows = np.arange(n)[None, :, None]
        present = np.isfinite(dist[ep, rows, order])
        out[:, :, :m, :3] = delta[ep, rows, order] * present[..., None]
        out[:, :, :m, 3] = band[ep, order] * present
        out[:, :, :m, 4] = present
        return out.reshape(n_slots, 5 * k)
