"""The band-rule interface: a rule's env behaviour and its planning view (MODEL §10, §14).

A band rule is one class. Its **env behaviour** acts at three points of a step (MODEL §10
order): :meth:`BandRule.before_move` (the switch applied before the move), :meth:`BandRule.
after_link` (the band change once the links at the new positions are known) and
:meth:`BandRule.pending_after` (the switch pending for the next step). Its **planning view** is
the one-UAV MDP of the rule on per-(band, point) expected costs (exact ones from
:mod:`multiuav.optimum.costs`, or a learner's estimates): the model state of a UAV at a point,
the expected-cost form of the rule, its planner, its step outcomes (the exact transition of the
model state) and what one measured step says about the costs. The exact optimum, its exact
evaluation, the optimum's policy and the model-based learner read all of it from the rule.

A rule without a planning view (``max_rate``, ``first_fit``, the one-band rules) raises
``NotImplementedError`` naming it where a plan is asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from multiuav.config import BAND_NAMES, N_BANDS, Scenario
from multiuav.sim.planners import PlanSolution, plan_outcomes
from multiuav.sim.reward import rate_cost

__all__ = ["FAILURE_SWITCH_COST", "FAILURE_TRAVEL_COST", "OBJECTIVES", "BandRule",
           "ExpectedCosts", "PlanObjective", "PlanSolution", "StepOutcomes", "after_link_outcomes",
           "other_band",
           "plan_objective", "rate_cost", "switch_band"]

# The only band arithmetic of the simulator: with two bands (indices 0, 1) a switch toggles.
if N_BANDS != 2:
    raise RuntimeError(f"band switches are defined for two bands, not {N_BANDS}")

#: The objectives an exact optimum minimises (:func:`plan_objective`).
OBJECTIVES = ("reward", "failures")
#: ``failures`` objective: the cost of a move and of a switch beside the expected failures, so
#: that among equal-failure paths the shortest (then the one with fewer switches) wins.
FAILURE_TRAVEL_COST = 1e-3
FAILURE_SWITCH_COST = 1e-3


def other_band(band: NDArray) -> NDArray:
    """The band a switch leads to (the model has two bands: sub-6 <-> mmWave)."""
    return 1 - band


def switch_band(band: NDArray, switched: NDArray) -> NDArray:
    """(S,) the band after switching the UAVs where ``switched`` (S,) bool is set (a toggle of
    the band index, the hot path's one XOR)."""
    return band ^ switched


@dataclass(frozen=True)
class ExpectedCosts:
    """Per-(band, point) expected costs of one step in a rule's form, (2, P) arrays.

    ``rate``: the expected rate cost min(R_TH / R, c_max) of a step that arrives at p on band b
    (the oracle: arriving on b, the cost of the band it picks); ``fail``: the probability that
    the step is a radio failure (the oracle: both bands fail); ``switch``: the probability that
    the rule switches after the move, arriving on b (the oracle), else None.
    """

    rate: NDArray
    fail: NDArray
    switch: NDArray | None = None

    def term(self, objective: PlanObjective) -> NDArray:
        """The array the objective charges per step: the rate cost or the failure probability."""
        return self.rate if objective.step_term == "rate" else self.fail


@dataclass(frozen=True)
class PlanObjective:
    """What a plan minimises per move: ``time_cost`` + ``step_weight`` · (the step's expected
    ``step_term``: ``"rate"`` cost or ``"fail"`` probability) + ``switch_cost`` · switches."""

    time_cost: float
    step_weight: float
    switch_cost: float
    step_term: str = "rate"


def plan_objective(reward, objective: str = "reward") -> PlanObjective:
    """The :class:`PlanObjective` of ``objective`` in :data:`OBJECTIVES` for a scenario's
    ``RewardConfig``: ``reward`` (the paper's λ1 + λ2 · rate cost + λ3 · switch) or
    ``failures`` (expected failures + :data:`FAILURE_TRAVEL_COST` per move +
    :data:`FAILURE_SWITCH_COST` per switch)."""
    if objective == "reward":
        return PlanObjective(float(reward.time), float(reward.rate), float(reward.switch), "rate")
    if objective == "failures":
        return PlanObjective(FAILURE_TRAVEL_COST, 1.0, FAILURE_SWITCH_COST, "fail")
    raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")


@dataclass(frozen=True)
class StepOutcomes:
    """The exact one-step model of (point, state, action) triples, (n,) or (n, k) arrays:
    ``next_point`` (n,), ``rate`` / ``fail`` / ``switch`` (n,) the step's expected rate cost,
    failure probability and switches, ``next_state`` (n, k) the k possible next model states
    with probabilities ``prob`` (n, k) (k = 1 for deterministic rules)."""

    next_point: NDArray
    rate: NDArray
    fail: NDArray
    switch: NDArray
    next_state: NDArray
    prob: NDArray

    def step_cost(self, objective: PlanObjective) -> NDArray:
        """(n,) the objective's expected cost of the step."""
        term = self.rate if objective.step_term == "rate" else self.fail
        return objective.time_cost + objective.step_weight * term \
            + objective.switch_cost * self.switch

    def sample(self, rng: np.random.Generator) -> NDArray:
        """(n,) one next model state per row, drawn with ``prob`` (no draw when k = 1)."""
        if self.next_state.shape[1] == 1:
            return self.next_state[:, 0]
        if self.next_state.shape[1] != 2:
            raise NotImplementedError("sampling supports at most two outcomes")
        second = rng.random(len(self.next_state)) < self.prob[:, 1]
        return np.where(second, self.next_state[:, 1], self.next_state[:, 0])


def after_link_outcomes(next_point: NDArray, point: NDArray, state: NDArray, action: NDArray,
                        costs: ExpectedCosts) -> StepOutcomes:
    """The exact one-step model of a rule that picks the band after the move (the oracle, or
    any rule whose :attr:`BandRule.statistic` is ``"switch"``): the model state is the band it
    arrives on, the action the move; at the new point it keeps the band with probability
    1 − ``costs.switch``, paying the expected rate cost of the band it picks."""
    state = np.asarray(state)
    p2 = next_point[point, action]
    switch = costs.switch[state, p2]
    return StepOutcomes(p2, costs.rate[state, p2], costs.fail[state, p2], switch,
                        np.stack([state, 1 - state], axis=1),
                        np.stack([1.0 - switch, switch], axis=1))


class BandRule:
    """A band policy (the base rule never switches). Arrays are indexed by UAV slot (S,)."""

    name: ClassVar[str]
    #: 2: the agent's action also says keep / switch (Discrete(12)); 1: the move only.
    switch_actions: ClassVar[int] = 1
    #: the paper's state of this policy holds the band (the default observation adds it).
    observes_band: ClassVar[bool] = False
    #: a one-band rule: the band index it starts on and never leaves (None: any band).
    fixed_band: ClassVar[int | None] = None

    # ------------------------------------------------------------------ env behaviour
    def initial_band(self, scenario: Scenario) -> int:
        """The band index every UAV starts on (reset options may override it)."""
        if self.fixed_band is not None:
            return self.fixed_band
        return BAND_NAMES.index(scenario.episode.initial_band)

    def before_move(self, acted: NDArray, switch: NDArray | None,
                    pending: NDArray) -> NDArray | None:
        """(S,) bool, the UAVs that switch band before moving, or None (nobody).

        ``acted``: flying UAVs; ``switch``: the agents' switch requests (or None);
        ``pending``: the switches pending from the last step (:meth:`pending_after`)."""
        return None

    def after_link(self, rates_bps: NDArray, band: NDArray, threshold_bps: NDArray,
                   acted: NDArray) -> NDArray | None:
        """(S,) bool, the UAVs that change band once the links at the new positions are known
        (``rates_bps`` (S, 2), the others' bands held fixed), or None (nobody)."""
        return None

    def pending_after(self, failure: NDArray, pending: NDArray) -> NDArray:
        """The switches pending for the next step, given this step's ``failure`` (S,) bool."""
        return pending

    # ------------------------------------------------------------------ planning view
    #: the rule has a planning view (an exact one-UAV optimum, a model for learners).
    plannable: ClassVar[bool] = False
    #: model states per lattice point: s = band, or band + 2 · pending (:meth:`model_state`).
    n_model_states: ClassVar[int] = 2
    #: observation features that carry the model state, besides the position.
    state_features: ClassVar[tuple[str, ...]] = ("band",)
    #: observation features the rule's exact optimum is flown with (``time``: a time-indexed
    #: plan reads the moves left; blind reads its pending switch from ``rate`` and ``time``).
    optimum_features: ClassVar[tuple[str, ...]] = ("position", "band")
    #: what :meth:`measurements` counts beside the rate cost: ``"fail"`` (the failure
    #: indicator) or ``"switch"`` (the switch indicator of a rule that chooses the band after
    #: the move, from both bands' rates: the oracle).
    statistic: ClassVar[str] = "fail"

    def _no_plan(self):
        return NotImplementedError(f"band rule {self.name!r} has no planning view (exact "
                                   "optimum, model-based learning): plannable rules are those "
                                   "with plannable = True")

    def model_state(self, band, pending=False) -> NDArray:
        """(n,) the model state of UAVs on ``band`` with a switch ``pending``."""
        return np.asarray(band, dtype=np.int64)

    def band_pending(self, state) -> tuple[NDArray, NDArray]:
        """The (band, pending) of model states (the inverse of :meth:`model_state`)."""
        state = np.asarray(state)
        return state % 2, state >= 2

    def expected_costs(self, costs) -> ExpectedCosts:
        """The rule's :class:`ExpectedCosts` from exact one-UAV step costs (a
        :class:`multiuav.optimum.StepCosts`)."""
        raise self._no_plan()

    def learned_costs(self, rate: NDArray, statistic: NDArray) -> ExpectedCosts:
        """The rule's :class:`ExpectedCosts` from estimated per-(band, point) means of the rate
        cost and of its :attr:`statistic` (a learned radio map). A rule that chooses after the
        move learns its switch rate; its failures (both bands failing) are not estimated
        (NaN): the paper's reward needs only the rate cost and the switches."""
        if self.statistic == "switch":
            return ExpectedCosts(rate=rate, fail=np.full_like(rate, np.nan), switch=statistic)
        return ExpectedCosts(rate=rate, fail=statistic)

    def plan(self, next_point: NDArray, dest_point: int, costs: ExpectedCosts,
             objective: PlanObjective, horizon: int | None = None) -> PlanSolution:
        """The optimal plan to the flat point ``dest_point`` on the move table ``next_point``
        (P, 6) (MODEL §14); ``horizon`` = K: arrive within K moves (time-indexed).

        The base planner is value iteration on the rule's own :meth:`outcomes`
        (:func:`~multiuav.sim.planners.plan_outcomes`), so a new rule needs no planner of its
        own; the built-in rules have faster specialised ones."""
        if not self.plannable:
            raise self._no_plan()
        if horizon is not None:
            raise NotImplementedError(f"a time-indexed plan of band rule {self.name!r} is not "
                                      "implemented")
        return plan_outcomes(self, next_point, dest_point, costs, objective)

    def outcomes(self, next_point: NDArray, point: NDArray, state: NDArray, action: NDArray,
                 costs: ExpectedCosts) -> StepOutcomes:
        """The exact one-step model of flat ``point``, model ``state`` and ``action`` (n,)."""
        raise self._no_plan()

    def measurements(self, rates_bps: NDArray, point: NDArray, flown: NDArray,
                     threshold_bps: NDArray, cap: float) -> list[tuple]:
        """What one measured step says about the (band, point) statistics of the plan: a list
        of ``(band, point, rate cost, statistic)`` (n,) arrays — the statistic is the failure
        indicator for rules whose costs need ``fail``, the switch indicator for the oracle.
        ``rates_bps`` (n, 2) at the new ``point``; ``flown`` the band the step was on."""
        rows = np.arange(len(point))
        if self.statistic == "switch":
            # both bands' rates at a point tell what the rule does for *either* band it
            # arrives on: per arrival band, the rate cost of the band it picks and whether it
            # switches
            acted = np.ones(len(point), dtype=bool)
            out = []
            for b in range(N_BANDS):
                arrived_on = np.full(len(point), b, dtype=np.int64)
                switched = self.after_link(rates_bps, arrived_on, threshold_bps, acted)
                chosen = arrived_on if switched is None else arrived_on ^ switched
                cost = rate_cost(rates_bps[rows, chosen], threshold_bps[chosen], cap)
                out.append((arrived_on, point, cost, chosen != b))
            return out
        rate = rates_bps[rows, flown]
        threshold = threshold_bps[flown]
        return [(flown, point, rate_cost(rate, threshold, cap), rate < threshold)]
