"""The CU's one-UAV plans for many destinations, and a worker process that makes them ahead.

Where the scenario draws a destination per UAV, the CU plans every new training destination on
the map of its last replan (:class:`~train.cu.model.CUModel`): Dijkstra on the paper lattice,
about 0.3 s each, a third to a half of a run's time with a new destination every 10 000
slot-steps. The destinations a run will add are known in advance (they are drawn from their
own generator, :class:`train.cu.loop._Destinations`), so :class:`PlanAhead` plans the next few
in a second process while the run flies and trains. Its plans are computed by the same
function (:func:`plan_destination`) on the same inputs, so a run gives bitwise the same
results with or without it; a plan it does not have for the map in use (the first plans of a
run, a destination drawn past a replan, a worker that died) is made in the run's own process.

The worker is a fresh interpreter (``python -c``, with the run's
``sys.path``: neither a fork of a process running torch nor a re-import of the caller's main
script), fed pickled requests on its stdin, answering on its stdout in order.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
import threading
from collections import defaultdict, deque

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


#: The worker's command line (``python -c``; ``-m`` would run this module a second time, as
#: ``__main__``, beside the copy the package imports).
_WORKER = "from train.cu.planning import _worker; _worker()"


def _serve(inp, out) -> None:
    """The worker's loop, in the order the requests come: ("map", scenario, rule, config,
    reward, costs) sets the map; ("plan", request, point) answers (request, its plan on the
    map set last)."""
    scenario = rule = config = reward = costs = None
    while True:
        try:
            message = pickle.load(inp)
        except EOFError:
            return
        if message[0] == "map":
            _, scenario, rule, config, reward, costs = message
            continue
        _, request, point = message
        pickle.dump((request, plan_destination(scenario, rule, point, config, reward, costs)),
                    out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()


class PlanAhead:
    """One worker process planning destinations ahead on the map of the run's last replan.

    :meth:`new_map` sends a map (its costs) and forgets the plans asked for on older ones (the
    worker answers in order, so every plan asked after it is on it); :meth:`submit` asks for
    a destination's plan on the current map; :meth:`take` returns it (waiting for the worker
    if it is still planning) or None when it was not asked for on this map or the worker is
    gone. The worker starts at the first :meth:`new_map`. Use it as a context manager, or
    :meth:`close` it."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._next = 0
        self._pending: dict[int, deque[int]] = defaultdict(deque)  # point -> requests
        self._valid_from = 0  # the first request on the current map: older answers are dropped
        self._results: dict[int, object] = {}
        self._done = threading.Condition()
        self._alive = True

    def _start(self) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self._proc = subprocess.Popen([sys.executable, "-c", _WORKER],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._reader = threading.Thread(target=self._read, name="plan-ahead", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        # drains the worker's answers so that it never blocks on a full pipe
        try:
            while True:
                request, result = pickle.load(self._proc.stdout)
                with self._done:
                    if request >= self._valid_from:
                        self._results[request] = result
                        self._done.notify_all()
        except (EOFError, OSError, pickle.UnpicklingError):
            pass
        with self._done:
            self._alive = False
            self._done.notify_all()

    def _send(self, message) -> bool:
        if not self._alive:
            return False
        try:
            pickle.dump(message, self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._proc.stdin.flush()
            return True
        except (BrokenPipeError, OSError):
            with self._done:
                self._alive = False
            return False

    def new_map(self, scenario, rule: str, config, reward, costs) -> None:
        self._drop_pending()
        if self._proc is None:
            self._start()
        self._send(("map", scenario, rule, config, reward, costs))

    def submit(self, point: int) -> None:
        if self._proc is None:
            raise RuntimeError("PlanAhead.submit needs new_map() first")
        request, self._next = self._next, self._next + 1
        if self._send(("plan", request, int(point))):
            self._pending[int(point)].append(request)

    def pending(self) -> int:
        """Plans asked for on the current map and not taken yet."""
        return sum(len(q) for q in self._pending.values())

    def take(self, point: int):
        """The plan of ``point`` on the current map (as :func:`plan_destination` returns it),
        or None."""
        queue = self._pending.get(int(point))
        if not queue:
            return None
        request = queue.popleft()
        if not queue:
            del self._pending[int(point)]
        with self._done:
            self._done.wait_for(lambda: request in self._results or not self._alive)
            return self._results.pop(request, None)

    def _drop_pending(self) -> None:
        with self._done:
            self._valid_from = self._next
            self._results.clear()
        self._pending.clear()

    def close(self) -> None:
        self._drop_pending()
        if self._proc is None:
            return
        with contextlib.suppress(OSError):
            self._proc.stdin.close()  # the worker ends at the end of its input
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._reader.join(timeout=5)
        self._proc.stdout.close()

    def __enter__(self) -> PlanAhead:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _worker() -> None:
    """The worker process's entry: requests on stdin, answers on stdout."""
    # the answers go to the original stdout; anything printed goes to stderr instead
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    _serve(sys.stdin.buffer, answers)
