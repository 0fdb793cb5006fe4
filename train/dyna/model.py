"""The learner's model of its band rule's one-UAV MDP: the learned radio map as the rule's
expected costs, the plan on them (the rule's own planner), each action's model return (the
Q-learning targets) and the model's step (for rollouts of the network in the model).

Everything the rule does is read from its planning view (:mod:`multiuav.sim.band_rules`):
the model state (the band; blind: band + 2 · pending), the expected-cost form, the planner
and the exact step outcomes. For the stochastic rules (blind's pending flag, the oracle's
band) the model return of an action is the expectation over the rule's outcomes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.sim.band_rules import ExpectedCosts, plan_objective
from multiuav.sim.problem import DecisionProblem
from multiuav.sim.reward import REWARD_TERMS, reward_weights
from train.dyna.config import DynaConfig
from train.dyna.radio_map import RadioMapEstimate

__all__ = ["LearnedModel", "expected_reward", "learned_costs"]

_COLUMN = {term: j for j, term in enumerate(REWARD_TERMS)}


def learned_costs(rule, config, radio: RadioMapEstimate) -> ExpectedCosts:
    """A band rule's expected costs of a learned map (``config``'s prior for rarely seen
    points); they do not depend on the destination."""
    rate = radio.cost(config.prior_weight, config.optimism, config.prior_block)
    stat = radio.cost(config.prior_weight, config.optimism, config.prior_block, failures=True)
    return rule.learned_costs(rate, stat)


def expected_reward(weights: NDArray, progress_steps, arrived, switched, rate_cost) -> NDArray:
    """The env's reward (MODEL §10; ``weights`` in :data:`REWARD_TERMS` order, shaping
    included) of steps that make ``progress_steps`` lattice steps towards the destination,
    arrive or not, switch (a probability allowed) and pay ``rate_cost`` (an expected one
    allowed): the expected reward of each."""
    rate_cost = np.asarray(rate_cost)
    terms = np.empty((len(rate_cost), len(REWARD_TERMS)))
    terms[:, _COLUMN["time"]] = -1.0
    terms[:, _COLUMN["rate"]] = -rate_cost
    terms[:, _COLUMN["switch"]] = -np.asarray(switched, dtype=float)
    terms[:, _COLUMN["progress"]] = progress_steps
    terms[:, _COLUMN["arrival"]] = arrived
    return terms @ weights


class LearnedModel:
    """The learned map, its plan and the model returns of a band rule on one decision problem.

    Attributes after :meth:`replan`: ``costs`` (:class:`~multiuav.sim.band_rules.
    ExpectedCosts` of the learned map), ``plan`` and ``value`` ((S, P) the plan's actions and
    cost to go in the rule's model-state layout), ``plan_return`` ((S, P) the env's return of
    following the plan to the destination: −cost plus the progress potential and the arrival
    bonus still to come, γ = 1).
    """

    def __init__(self, problem: DecisionProblem, config: DynaConfig, reward) -> None:
        self.problem, self.rule, self.config = problem, problem.rule, config
        self.reward = reward
        self.objective = plan_objective(reward, "reward")
        self.weights = reward_weights(reward)
        self.n_states = self.rule.n_model_states
        self.n_actions = problem.actions.n
        self.start_state = int(self.rule.model_state(problem.initial_band, False))
        lattice = problem.lattice
        dest = lattice.coords[problem.dest_point]
        self.distance = np.abs(lattice.coords - dest).sum(axis=1)  # lattice Manhattan (F4)
        self.threshold_bps = np.array(problem.scenario.threshold_bps)
        self.costs: ExpectedCosts | None = None
        self.plan = self.value = self.plan_return = None

    # ------------------------------------------------------------------ the learned map
    def measure(self, radio: RadioMapEstimate, step: dict) -> None:
        """Add one flight step's measurements (the rule's reading of the band flown, or of
        both bands' rates for the oracle) to the map."""
        for band, point, cost, stat in self.rule.measurements(
                step["rates"], step["next_point"], step["next_band"], self.threshold_bps,
                self.reward.rate_cost_cap):
            radio.update(band, point, cost, stat)

    def map_costs(self, radio: RadioMapEstimate) -> ExpectedCosts:
        """The rule's expected costs of the learned map (:func:`learned_costs`)."""
        return learned_costs(self.rule, self.config, radio)

    def replan(self, radio: RadioMapEstimate, costs: ExpectedCosts | None = None,
               graph: bool = False) -> None:
        """The rule's plan on the learned map (:meth:`map_costs`, or ``costs`` already taken
        from it: models of one map for several destinations share them). ``graph``: the
        ``smart`` plan by Dijkstra (:func:`~multiuav.sim.planners.plan_smart_graph`, ~10x
        faster on the paper lattice) instead of the rule's sweeps."""
        self.costs = self.map_costs(radio) if costs is None else costs
        if graph and self.rule.name != "smart":
            raise ValueError(f"the graph planner plans the smart rule, not {self.rule.name!r}")
        sol = self.rule.plan(self.problem.lattice.next_point, self.problem.dest_point,
                             self.costs, self.objective, **({"method": "graph"} if graph else {}))
        self.plan, self.value = np.asarray(sol.action, dtype=np.int64), np.asarray(sol.value)
        arrive = np.arange(self.problem.lattice.n_points) != self.problem.dest_point
        self.plan_return = (-self.value + self.reward.progress * self.distance
                            + self.reward.arrival * arrive)

    # ------------------------------------------------------------------ model returns
    def reward_of(self, point, next_point, switched, rate_cost) -> NDArray:
        """The env's reward (MODEL §10 with the config's F4 / F5 weights) of the given steps
        (``switched`` may be a switch probability, ``rate_cost`` an expected one: the expected
        reward)."""
        return expected_reward(self.weights, self.distance[point] - self.distance[next_point],
                               next_point == self.problem.dest_point, switched, rate_cost)

    def targets(self, point: NDArray, state: NDArray) -> NDArray:
        """(n, n_actions) model return of every action from each (point, model state): the
        action's step on the learned map (the env's reward with the learned costs, in
        expectation over the rule's outcomes), then the plan's return to the destination."""
        n, a = len(point), self.n_actions
        out = self.rule.outcomes(self.problem.lattice.next_point, np.repeat(point, a),
                                 np.repeat(state, a), np.tile(np.arange(a), n), self.costs)
        reward = self.reward_of(np.repeat(point, a), out.next_point, out.switch, out.rate)
        ahead = (out.prob * self.plan_return[out.next_state, out.next_point[:, None]]).sum(1)
        return (reward + ahead).reshape(n, a)

    def step(self, point: NDArray, state: NDArray, action: NDArray,
             rng: np.random.Generator) -> tuple[NDArray, NDArray]:
        """The next (point, model state) of each (point, state) under ``action`` in the learned
        model (moves and switch requests deterministic; the rule's random outcome drawn)."""
        out = self.rule.outcomes(self.problem.lattice.next_point, point, state, action,
                                 self.costs)
        return out.next_point, out.sample(rng)
