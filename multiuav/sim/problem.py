"""The one-UAV decision problem as one public object (MODEL §9–§10): the lattice and its move
model, the action codec, the start region and the per-point link tables of the radio map.

Everything that steps, plans or learns on the lattice reads it from here: the simulator, the
exact optima and their evaluation, the scripted policies and the learners. Nothing outside
:mod:`multiuav.sim` needs the simulator's private state.

* :class:`~multiuav.sim.lattice.Lattice`: the flat lattice and the move model;
  :class:`~multiuav.sim.lattice.ActionCodec`: action ↔ (move, switch), the only code that knows
  the layout; :class:`~multiuav.sim.lattice.LinkTables`: the large-scale part of every link per
  (band, point) and the per-band constants, what the exact step costs and a learner's radio
  physics read (:mod:`multiuav.sim.lattice`);
* the band rule (:mod:`multiuav.sim.band_rules`): its env behaviour and its planning view;
* :class:`DecisionProblem`: one UAV's problem — lattice, actions, band rule, horizon K, initial
  band, destination — with the start region of MODEL §9.

>>> import multiuav
>>> from multiuav.sim.problem import DecisionProblem
>>> problem = DecisionProblem(multiuav.get_scenario("tiny"), "smart")
>>> problem.actions.n, problem.lattice.shape, problem.max_moves
(12, (41, 41, 3), 60)
>>> move, switch = problem.actions.decode(problem.actions.all())
>>> int(move[7]), bool(switch[7])
(1, True)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.sim.band_rules import BandRule, band_rule
from multiuav.sim.lattice import ActionCodec, Lattice

__all__ = ["DecisionProblem"]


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
            raise ValueError("positions are not lattice points of the scenario area: "
                             f"{tuple(np.asarray(point_m).tolist())} m")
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
