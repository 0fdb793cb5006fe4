"""The CU learner's targets: each action's model return for a UAV among the fleet.

A UAV at point p on band b sees the cell loads (:mod:`multiuav.envs.codec` ``load``: the other
flying UAVs per band and cell). Action a = (move, switch) takes it to (p', b'), served by cell
k = ``serving_cell[b', p']``; with the others where they are, it shares k with
n = 1 + (the others k serves, either band) UAVs. The action's model return is

    r(p, p', switch, c_n(b', p')) + G(b', p')

where c_n is the share-level-n rate cost of the learned map (:class:`~train.cu.maps.
SharedRadioMap`), r the env's reward of that step (MODEL §10, the run's shaping) and G the
return of the one-UAV plan from (b', p') to the UAV's destination on the ``experienced`` map
(what UAVs met among the fleet) or on the ``alone`` map (config ``continuation``). For one UAV
(n = 1 always) this is the one-UAV learner's target (:class:`train.dyna.model.LearnedModel`).

For the ``optimal`` rule (the failure-aware oracle picks the band after the move; the action
is the move) the step at p' is charged with the oracle's expected rate cost and switch
probability at the shares n_b, n_o the UAV meets there on its band and on the other one
(:class:`~train.cu.maps.OracleShareMap`), and the cost to go is the plan's return from the
band it keeps or takes, weighted by the switch probability.

Where the scenario draws a destination per UAV (``paper-multi``) the CU plans for a set of
destinations (the run's training destinations, or an episode's for the rule without its
network): one plan per destination on the same map, and a state's targets use the plan of its
UAV's destination.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.sim.problem import DecisionProblem
from multiuav.sim.reward import reward_weights
from train.cu.config import CUConfig
from train.cu.maps import OracleShareMap, SharedRadioMap
from train.cu.planning import PlanAhead, plan_destination
from train.dyna.model import expected_reward, learned_costs

__all__ = ["CU_RULES", "CUModel"]

#: The band rules the CU learner learns: the agent's switch (``smart``) and the oracle's.
CU_RULES = ("smart", "optimal")


class CUModel:
    """The plans on the CU's map and the model returns of the ``smart`` rule among N UAVs.

    Args:
        problem: the decision problem (its destination, when the scenario has a fixed one).
        config: the run's settings (prior, continuation).
        reward: the scenario's reward config.
        serving_cell: (2, P) the serving cell of each band and point (``LinkTables``).
        destinations: flat lattice points to plan for, where the scenario draws a destination
            per UAV (refused otherwise; more can be added with :meth:`add_destination`). A
            state's destination is its *slot*: the index its destination was given (or
            added) under.

    Attributes: ``dest_points`` (slots,) the destination of every slot (−1 where dropped);
    after :meth:`replan`: ``level_cost`` (M, 2, P) the share-level rate costs. Each live
    slot's plan (its actions and ``plan_return``, :class:`LearnedModel`'s) is kept in one
    stacked array, so the targets of a batch are one gather whatever its destinations.
    """

    def __init__(self, problem: DecisionProblem, config: CUConfig, reward, serving_cell: NDArray,
                 destinations=None) -> None:
        if problem.rule.name not in CU_RULES:
            raise ValueError(f"the CU learner learns the band rules {list(CU_RULES)}; got "
                             f"{problem.rule.name!r}")
        self.smart = problem.rule.name == "smart"
        self._maps = None
        self.problem, self.config, self.reward = problem, config, reward
        self.varying = problem.dest_point is None
        if self.varying and destinations is None:
            raise ValueError(f"scenario {problem.scenario.name!r} draws a destination per "
                             "UAV: give the destinations to plan for")
        if not self.varying and destinations is not None:
            raise ValueError(f"scenario {problem.scenario.name!r} has a fixed destination; "
                             "destinations are for scenarios that draw one per UAV")
        self.n_actions = problem.actions.n
        self.serving = np.asarray(serving_cell)
        self.weights = reward_weights(reward)
        self.level_cost: NDArray | None = None
        n = problem.lattice.n_points
        self._n_points = n
        self._points = np.zeros(0, dtype=np.intp)  # slot -> destination
        self._row_of = np.zeros(0, dtype=np.intp)  # slot -> row of the stacked arrays (-1: dropped)
        self._free: list[int] = []
        self._plan = np.zeros((0, 2, n), dtype=np.int8)
        self._return = np.zeros((0, 2, n))
        self._distance = np.zeros((0, n), dtype=np.int32)
        self._plan_map = self._costs = None
        self._ahead: PlanAhead | None = None
        points = self._check_points(destinations) if self.varying else [problem.dest_point]
        for d in points:
            self._new_slot(int(d))

    def _check_points(self, points) -> NDArray:
        points = np.asarray(points).reshape(-1)
        n = self._n_points
        if points.size and (not np.issubdtype(points.dtype, np.integer) or points.min() < 0
                            or points.max() >= n):
            raise ValueError(f"destinations must be flat lattice points in [0, {n}); got "
                             f"{points!r}")
        return points

    def _new_slot(self, point: int) -> int:
        if not self._free:
            old = len(self._plan)
            grow = max(old, 1)
            self._plan = np.concatenate([self._plan, np.zeros((grow, *self._plan.shape[1:]),
                                                              dtype=np.int8)])
            self._return = np.concatenate([self._return,
                                           np.zeros((grow, *self._return.shape[1:]))])
            self._distance = np.concatenate(
                [self._distance, np.zeros((grow, self._n_points), dtype=np.int32)])
            self._free = list(range(old + grow - 1, old - 1, -1))
        slot = len(self._points)
        self._points = np.append(self._points, point)
        self._row_of = np.append(self._row_of, self._free.pop())
        if self._costs is not None:
            self._plan_slot(slot)
        return slot

    def _plan_slot(self, slot: int) -> None:
        """The slot's one-UAV plan on the last replan's map (:func:`~train.cu.planning.
        plan_destination`): made ahead by the :class:`~train.cu.planning.PlanAhead` worker if it
        has it, else here."""
        point = int(self._points[slot])
        made = None if self._ahead is None else self._ahead.take(point)
        if made is None:
            made = plan_destination(self.problem.scenario, self.problem.rule.name, point,
                                    self.config, self.reward, self._costs)
        row = self._row_of[slot]
        self._plan[row], self._return[row], self._distance[row] = made

    def use_plan_ahead(self, ahead: PlanAhead | None) -> None:
        """Plan the destinations given to :meth:`plan_ahead` in ``ahead``'s worker process
        (from the next :meth:`replan` on; None: always here)."""
        if ahead is not None and not self.varying:
            raise ValueError("the destination is fixed: there is nothing to plan ahead")
        self._ahead = ahead

    def plan_ahead(self, points) -> None:
        """Start the plans of destinations (flat points) that :meth:`add_destination` will be
        given before the next :meth:`replan` (nothing without :meth:`use_plan_ahead`)."""
        if self._ahead is None:
            return
        for point in self._check_points(points):
            self._ahead.submit(int(point))

    @property
    def dest_points(self) -> NDArray:
        return np.where(self._row_of >= 0, self._points, -1)

    @property
    def all_points(self) -> list[int]:
        """The destination of every slot ever given, dropped ones included."""
        return self._points.tolist()

    @property
    def live_slots(self) -> list[int]:
        return np.flatnonzero(self._row_of >= 0).tolist()

    def add_destination(self, point: int) -> int:
        """A new slot for destination ``point`` (flat), planned on the last replan's map;
        returns the slot."""
        if not self.varying:
            raise ValueError("the destination is fixed: there is one plan")
        (point,) = self._check_points([point])
        return self._new_slot(int(point))

    def drop_destination(self, slot: int) -> None:
        """Forget slot ``slot``'s plan (its states must not be asked for again)."""
        if not 0 <= slot < len(self._row_of) or self._row_of[slot] < 0:
            raise ValueError(f"no live destination slot {slot}")
        self._free.append(int(self._row_of[slot]))
        self._row_of[slot] = -1

    def replan(self, maps: SharedRadioMap | OracleShareMap, plans: bool = True) -> None:
        """The share-level costs and the continuation's map; with ``plans`` every live slot's
        plan on it too (else only destinations added from now on are planned on it).
        ``maps``: a :class:`SharedRadioMap` for ``smart``, an :class:`OracleShareMap` for
        ``optimal``."""
        cfg = self.config
        want = SharedRadioMap if self.smart else OracleShareMap
        if not isinstance(maps, want):
            raise TypeError(f"the {self.problem.rule.name} rule plans on a {want.__name__}, "
                            f"got {type(maps).__name__}")
        if self.smart:
            self.level_cost = maps.level_costs(cfg.prior_weight, cfg.optimism, cfg.prior_block)
        else:
            maps.prepare(cfg.prior_weight, cfg.optimism, cfg.prior_block)
            self._maps = maps
        if cfg.continuation == "experienced":
            self._plan_map = maps.experienced
        else:  # alone: smart's level-1 map; the oracle's from its histograms at shares 1
            self._plan_map = maps.level(1) if self.smart else None
        self._costs = maps.alone_costs() if self._plan_map is None else \
            learned_costs(self.problem.rule, cfg, self._plan_map)
        if self._ahead is not None:
            self._ahead.new_map(self.problem.scenario, self.problem.rule.name, self.config,
                                self.reward, self._costs)
        if plans:
            for slot in self.live_slots:
                self._plan_slot(slot)

    @property
    def plan(self) -> NDArray:
        """(2, P) the plan's actions of a fixed-destination problem."""
        if self.varying:
            raise ValueError("the CU plans for several destinations; use plan_actions()")
        return self._plan[self._row_of[0]]

    def _rows(self, n: int, dest) -> NDArray:
        """The stacked rows of destination slots ``dest`` (n,); None: the fixed destination's
        (slot 0)."""
        if dest is None:
            if self.varying:
                raise ValueError("states need their destination's index: the CU plans for "
                                 f"{len(self.live_slots)} destinations")
            return np.full(n, self._row_of[0], dtype=np.intp)
        dest = np.asarray(dest, dtype=np.intp).reshape(-1)
        if dest.size != n:
            raise ValueError(f"dest must hold {n} destination slots, got {dest.size}")
        row_of = self._row_of
        if dest.size and (dest.min() < 0 or dest.max() >= row_of.size
                          or (row_of[dest] < 0).any()):
            raise ValueError(f"dest names a destination slot that is not live: "
                             f"{sorted(set(dest.tolist()) - set(self.live_slots))[:5]}")
        return row_of[dest]

    def plan_actions(self, band: NDArray, point: NDArray, dest=None) -> NDArray:
        """(n,) the plan's action at each (band, point) towards destination slot ``dest``."""
        rows = self._rows(len(point), dest)
        return self._plan[rows, band, point].astype(np.int64)

    def plan_returns(self, band, point: NDArray, dest=None) -> NDArray:
        """(n,) the plan's return from each (band, point) to destination slot ``dest``."""
        rows = self._rows(len(point), dest)
        return self._return[rows, np.broadcast_to(band, np.shape(point)), point]

    def share_of(self, next_band: NDArray, next_point: NDArray, load: NDArray) -> NDArray:
        """(n,) 1 + the other UAVs the cell serving (next_band, next_point) serves (either
        band), from ``load`` (n, 2, C) counts."""
        cell = self.serving[next_band, next_point]
        rows = np.arange(len(cell))
        return 1 + load[rows, 0, cell] + load[rows, 1, cell]

    def targets(self, point: NDArray, band: NDArray, load: NDArray, dest=None) -> NDArray:
        """(n, n_actions) model return of every action from each (point, band, load counts
        (n, 2, C)) towards destination slot ``dest`` (n,) (None: the fixed destination): the
        env's reward of the step (MODEL §10, the run's weights) at the share-level rate cost,
        plus the plan's return from where it lands."""
        n, a = len(point), self.n_actions
        if self._costs is None:
            raise RuntimeError("CUModel.targets needs replan() first")
        rows = np.repeat(self._rows(n, dest), a)
        move, switch = self.problem.actions.decode(np.arange(a))
        p = np.repeat(point, a)
        b = np.repeat(band, a)
        nxt = self.problem.lattice.next_point[p, np.tile(move, n)]
        load = np.repeat(load, a, axis=0)
        if self.smart:
            sw = np.tile(switch, n).astype(bool)
            b2 = np.where(sw, 1 - b, b)
            level = np.minimum(self.share_of(b2, nxt, load), self.level_cost.shape[0]) - 1
            rate_cost = self.level_cost[level, b2, nxt]
        else:  # the oracle's expected cost and switch at the shares it meets on both bands
            rate_cost, sw, _ = self._maps.oracle(b, nxt, self.share_of(b, nxt, load),
                                                 self.share_of(1 - b, nxt, load))
        d_next = self._distance[rows, nxt]
        reward = expected_reward(self.weights, self._distance[rows, p] - d_next, d_next == 0,
                                 sw, rate_cost)
        if self.smart:
            return (reward + self._return[rows, b2, nxt]).reshape(n, a)
        # the oracle: the plan's return from the band it keeps or takes
        return (reward + (1.0 - sw) * self._return[rows, b, nxt]
                + sw * self._return[rows, 1 - b, nxt]).reshape(n, a)
