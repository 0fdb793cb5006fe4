"""Vectorised one-UAV flights and a learned radio map (SNARM-style), for model-based learners.

:class:`Flights` flies B independent one-UAV episodes of a scenario at once, with the physics
of the env (MODEL §6–§10 with N = 1: the simulator's radio-map arrays, Nakagami fading drawn
fresh every step, every interferer active, τ = 1; the same starts distribution, moves and
truncation at K moves). It is B copies of the one-UAV env in one numpy pass, so a learner can
fly millions of measurement steps in seconds; the random streams are the learner's own
(``numpy.random.default_rng(seed)``), disjoint from the evaluation episodes by construction.

:class:`RadioMapEstimate` keeps running per-(band, point) averages of the measured step cost
``min(R_TH / R, c_max)`` and of the failure indicator; :meth:`RadioMapEstimate.cost` turns them
into the planner's cost array with a prior for points seen rarely or never (a coarse-block
average of what was measured on that band, shrunk towards an optimistic value).

What a smart UAV measures (the realism constraint): only the rate on the band it flew the step
on. ``Flights.step`` returns both bands' rates (the env's info has them too); the learners use
the current band only unless they are told to be an oracle (``measure_both``). The band rule of
the flights is any of :mod:`multiuav.sim.band_rules` (``smart``: the action says keep /
switch; ``blind``: the switch pending after a failure; ``optimal``: the failure-aware oracle,
which reads both bands' rates at the new point, as in the env).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.sim.band_rules import band_rule
from multiuav.sim.core import Simulator
from multiuav.sim.coupling import evaluate

__all__ = ["Flights", "RadioMapEstimate"]


class Flights:
    """B independent one-UAV episodes of one band rule, stepped together.

    Args:
        scenario: the scenario (fixed destination required: the learned map and plan are per
            destination).
        n_flights: B, the number of UAVs flown in parallel (each its own one-UAV world).
        seed: seeds the starts and the fading draws.
        radio_map: an already built radio map (default: the simulator fetches it).
        band_policy: the band rule (default ``smart``); its action space is the env's
            (``smart``: 12 actions, move = a mod 6, switch = a div 6; others: the 6 moves).

    State arrays (B,): ``point`` (flat lattice index), ``band`` (0 sub-6, 1 mmWave),
    ``pending`` (a switch pending for the next step: ``blind`` after a failure), ``t`` (moves
    done in the current episode). Episodes restart at once when they end.
    """

    def __init__(self, scenario: Scenario, n_flights: int = 256, seed: int = 0,
                 radio_map=None, band_policy: str = "smart") -> None:
        if isinstance(n_flights, bool) or not isinstance(n_flights, int) or n_flights < 1:
            raise ValueError(f"n_flights must be an integer >= 1, got {n_flights!r}")
        self.rule = band_rule(band_policy)
        self.band_policy = band_policy
        self.n_actions = 6 * self.rule.switch_actions
        self.sim = sim = Simulator(scenario, 1, band_policy, radio_map=radio_map)
        if sim.fixed_dest is None:
            raise ValueError("Flights needs a scenario with a fixed destination "
                             f"({scenario.name!r} draws one per episode)")
        self.n = n_flights
        self.rng = np.random.default_rng(seed)
        self.dest = sim.fixed_dest
        self.dest_point = int(sim.fixed_dest @ sim._lattice_strides)
        self.next_point = sim._next_point  # (P, 6)
        self.coords = sim._coords  # (P, 3)
        self.n_points = self.next_point.shape[0]
        self.max_moves = sim.max_moves
        self.threshold_bps = sim.threshold_bps
        self.cost_cap = scenario.reward.rate_cost_cap
        self.initial_band = self.rule.initial_band(scenario)
        self._m = (sim.m_los, sim.m_nlos)
        self._rows = np.arange(n_flights)
        self._acted = np.ones(n_flights, dtype=bool)
        self.point = np.zeros(n_flights, dtype=np.intp)
        self.band = np.zeros(n_flights, dtype=np.int64)
        self.pending = np.zeros(n_flights, dtype=bool)
        self.t = np.zeros(n_flights, dtype=np.int64)
        self._restart(np.ones(n_flights, dtype=bool))

    def _restart(self, which: NDArray) -> None:
        k = int(which.sum())
        if k == 0:
            return
        dest = np.repeat(self.dest[None], k, axis=0)
        pos = self.sim.draw_starts(self.rng, dest)
        self.point[which] = pos @ self.sim._lattice_strides
        self.band[which] = self.initial_band
        self.pending[which] = False
        self.t[which] = 0

    def rates(self, point: NDArray, fading: bool = True) -> NDArray:
        """(len(point), 2) instantaneous rates (bit/s) on both bands at the given flat points,
        one fresh fading draw per link (N = 1 physics: every interferer active, τ = 1)."""
        sim = self.sim
        n = len(point)
        g = None
        if fading and sim.scenario.channel.fading:
            cells = sim.radio_map.n_cells
            g = np.stack([self.rng.gamma(m, 1.0 / m, size=(n, cells)) for m in sim.m_los])
            if not np.array_equal(sim.m_los, sim.m_nlos):
                g_nlos = np.stack([self.rng.gamma(m, 1.0 / m, size=(n, cells))
                                   for m in sim.m_nlos])
                los = np.repeat(sim._los_flat[point], sim.n_sectors, axis=-1)  # (n, C)
                g = np.where(los[None], g, g_nlos)
        link = evaluate(sim._interferer_flat[:, point], sim._signal_flat[:, point],
                        sim._serving_flat[:, point], np.zeros(n, dtype=np.int64),
                        np.zeros(n, dtype=bool),  # no UAV "in U" for coupling: each is alone
                        g, sim.noise_mw, sim.bandwidth_hz, full_buffer=False)
        return link.rate_bps

    def step_cost(self, rate: NDArray, band: NDArray) -> tuple[NDArray, NDArray]:
        """Rate cost min(R_TH^b / R, c_max) (MODEL §10 F2, positive) and failure R < R_TH^b."""
        threshold = self.threshold_bps[band]
        cost = np.minimum(threshold / np.maximum(rate, 1e-300), self.cost_cap)
        return cost, rate < threshold

    def step(self, actions: NDArray) -> dict[str, NDArray]:
        """Apply actions (B,) to every flight, in the env's step order (MODEL §10): the switch
        before the move (``smart``: the action's; ``blind``: the pending one), the move, the
        links at the new point (both bands), the rule's band change there (``optimal``), the
        failure on the band flown, the switch pending for the next step.

        Returns (B,) arrays: ``point``, ``band`` and ``pending`` (before), ``action``,
        ``next_point``, ``next_band`` (the band flown), ``next_pending``, ``rates`` (B, 2) at
        the new point, ``cost`` and ``failure`` on the flown band, ``switched``, ``arrived``,
        ``truncated``. Finished flights restart.
        """
        actions = np.asarray(actions, dtype=np.int64)
        if actions.shape != (self.n,):
            raise ValueError(f"actions must have shape ({self.n},), got {actions.shape}")
        if actions.size and (actions.min() < 0 or actions.max() >= self.n_actions):
            raise ValueError(f"actions must be in [0, {self.n_actions}) for band policy "
                             f"{self.band_policy!r}, got {actions.min()}..{actions.max()}")
        move = actions % 6
        request = actions >= 6 if self.rule.switch_actions == 2 else None
        point, band, pending = self.point.copy(), self.band.copy(), self.pending.copy()
        before = self.rule.before_move(self._acted, request, pending)
        switched = np.zeros(self.n, dtype=bool) if before is None else before.copy()
        flown = band ^ switched
        next_point = self.next_point[point, move]
        rates = self.rates(next_point)
        after = self.rule.after_link(rates, flown, self.threshold_bps, self._acted)
        if after is not None:
            flown = flown ^ after
            switched = switched | after
        rate = rates[self._rows, flown]
        cost, failure = self.step_cost(rate, flown)
        next_pending = self.rule.pending_after(failure, pending)
        arrived = next_point == self.dest_point
        self.t += 1
        truncated = ~arrived & (self.t >= self.max_moves)
        self.point, self.band = next_point.copy(), flown.copy()
        self.pending = np.asarray(next_pending, dtype=bool).copy()
        self._restart(arrived | truncated)
        return {"point": point, "band": band, "pending": pending, "action": actions,
                "next_point": next_point, "next_band": flown, "next_pending": next_pending,
                "rates": rates, "cost": cost, "failure": failure, "switched": switched,
                "arrived": arrived, "truncated": truncated}


class RadioMapEstimate:
    """Running per-(band, point) means of the measured rate cost and failure indicator.

    Args:
        shape: the lattice shape (nx, ny, nh); points are flat indices into it.
        cost_cap: c_max (the largest possible rate cost).
    """

    def __init__(self, shape: tuple[int, int, int], cost_cap: float) -> None:
        self.shape = tuple(int(n) for n in shape)
        self.n_points = int(np.prod(self.shape))
        self.cost_cap = float(cost_cap)
        self.count = np.zeros((2, self.n_points))
        self.cost_sum = np.zeros((2, self.n_points))
        self.fail_sum = np.zeros((2, self.n_points))

    def update(self, band: NDArray, point: NDArray, cost: NDArray, failure: NDArray) -> None:
        """Add measurements (arrays of one length) of ``cost`` and ``failure`` at (band, point)."""
        flat = np.asarray(band) * self.n_points + np.asarray(point)
        size = 2 * self.n_points
        self.count += np.bincount(flat, minlength=size).reshape(2, -1)
        self.cost_sum += np.bincount(flat, weights=cost, minlength=size).reshape(2, -1)
        self.fail_sum += np.bincount(flat, weights=np.asarray(failure, dtype=float),
                                     minlength=size).reshape(2, -1)

    def _block_prior(self, total: NDArray, block: int, fallback: NDArray) -> NDArray:
        """(2, P): per band, the measured mean over the block × block × 1 horizontal block
        around each point (the band's overall mean where a block has no measurement)."""
        nx, ny, nh = self.shape
        bx, by = -(-nx // block), -(-ny // block)
        ix = np.arange(nx) // block
        iy = np.arange(ny) // block
        cell = (ix[:, None, None] * by + iy[None, :, None]) * nh + np.arange(nh)[None, None, :]
        cell = cell.reshape(-1)
        out = np.empty((2, self.n_points))
        for b in range(2):
            n = np.bincount(cell, weights=self.count[b], minlength=bx * by * nh)
            s = np.bincount(cell, weights=total[b], minlength=bx * by * nh)
            mean = np.where(n > 0, s / np.maximum(n, 1), fallback[b])
            out[b] = mean[cell]
        return out

    def cost(self, prior_weight: float = 1.0, optimism: float = 0.0, block: int = 5,
             failures: bool = False) -> NDArray:
        """(2, P) estimated mean rate cost (or failure probability with ``failures``).

        The estimate at (b, p) is (Σ measured + w·prior) / (n + w): the prior is the block mean
        of the band (:meth:`_block_prior`) times ``1 − optimism`` (``optimism`` ∈ [0, 1]: 0 =
        no optimism, 1 = unvisited points look free, which sends the plan to explore them).
        """
        if prior_weight < 0 or not 0 <= optimism <= 1 or block < 1:
            raise ValueError(f"need prior_weight >= 0, optimism in [0, 1], block >= 1; got "
                             f"{prior_weight!r}, {optimism!r}, {block!r}")
        total = self.fail_sum if failures else self.cost_sum
        seen = self.count.sum(axis=1)
        default = 1.0 if failures else self.cost_cap
        fallback = np.where(seen > 0, total.sum(axis=1) / np.maximum(seen, 1), default)
        prior = self._block_prior(total, block, fallback) * (1.0 - optimism)
        return (total + prior_weight * prior) / np.maximum(self.count + prior_weight, 1e-12)
