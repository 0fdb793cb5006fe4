"""The one-UAV decision problem as one public object (MODEL §9–§10): the lattice and its move
model, the action codec, the start region and the per-point link tables of the radio map.

Everything that steps, plans or learns on the lattice reads it from here: the simulator, the
exact optima and their evaluation, the scripted policies and the learners. Nothing outside
:mod:`multiuav.sim` needs the simulator's private state.

* :class:`Lattice`: the flat lattice index ``p = (ix · n_y + iy) · n_h + ih``, the coordinates
  of every point, and the point after each of the six moves (blocked moves stay).
* :class:`ActionCodec`: action ↔ (move, switch). ``smart``: 12 actions, move = a mod 6,
  switch = a div 6; other band rules: the 6 moves. The only code that knows the layout
  (the env's Gymnasium space wraps it, :class:`multiuav.envs.codec.ActionCodec`).
* :class:`LinkTables`: the large-scale part of every link per (band, point) — serving cell,
  serving RSRP, interferer powers (the scenario's interference scope), LoS — and the per-band
  constants (noise, bandwidth, threshold, Nakagami m): what the exact step costs and a learner's
  radio physics read.
* :class:`DecisionProblem`: one UAV's problem — lattice, actions, band rule, horizon K, initial
  band, destination — with the start region of MODEL §9 and the deterministic transition of a
  move and a switch request.

>>> import multiuav
>>> from multiuav.sim.problem import DecisionProblem
>>> problem = DecisionProblem(multiuav.get_scenario("tiny"), "smart")
>>> problem.actions.n, problem.lattice.shape, problem.max_moves
(12, (41, 41, 7), 60)
>>> move, switch = problem.actions.decode(problem.actions.all())
>>> int(move[7]), bool(switch[7])
(1, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.sim.band_rules import BandRule, band_rule, switch_band

__all__ = ["MOVES", "ActionCodec", "DecisionProblem", "Lattice", "LinkTables"]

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

    @classmethod
    def of(cls, band_policy: str) -> ActionCodec:
        """The codec of a registered band rule."""
        return cls(band_rule(band_policy).switch_actions)

    def all(self) -> NDArray:
        """(n,) every action, in order."""
        return np.arange(self.n)

    def decode(self, actions) -> tuple[NDArray, NDArray]:
        """actions (…) ints → moves (…) in 0..5 and switch requests (…) bool."""
        actions = np.asarray(actions)
        return actions % N_MOVES, actions >= N_MOVES

    def move(self, actions) -> NDArray:
        """The move of each action."""
        return np.asarray(actions) % N_MOVES

    def switch(self, actions) -> NDArray:
        """The switch request of each action (bool)."""
        return np.asarray(actions) >= N_MOVES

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

    def step(self, point, move) -> NDArray:
        """The flat point after ``move`` (0..5) from ``point`` (arrays broadcast)."""
        return self.next_point[point, move]

    def neighbours(self, point) -> NDArray:
        """(…, 6) the flat point after each move."""
        return self.next_point[point]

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

    @property
    def same_m(self) -> bool:
        """Whether every band's m is the same for LoS and NLoS links."""
        return bool(np.array_equal(self.m_los, self.m_nlos))

    def los_of_cells(self, point) -> NDArray:
        """(…, C) bool: LoS of the link from each cell's DU to the flat ``point``."""
        return np.repeat(np.take(self.los, point, axis=0), self.n_sectors, axis=-1)


class DecisionProblem:
    """One UAV's decision problem on a scenario (MODEL §9–§10, §14).

    Args:
        scenario: the scenario.
        band_policy: a registered band rule (its action layout and planning view).
        destination: a lattice index (3,) or flat index; default the scenario's fixed
            destination (None when the scenario draws one per episode).

    Attributes: ``lattice`` (:class:`Lattice`), ``actions`` (:class:`ActionCodec`), ``rule``
    (:class:`~multiuav.sim.band_rules.BandRule`), ``max_moves`` (K), ``initial_band`` (index),
    ``dest`` (3,) / ``dest_point`` (flat) or None.
    """

    def __init__(self, scenario: Scenario, band_policy: str = "smart", destination=None):
        self.scenario = scenario
        self.rule: BandRule = band_rule(band_policy)
        self.band_policy = band_policy
        self.lattice = Lattice.of(scenario)
        self.actions = ActionCodec(self.rule.switch_actions)
        self.max_moves = scenario.episode.max_moves
        self.initial_band = self.rule.initial_band(scenario)
        if destination is None and scenario.episode.destination_m is not None:
            destination = self.index_of_metres(scenario.episode.destination_m)
        self.dest = self.dest_point = None
        if destination is not None:
            d = np.asarray(destination)
            self.dest = (self.lattice.coords[int(d)] if d.ndim == 0 else d.astype(np.int64))
            self.dest_point = int(self.lattice.flat(self.dest))

    def index_of_metres(self, point_m) -> NDArray:
        """(3,) lattice index of a point in metres; ValueError if it is off the lattice."""
        lat = self.lattice
        rel = (np.asarray(point_m, dtype=float) - lat.origin_m) / lat.step_m
        idx = np.rint(rel).astype(np.int64)
        if (np.abs(rel - idx) > 1e-6).any() or (idx < 0).any() or (idx >= lat.shape).any():
            raise ValueError(f"point {tuple(np.asarray(point_m).tolist())} m is not on the "
                             f"lattice of scenario {self.scenario.name!r}")
        return idx

    def _dest_index(self, dest) -> NDArray:
        if dest is None:
            if self.dest is None:
                raise ValueError(f"scenario {self.scenario.name!r} draws a destination per "
                                 "episode; give one")
            return self.dest
        d = np.asarray(dest)
        return self.lattice.coords[int(d)] if d.ndim == 0 else d

    def start_points(self, dest=None) -> NDArray:
        """Flat indices of every lattice point a start can be drawn at (MODEL §9) for ``dest``
        (lattice index (3,) or flat index; default the problem's destination)."""
        ep = self.scenario.episode
        d = self._dest_index(dest)
        manhattan = self.lattice.manhattan_m(np.arange(self.lattice.n_points), d)
        ok = (manhattan >= ep.start_min_manhattan_m - 1e-9) & (
            manhattan <= ep.start_max_manhattan_m + 1e-9)
        return np.flatnonzero(ok)

    def transition(self, point, band, action) -> tuple[NDArray, NDArray, NDArray]:
        """The deterministic part of a step (MODEL §10 order): the switch the action requests
        (only where the rule's action has one), then the move. Returns the next flat point, the
        band after the switch and the switch flags (a rule's pending switch or its choice after
        the move is its own: :mod:`multiuav.sim.band_rules`)."""
        move, switch = self.actions.decode(action)
        switched = switch & self.actions.with_switch
        return (self.lattice.next_point[point, move], switch_band(np.asarray(band), switched),
                switched)

    def initial_bands(self, n: int) -> NDArray:
        """(n,) the initial band index."""
        return np.full(n, self.initial_band, dtype=np.int64)

