"""``blind``: switch band for the next step after a failure (the paper's reactive baseline).

Planning view (MODEL §14): model state s = band + 2 · pending (the last step failed, so the
band switches before this move); the next pending flag is a Bernoulli(P(failure)) draw of the
band flown at the new point. Value iteration over that expectation
(:func:`~multiuav.sim.planners.plan_blind`); the policy sees the position only in the paper, so
this optimum is a lower bound on every blind policy.
"""

from __future__ import annotations

import numpy as np

from multiuav.sim.band_rules.base import (
    BandRule,
    ExpectedCosts,
    PlanObjective,
    PlanSolution,
    StepOutcomes,
)
from multiuav.sim.planners import plan_blind


def _states(array) -> np.ndarray:
    """The planner's (2, 2, P) [band, pending, p] layout as (4, P) [band + 2 · pending, p]."""
    return np.asarray(array).transpose(1, 0, 2).reshape(4, -1)


class Blind(BandRule):
    """Switch band for the next step after a failure (the paper's reactive baseline)."""

    name = "blind"
    plannable = True
    n_model_states = 4
    state_features = ("band", "pending")
    optimum_features = ("position", "band", "rate", "time")

    def before_move(self, acted, switch, pending):
        return acted & pending

    def pending_after(self, failure, pending):
        return failure

    def model_state(self, band, pending=False):
        return np.asarray(band, dtype=np.int64) + 2 * np.asarray(pending, dtype=np.int64)

    def expected_costs(self, costs) -> ExpectedCosts:
        return ExpectedCosts(rate=np.asarray(costs.c_rate), fail=np.asarray(costs.p_fail))

    def plan(self, next_point, dest_point, costs, objective: PlanObjective, horizon=None):
        if horizon is not None:
            raise NotImplementedError("a time-indexed blind plan is not implemented")
        sol = plan_blind(next_point, dest_point, objective.step_weight * costs.term(objective),
                         costs.fail, objective.time_cost, objective.switch_cost)
        return PlanSolution(_states(sol.value), _states(sol.action), sol.iterations,
                            sol.residual)

    def outcomes(self, next_point, point, state, action, costs) -> StepOutcomes:
        band, pending = self.band_pending(state)
        flown = band ^ pending
        p2 = next_point[point, action]
        fail = costs.fail[flown, p2]
        return StepOutcomes(p2, costs.rate[flown, p2], fail, pending.astype(float),
                            np.stack([flown, flown + 2], axis=1),
                            np.stack([1.0 - fail, fail], axis=1))
