"""``optimal``: the failure-aware oracle (MODEL §10, A14) on the links at the new position.

Planning view (MODEL §14): model state = the band the UAV arrives on; at the new point the
oracle keeps it with probability P(keep) (from both bands' rate distributions there) and pays
the rate cost of the band it picks; the step fails when both bands fail. Value iteration over
that expectation (:func:`~multiuav.sim.planners.plan_oracle`): a lower bound on failures for
every policy that flies the same trajectory.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.sim.band_rules.base import (
    BandRule,
    ExpectedCosts,
    PlanObjective,
    PlanSolution,
    StepOutcomes,
    after_link_outcomes,
    other_band,
)
from multiuav.sim.planners import plan_oracle


def oracle_band(rates_bps: NDArray, band: NDArray, threshold_bps: NDArray,
                acted: NDArray) -> NDArray:
    """The ``optimal`` policy's band (MODEL §10, A14): the failure-aware oracle.

    Keep the current band if its rate meets its threshold, else take the other band if that one
    meets its threshold, else the band with the higher R / R_TH (a tie keeps the current band).

    Args:
        rates_bps: (N, 2) each UAV's instantaneous rate on each band at its new position, the
            other UAVs' bands held fixed (``LinkEvaluation.rate_bps``).
        band: (N,) current band (0 sub-6, 1 mmWave).  threshold_bps: (2,) R_TH per band.
        acted: (N,) bool, UAVs that moved this step (the others keep their band).
    Returns:
        (N,) int, the band each UAV transmits on this step.
    """
    uav = np.arange(len(band))
    other = other_band(band)
    r_cur, r_oth = rates_bps[uav, band], rates_bps[uav, other]
    t_cur, t_oth = threshold_bps[band], threshold_bps[other]
    # R_o / T_o > R_b / T_b, cross-multiplied (thresholds are > 0) so R = 0 needs no division.
    switch = acted & (r_cur < t_cur) & ((r_oth >= t_oth) | (r_oth * t_cur > r_cur * t_oth))
    return np.where(switch, other, band)


class Optimal(BandRule):
    """The failure-aware oracle of :func:`oracle_band`, on the links at the new position."""

    name = "optimal"
    plannable = True

    def after_link(self, rates_bps, band, threshold_bps, acted):
        return oracle_band(rates_bps, band, threshold_bps, acted) != band

    def expected_costs(self, costs) -> ExpectedCosts:
        both = np.asarray(costs.both_fail)
        return ExpectedCosts(rate=np.asarray(costs.oracle_rate_cost),
                             fail=np.broadcast_to(both, (2, both.size)),
                             switch=np.asarray(costs.oracle_switch()))

    statistic = "switch"

    def plan(self, next_point, dest_point, costs, objective: PlanObjective, horizon=None):
        if horizon is not None:
            raise NotImplementedError("a time-indexed oracle plan is not implemented")
        step = objective.step_weight * costs.term(objective) + objective.switch_cost * costs.switch
        sol = plan_oracle(next_point, dest_point, step, 1.0 - costs.switch, objective.time_cost)
        return PlanSolution(np.asarray(sol.value), np.asarray(sol.action), sol.iterations,
                            sol.residual)

    def outcomes(self, next_point, point, state, action, costs) -> StepOutcomes:
        return after_link_outcomes(next_point, point, state, action, costs)
