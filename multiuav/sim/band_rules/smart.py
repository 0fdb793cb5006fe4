"""``smart``: the agent chooses the move and whether to switch band first (the paper's method).

Planning view (MODEL §14): model state = the band; a step is deterministic (the switch, then
the move), so the plan is a shortest path over (point, band) (:func:`~multiuav.sim.planners.
plan_smart`), time-indexed when it must arrive within K moves.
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
from multiuav.sim.lattice import ActionCodec
from multiuav.sim.planners import plan_smart, plan_smart_graph


class Smart(BandRule):
    """The agent chooses the move and whether to switch band first (the paper's method)."""

    name = "smart"
    switch_actions = 2
    observes_band = True
    plannable = True
    optimum_features = ("position", "band", "time")  # time: read by a time-indexed plan

    def before_move(self, acted, switch, pending):
        return None if switch is None else acted & switch

    def expected_costs(self, costs) -> ExpectedCosts:
        return ExpectedCosts(rate=np.asarray(costs.c_rate), fail=np.asarray(costs.p_fail))

    def plan(self, next_point, dest_point, costs, objective: PlanObjective, horizon=None,
             method: str = "sweeps"):
        """The base planner's contract; ``method`` ``"graph"``: the stationary plan by
        Dijkstra (:func:`~multiuav.sim.planners.plan_smart_graph`, scipy, ~10x faster on the
        paper lattice, the sweeps' values to rounding) instead of the sweeps."""
        args = (next_point, dest_point, objective.step_weight * costs.term(objective),
                objective.time_cost, objective.switch_cost)
        if method == "graph":
            if horizon is not None:
                raise ValueError("the graph planner plans the stationary problem (no horizon)")
            sol = plan_smart_graph(*args)
        elif method == "sweeps":
            sol = plan_smart(*args, horizon=horizon)
        else:
            raise ValueError(f"method must be 'sweeps' or 'graph', got {method!r}")
        return PlanSolution(np.asarray(sol.value), np.asarray(sol.action), sol.iterations)

    def outcomes(self, next_point, point, state, action, costs) -> StepOutcomes:
        move, switch = ActionCodec(self.switch_actions).decode(action)
        band = np.asarray(state) ^ switch
        p2 = next_point[point, move]
        return StepOutcomes(p2, costs.rate[band, p2], costs.fail[band, p2],
                            switch.astype(float), band[:, None], np.ones((len(p2), 1)))
