"""The CU's one-UAV plans for many destinations, and a worker process that makes them ahead.

Where the scenario draws a destination per UAV, the CU plans every new training destination on
the map of its last replan (:class:`~train.cu.model.CUModel`): Dijkstra on the paper lattice,
about 0.3 s each, a third to a half of a run's time with a new destination every 10 000
slot-steps. The destinations a run will add are known in advance (they are drawn from their
own generator, :class:`train.cu.loop._Destinations`), so :class:`PlanAhead` plans the next few
in a second process while the run flies and trains. Its plans are computed by the same
function (:func:`plan_destination`) on the same inputs, so a run gives bitwise the same
results with or without it; a plan it does not have ready for the map in use (the first
plans of a run, a destination drawn past a replan) is made in the run's own process.
"""

from __future__ import annotations

import multiprocessing
from collections import defaultdict, deque
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np
from numpy.typing import NDArray

__all__ = ["PlanAhead", "plan_destination"]


def plan_destination(scenario, rule: str, point: int, config, reward, costs
                     ) -> tuple[NDArray, NDArray, NDArray]:
    """The one-UAV plan to flat destination ``point`` on the step costs ``costs`` (an
    :class:`~multiuav.sim.band_rules.ExpectedCosts` of the CU's map): (actions (2, P) int8,
    the plan's return (2, P), the lattice distance to the destination (P,) int32). ``smart``
    plans by Dijkstra (:func:`~multiuav.sim.planners.plan_smart_graph`)."""
    from multiuav.sim.problem import DecisionProblem
    from train.dyna.model import LearnedModel

    model = LearnedModel(DecisionProblem(scenario, rule, int(point)), config, reward)
    model.replan(None, costs, graph=rule == "smart")
    return (model.plan.astype(np.int8), np.asarray(model.plan_return, dtype=float),
            model.distance.astype(np.int32))


#: The worker process's map: (version, scenario, rule, config, reward, costs).
_WORKER_MAP: tuple | None = None


def _worker_set_map(version: int, scenario, rule: str, config, reward, costs) -> int:
    global _WORKER_MAP
    _WORKER_MAP = (version, scenario, rule, config, reward, costs)
    return version


def _worker_plan(version: int, point: int):
    if _WORKER_MAP is None or _WORKER_MAP[0] != version:
        return None  # the map moved on: the run plans it itself
    _, scenario, rule, config, reward, costs = _WORKER_MAP
    return plan_destination(scenario, rule, point, config, reward, costs)


class PlanAhead:
    """One worker process planning destinations ahead on the map of the run's last replan.

    :meth:`new_map` sends a map (its costs) under a version number and forgets the plans
    asked for on older ones; :meth:`submit` asks for a destination's plan on the current map;
    :meth:`take` returns it (waiting for the worker if it is still planning) or None when it
    was not asked for on that map. Use it as a context manager, or :meth:`close` it."""

    def __init__(self) -> None:
        # spawn: a fresh interpreter (forking a process that runs torch is unsafe)
        self._pool = ProcessPoolExecutor(max_workers=1,
                                         mp_context=multiprocessing.get_context("spawn"))
        self._version: int | None = None
        self._pending: dict[int, deque[Future]] = defaultdict(deque)

    def new_map(self, version: int, scenario, rule: str, config, reward, costs) -> None:
        self._drop_pending()
        self._version = version
        self._pool.submit(_worker_set_map, version, scenario, rule, config, reward, costs)

    def submit(self, point: int) -> None:
        if self._version is None:
            raise RuntimeError("PlanAhead.submit needs new_map() first")
        self._pending[int(point)].append(self._pool.submit(_worker_plan, self._version,
                                                           int(point)))

    def pending(self) -> int:
        """Plans asked for on the current map and not taken yet."""
        return sum(len(q) for q in self._pending.values())

    def take(self, version: int, point: int):
        """The plan of ``point`` on map ``version`` (as :func:`plan_destination` returns it),
        or None."""
        queue = self._pending.get(int(point))
        if version != self._version or not queue:
            return None
        result = queue.popleft().result()
        if not queue:
            del self._pending[int(point)]
        return result

    def _drop_pending(self) -> None:
        for queue in self._pending.values():
            for future in queue:
                future.cancel()
        self._pending.clear()

    def close(self) -> None:
        self._drop_pending()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> PlanAhead:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
