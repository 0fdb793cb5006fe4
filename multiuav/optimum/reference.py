"""The single-UAV exact optimum of each UAV, ignoring the others (MODEL §14): a reference for
scenarios that draw a start *and* a destination per UAV (``paper-multi``).

:func:`~multiuav.optimum.solve` needs a fixed destination; the expected step costs of
:mod:`multiuav.optimum.costs` do not depend on it, only the plan does. So
:func:`single_uav_reference` builds (or loads) the costs once and plans once per distinct
destination (:func:`~multiuav.optimum.solve.plan_capped`, no solution cache file per
destination), then evaluates each UAV's episode from its start exactly
(:func:`~multiuav.optimum.exact_eval.expected_episodes`): the expected failures, moves,
switches, return and the arrival probability within K moves, from the initial band. Each UAV
is alone in the city (the N = 1 physics of MODEL §8: every other cell interferes on its band,
no time sharing), so the interference and time sharing of the other UAVs are ignored by
definition.

>>> import multiuav
>>> from multiuav.optimum import single_uav_reference
>>> tiny = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
>>> ref = single_uav_reference(tiny, [(200.0, 200.0, 60.0)], [(320.0, 320.0, 70.0)],
...                            use_disk=False, progress=False)
>>> ref.arrival.tolist(), ref.steps.tolist()
([1.0], [27.0])
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from multiuav.config import Scenario
from multiuav.metrics import failure_pct
from multiuav.optimum.costs import DEFAULT_NODES
from multiuav.optimum.exact_eval import expected_episodes
from multiuav.optimum.solve import OBJECTIVES, OPTIMUM_POLICIES, get_step_costs, plan_capped
from multiuav.scenarios import get_scenario
from multiuav.sim.band_rules import check_plannable
from multiuav.sim.problem import DecisionProblem

__all__ = ["REFERENCE_POLICIES", "SingleUavReference", "single_uav_reference"]

#: Band policies whose optimum :func:`single_uav_reference` evaluates exactly: every rule with
#: a planning view.
REFERENCE_POLICIES = OPTIMUM_POLICIES


@dataclass(frozen=True)
class SingleUavReference:
    """Per-UAV exact expectations of one episode of the single-UAV optimum, (U,) float arrays
    in the order of the starts given: ``failures`` (expected failure steps), ``steps``
    (expected moves), ``switches``, ``arrival`` (probability of arriving within K moves),
    ``arrived_steps`` (E[moves · 1{arrived}]), ``expected_return`` (the paper reward's time,
    rate and switch terms, ≤ 0). ``info``: ``plans`` (distinct destinations planned),
    ``plan_seconds``, ``capped`` (plans re-solved to arrive within K), ``costs_seconds``,
    ``costs_cached``, ``policy``, ``objective``, ``threshold``."""

    failures: NDArray
    steps: NDArray
    switches: NDArray
    arrival: NDArray
    arrived_steps: NDArray
    expected_return: NDArray
    info: dict = field(default_factory=dict)

    @property
    def failure_pct(self) -> float:
        """Pooled % radio failures: Σ expected failures / Σ expected steps (the env's
        ``failure_pct`` over these UAVs' episodes, in expectation)."""
        return failure_pct(self.failures, self.steps)

    @property
    def mission_steps(self) -> float:
        """Mean moves of the arriving episodes, in expectation: Σ E[moves · 1{arrived}] /
        Σ P(arrived) (NaN if none can arrive)."""
        total = self.arrival.sum()
        return float(self.arrived_steps.sum() / total) if total > 0 else float("nan")

    def records(self) -> list[dict[str, float]]:
        """One dict per UAV (the fields above), e.g. for :func:`eval.metrics.bootstrap_ci`."""
        names = ("failures", "steps", "switches", "arrival", "arrived_steps", "expected_return")
        return [dict(zip(names, map(float, row), strict=True))
                for row in zip(*(getattr(self, k) for k in names), strict=True)]


def _points(problem: DecisionProblem, values: ArrayLike, name: str) -> NDArray:
    """(U, 3) positions in metres → (U,) flat lattice indices; ValueError naming ``name``."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ValueError(f"{name} must be a (U, 3) array of (x, y, h) positions in metres with "
                         f"U >= 1, got shape {arr.shape}")
    try:
        lattice = np.stack([problem.index_of_metres(row) for row in arr])
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None
    return problem.lattice.flat(lattice)


def single_uav_reference(scenario: Scenario | str, starts: ArrayLike, destinations: ArrayLike,
                         policy: str = "smart", objective: str = "reward",
                         threshold: str | None = None, nodes: int = DEFAULT_NODES,
                         cache_dir=None, use_disk: bool = True,
                         progress: bool = True) -> SingleUavReference:
    """The exact single-UAV optimum of each UAV from ``starts[u]`` to ``destinations[u]``.

    Args:
        scenario: a :class:`~multiuav.config.Scenario` or preset name (its own fixed
            destination, if any, is not used: each UAV has its own).
        starts, destinations: (U, 3) lattice positions (x, y, h) in metres, one row per UAV
            (e.g. ``env.sim.to_metres(env.state.pos)`` after an env reset).
        policy: a band rule with a planning view: ``smart`` (the agent switches; the planned
            path is deterministic), ``blind`` (the switch after a failure; random, evaluated
            exactly) or ``optimal`` (the failure-aware oracle of MODEL §10 picks the band, the
            plan the moves; the band is random, evaluated exactly).
        objective: ``reward`` (the paper's) or ``failures``, as in
            :func:`~multiuav.optimum.solve`.
        threshold: threshold set name (e.g. ``T3``; default the scenario's).
        nodes, cache_dir, use_disk: the step costs' quadrature nodes and disk cache (the
            costs are cached as by :func:`~multiuav.optimum.solve`; the plans are not).
        progress: a tqdm bar over the plans (stderr).

    Every episode starts on the scenario's initial band and is truncated after K =
    ``episode.max_moves`` moves, as in the env. One plan per distinct destination (≈ 4 s
    each on the paper lattice, smart or optimal, one core of a loaded machine).
    """
    check_plannable(policy)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    if threshold is not None:
        scenario = scenario.with_overrides({"threshold": threshold})
    problem = DecisionProblem(scenario, policy)
    start = _points(problem, starts, "starts")
    dest = _points(problem, destinations, "destinations")
    if start.shape != dest.shape:
        raise ValueError(f"starts and destinations must have the same number of UAVs, got "
                         f"{start.size} and {dest.size}")
    same = np.flatnonzero(start == dest)
    if same.size:
        raise ValueError(f"UAV {int(same[0])}: start equals destination")
    costs, costs_info = get_step_costs(scenario, nodes, cache_dir, use_disk)
    keys = ("failures", "steps", "switches", "arrival", "arrived_steps", "return")
    out = {k: np.zeros(start.size) for k in keys}
    distinct = np.unique(dest)
    plan_seconds, capped = 0.0, 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=distinct.size, desc=f"{policy} optimum per destination", unit="plan",
                   file=sys.stderr)
    for d in distinct.tolist():
        uavs = np.flatnonzero(dest == d)
        started = time.perf_counter()
        _, action, plan_info = plan_capped(policy, objective, scenario, costs, problem, d,
                                           start[uavs])
        plan_seconds += time.perf_counter() - started
        capped += plan_info["horizon"] is not None
        e = expected_episodes(costs, problem.lattice.next_point, action, d, start[uavs],
                              problem.initial_band, problem.max_moves, policy, scenario.reward)
        for k in keys:
            out[k][uavs] = e[k]
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    info = {"plans": int(distinct.size), "plan_seconds": plan_seconds, "capped": capped,
            "costs_seconds": costs_info["seconds"], "costs_cached": costs_info["cached"],
            "policy": policy, "objective": objective, "threshold": scenario.threshold}
    return SingleUavReference(out["failures"], out["steps"], out["switches"], out["arrival"],
                              out["arrived_steps"], out["return"], info)
