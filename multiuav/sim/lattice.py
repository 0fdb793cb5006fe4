"""The lattice of MODEL §9 and its move model, the action codec, and the per-point link tables
of a radio map: the pieces of the decision problem that know no band rule
(:mod:`multiuav.sim.problem` puts them together with one).

* :class:`Lattice`: the flat lattice index ``p = (ix · n_y + iy) · n_h + ih``, the coordinates
  of every point, and the point after each of the six moves (blocked moves stay).
* :class:`ActionCodec`: action ↔ (move, switch). ``smart``: 12 actions, move = a mod 6,
  switch = a div 6; other band rules: the 6 moves. The only code that knows the layout
  (the env's Gymnasium space wraps it, :class:`multiuav.envs.codec.ActionCodec`).
* :class:`LinkTables`: the large-scale part of every link per (band, point) — serving cell,
  serving RSRP, interferer powers (the scenario's interference scope), LoS — and the per-band
  constants (noise, bandwidth, threshold, Nakagami m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario

__all__ = ["MOVES", "N_MOVES", "ActionCodec", "Lattice", "LinkTables"]

#: Lattice steps of the six moves (MODEL §9): 0 +x, 1 −x, 2 +y, 3 −y, 4 up, 5 down.
MOVES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
MOVES.setflags(write=False)
N_MOVES = len(MOVES)


def _read_only(array: NDArray) -> NDArray:
    array.setflags(write=False)
    return array


class ActionCodec:
    """Discrete action ↔ (move, switch request): :data:`N_MOVES` moves × ``switch_actions``.

    Args:
        switch_actions: 1 (the action is the move) or 2 (move + ``N_MOVES`` · switch, the
            ``smart`` layout): a band rule's ``switch_actions``.
    """

    n_moves = N_MOVES

    def __init__(self, switch_actions: int) -> None:
        if switch_actions not in (1, 2):
            raise ValueError(f"switch_actions must be 1 or 2, got {switch_actions!r}")
        self.with_switch = switch_actions == 2
        self.n = N_MOVES * switch_actions

    def all(self) -> NDArray:
        """(n,) every action, in order."""
        return np.arange(self.n)

    def decode(self, actions) -> tuple[NDArray, NDArray]:
        """actions (…) ints → moves (…) in 0..5 and switch requests (…) bool."""
        actions = np.asarray(actions)
        return actions % N_MOVES, actions >= N_MOVES

    def legal(self, blocked_moves) -> NDArray:
        """(…, 6) bool blocked moves → (…, n) bool: the actions whose move is not blocked (the
        ``action_mask`` of the envs; a blocked move is allowed, it only leaves the UAV where
        it is)."""
        ok = ~np.asarray(blocked_moves, dtype=bool)
        return np.concatenate([ok] * (self.n // N_MOVES), axis=-1)

    def move(self, actions) -> NDArray:
        """The move of each action."""
        return np.asarray(actions) % N_MOVES

    def encode(self, move, switch=False):
        """(move, switch) → action; arrays or scalars (a switch is dropped without one)."""
        if np.ndim(move) == 0 and np.ndim(switch) == 0:
            return int(move) + (N_MOVES if (switch and self.with_switch) else 0)
        switch = np.asarray(switch, dtype=bool) & self.with_switch
        return np.asarray(move, dtype=np.int64) + N_MOVES * switch

    def check(self, actions, name: str = "actions") -> NDArray:
        """``actions`` as int64, or ValueError naming the bad value."""
        a = np.asarray(actions)
        if a.size and (not np.issubdtype(a.dtype, np.integer) or a.min() < 0
                       or a.max() >= self.n):
            bad = a.reshape(-1)[0] if not np.issubdtype(a.dtype, np.integer) else (
                a.min() if a.min() < 0 else a.max())
            raise ValueError(f"{name} must be integers in [0, {self.n}), got {bad!r}")
        return a.astype(np.int64, copy=False)


@dataclass(frozen=True, eq=False)
class Lattice:
    """The lattice of MODEL §9 with its move model. Arrays are read-only.

    ``shape`` (n_x, n_y, n_h); ``coords`` (P, 3) lattice indices of every flat index;
    ``next_point`` (P, 6) the flat index after each move (the point itself where the move would
    leave the area or the height band); ``strides`` (3,) so that ``p = idx @ strides``;
    ``step_m`` the pitch δ; ``origin_m`` (3,) the metres of index (0, 0, 0).
    """

    shape: tuple[int, int, int]
    coords: NDArray
    next_point: NDArray
    strides: NDArray
    step_m: float
    origin_m: NDArray

    @classmethod
    def of(cls, scenario: Scenario) -> Lattice:
        """The lattice of a scenario (cached per shape: every simulator shares the arrays)."""
        shape = tuple(int(n) for n in scenario.area.shape)
        coords, table = _move_table(shape)
        origin = _read_only(np.array([0.0, 0.0, scenario.area.h_min_m]))
        return cls(shape, coords, table, _STRIDES[shape], float(scenario.area.step_m), origin)

    @property
    def n_points(self) -> int:
        return self.coords.shape[0]

    def flat(self, idx) -> NDArray:
        """(…, 3) lattice indices → (…,) flat indices."""
        return np.asarray(idx) @ self.strides

    def blocked_moves(self, idx) -> NDArray:
        """(…, 3) lattice indices → (…, 6) bool: the moves that would leave the area or the
        height band (the UAV would stay where it is)."""
        flat = self.flat(idx)
        return self.next_point[flat] == np.asarray(flat)[..., None]

    def to_metres(self, idx) -> NDArray:
        """(…, 3) lattice indices → metres."""
        return np.asarray(idx) * self.step_m + self.origin_m

    def manhattan_m(self, points, dest) -> NDArray:
        """Horizontal Manhattan distance (m) of flat ``points`` to lattice index ``dest`` (3,)."""
        xy = self.coords[np.asarray(points)][..., :2]
        return np.abs(xy - np.asarray(dest)[:2]).sum(axis=-1) * self.step_m


_MOVE_TABLES: dict[tuple[int, int, int], tuple[NDArray, NDArray]] = {}
_STRIDES: dict[tuple[int, int, int], NDArray] = {}


def _move_table(shape: tuple[int, int, int]) -> tuple[NDArray, NDArray]:
    """Lattice coordinates (P, 3) of every flat index and the flat index after each of the six
    moves (P, 6), equal to the start where the move would leave the lattice (MODEL §9)."""
    if shape not in _MOVE_TABLES:
        coords = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1)
        coords = coords.reshape(-1, 3)
        strides = np.array([shape[1] * shape[2], shape[2], 1])
        target = coords[:, None, :] + MOVES[None, :, :]  # (P, 6, 3)
        inside = np.all((target >= 0) & (target < np.array(shape)), axis=-1)
        flat = target @ strides
        own = np.arange(len(coords))[:, None]
        table = np.where(inside, flat, own).astype(np.intp)
        _MOVE_TABLES[shape] = (_read_only(coords), _read_only(table))
        _STRIDES[shape] = _read_only(strides)
    return _MOVE_TABLES[shape]


@dataclass(frozen=True, eq=False)
class LinkTables:
    """The large-scale link of every (band, flat point) of a radio map with one UAV's view of
    the interference (MODEL §7), and the per-band constants. Arrays are read-only.

    ``serving_cell`` (2, P) intp, the cell of highest mean RSRP on each band; ``signal`` (2, P)
    its mean RSRP, mW; ``interferer`` (2, P, C) the mean RSRP of every other cell inside the
    interference scope (0 outside it), mW; ``los`` (P, D) bool, LoS to each DU;
    ``serving_los`` (2, P) bool, LoS to the serving DU; ``noise_mw``, ``bandwidth_hz``,
    ``threshold_bps`` (2,); ``m_los``, ``m_nlos`` (2,) Nakagami m; ``n_sectors``;
    ``rate_cost_cap`` c_max.
    """

    serving_cell: NDArray
    signal: NDArray
    interferer: NDArray
    los: NDArray
    serving_los: NDArray
    noise_mw: NDArray
    bandwidth_hz: NDArray
    threshold_bps: NDArray
    m_los: NDArray
    m_nlos: NDArray
    n_sectors: int
    rate_cost_cap: float

    @property
    def n_cells(self) -> int:
        return self.interferer.shape[-1]

