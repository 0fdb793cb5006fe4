"""B one-UAV flights of a band rule through the simulator, for the model-based learner.

:class:`Flights` is a fresh-fading batch of :class:`multiuav.sim.core.Simulator` (one UAV per
episode, ``Simulator.batch_state(B, fading_rng=...)``): the env's own step (MODEL §6–§10 with
N = 1), with every step's fading drawn as it is needed and finished episodes restarted at once
from the start distribution (``Simulator.restart_episodes``). The random streams are the
learner's own (its seed), disjoint from the evaluation episodes by construction.

What a UAV measures is the rate of the band it flew the step on; the step also reports both
bands' rates at the new point (the env's info has them too), which the failure-aware oracle
reads, as in the env.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.sim.core import Simulator
from multiuav.sim.reward import REWARD_TERMS

__all__ = ["Flights"]

_RATE = REWARD_TERMS.index("rate")


class Flights:
    """B independent one-UAV episodes of one band rule, stepped together.

    Args:
        scenario: the scenario (fixed destination required: the learned map and plan are per
            destination).
        n_flights: B, the number of UAVs flown in parallel (each its own one-UAV world).
        seed: seeds the starts and the fading draws.
        radio_map: an already built radio map (default: the simulator fetches it).
        band_policy: the band rule (default ``smart``); its action space is the env's.

    ``problem`` is the decision problem (lattice, actions, rule, destination). State arrays
    (B,): ``point`` (flat lattice index), ``band``, ``pending`` (a switch pending for the next
    step: ``blind`` after a failure), ``t`` (moves done in the current episode).
    """

    def __init__(self, scenario: Scenario, n_flights: int = 256, seed: int = 0,
                 radio_map=None, band_policy: str = "smart") -> None:
        if isinstance(n_flights, bool) or not isinstance(n_flights, int) or n_flights < 1:
            raise ValueError(f"n_flights must be an integer >= 1, got {n_flights!r}")
        self.sim = sim = Simulator(scenario, 1, band_policy, radio_map=radio_map)
        self.problem = problem = sim.problem
        if problem.dest_point is None:
            raise ValueError("Flights needs a scenario with a fixed destination "
                             f"({scenario.name!r} draws one per episode)")
        self.n = n_flights
        starts, fading = np.random.SeedSequence(seed).spawn(2)
        self.rng = np.random.default_rng(starts)
        self.state = sim.batch_state(n_flights, fading_rng=np.random.default_rng(fading))
        self._all = np.arange(n_flights)
        sim.restart_episodes(self.state, self._all, self.rng)

    @property
    def point(self) -> NDArray:
        return self.state.point

    @property
    def band(self) -> NDArray:
        return self.state.band

    @property
    def pending(self) -> NDArray:
        return self.state.pending_switch

    @property
    def t(self) -> NDArray:
        return self.state.t

    def step(self, actions: NDArray) -> dict[str, NDArray]:
        """Apply actions (B,) to every flight: one env step (MODEL §10 order). Finished
        flights restart.

        Returns (B,) arrays: ``point``, ``band`` and ``pending`` (before), ``action``,
        ``next_point``, ``next_band`` (the band flown), ``next_pending``, ``rates`` (B, 2) at
        the new point, ``cost`` (the rate cost min(R_TH / R, c_max)) and ``failure`` on the
        flown band, ``switched``, ``arrived``, ``truncated``.
        """
        actions = self.problem.actions.check(actions, "actions")
        if actions.shape != (self.n,):
            raise ValueError(f"actions must have shape ({self.n},), got {actions.shape}")
        state = self.state
        before = {"point": state.point, "band": state.band, "pending": state.pending_switch}
        move, switch = self.problem.actions.decode(actions)
        result = self.sim.step_batch(state, move, switch if self.problem.actions.with_switch
                                     else None)
        out = {**before, "action": actions, "next_point": state.point,
               "next_band": state.band, "next_pending": state.pending_switch,
               "rates": result.rates_bps, "cost": -result.terms[:, _RATE],
               "failure": result.failure, "switched": result.switched,
               "arrived": result.terminated, "truncated": result.truncated}
        done = np.flatnonzero(~state.flying)
        if done.size:
            self.sim.restart_episodes(state, done, self.rng)
        return out
