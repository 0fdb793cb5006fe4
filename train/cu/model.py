"""The CU learner's targets: each action's model return for a UAV among the fleet.

A UAV at point p on band b sees the cell loads (:mod:`multiuav.envs.codec` ``load``: the other
flying UAVs per band and cell). Action a = (move, switch) takes it to (p', b'), served by cell
k = ``serving_cell[b', p']``; with the others where they are, it shares k with
n = 1 + (the others k serves, either band) UAVs. The action's model return is

    r(p, p', switch, c_n(b', p')) + G(b', p')

where c_n is the share-level-n rate cost of the learned map (:class:`~train.cu.maps.
SharedRadioMap`), r the env's reward of that step (MODEL §10, the run's shaping) and G the
return of the one-UAV plan from (b', p') to the destination on the ``experienced`` map (what
UAVs met among the fleet) or on the ``alone`` map (config ``continuation``). For one UAV
(n = 1 always) this is the one-UAV learner's target (:class:`train.dyna.model.LearnedModel`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.sim.problem import DecisionProblem
from train.cu.config import CUConfig
from train.cu.maps import SharedRadioMap
from train.dyna.model import LearnedModel

__all__ = ["CUModel"]


class CUModel:
    """The plan on the CU's map and the model returns of the ``smart`` rule among N UAVs.

    Args:
        problem: the decision problem (a fixed destination).
        config: the run's settings (prior, continuation).
        reward: the scenario's reward config.
        serving_cell: (2, P) the serving cell of each band and point (``LinkTables``).

    Attributes after :meth:`replan`: ``continuation`` (a :class:`LearnedModel` with the plan,
    ``plan_return``), ``level_cost`` (M, 2, P) the share-level rate costs.
    """

    def __init__(self, problem: DecisionProblem, config: CUConfig, reward, serving_cell: NDArray
                 ) -> None:
        if problem.rule.name != "smart":
            raise ValueError(f"the CU learner learns the smart rule; got {problem.rule.name!r}")
        if problem.dest_point is None:
            raise ValueError("the CU learner needs a scenario with a fixed destination "
                             f"({problem.scenario.name!r} draws one per UAV)")
        self.problem, self.config, self.reward = problem, config, reward
        self.continuation = LearnedModel(problem, config, reward)
        self.n_actions = problem.actions.n
        self.serving = np.asarray(serving_cell)
        self.level_cost: NDArray | None = None

    def replan(self, maps: SharedRadioMap) -> None:
        cfg = self.config
        plan_map = maps.experienced if cfg.continuation == "experienced" else maps.level(1)
        self.continuation.replan(plan_map)
        self.level_cost = maps.level_costs(cfg.prior_weight, cfg.optimism, cfg.prior_block)

    @property
    def plan(self) -> NDArray:
        return self.continuation.plan

    def share_of(self, next_band: NDArray, next_point: NDArray, load: NDArray) -> NDArray:
        """(n,) 1 + the other UAVs the cell serving (next_band, next_point) serves (either
        band), from ``load`` (n, 2, C) counts."""
        cell = self.serving[next_band, next_point]
        rows = np.arange(len(cell))
        return 1 + load[rows, 0, cell] + load[rows, 1, cell]

    def targets(self, point: NDArray, band: NDArray, load: NDArray) -> NDArray:
        """(n, n_actions) model return of every action from each (point, band, load counts
        (n, 2, C))."""
        n, a = len(point), self.n_actions
        actions = self.problem.actions
        move, switch = actions.decode(np.arange(a))
        nxt = self.problem.lattice.next_point[np.repeat(point, a), np.tile(move, n)]
        sw = np.tile(switch, n).astype(bool)
        b2 = np.where(sw, 1 - np.repeat(band, a), np.repeat(band, a))
        share = self.share_of(b2, nxt, np.repeat(load, a, axis=0))
        level = np.minimum(share, self.level_cost.shape[0]) - 1
        rate_cost = self.level_cost[level, b2, nxt]
        model = self.continuation
        reward = model.reward_of(np.repeat(point, a), nxt, sw, rate_cost)
        return (reward + model.plan_return[b2, nxt]).reshape(n, a)
