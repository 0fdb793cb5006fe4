"""The exact optimum of a scenario: costs + planner, cached on disk like the radio map.

:func:`solve` builds the expected step costs of :mod:`multiuav.optimum.costs` and runs the
planner of the band policy (:mod:`multiuav.optimum.planners`) for one objective:

``reward`` (the paper's): minimise E[Σ λ1 + λ2 min(R_TH/R, c_max) + λ3 · switch] until arrival
    (the env's return is minus this, plus the constant Σ F4 = d(start) and F5 = 1 when the
    progress / arrival terms are on). ``blind`` is charged λ3 per switch, as the env's reward
    does (MODEL §14 writes F3 = 0 for blind; we keep the env's reward so that the value is the
    expected return the learned blind policy is trained on).
``failures``: minimise the expected number of radio-failure steps, with a small travel cost
    :data:`FAILURE_TRAVEL_COST` per move and :data:`FAILURE_SWITCH_COST` per switch, so that
    among equal-failure paths the shortest (then the one with fewer switches) wins; a path one
    step longer is taken only if it saves more than 0.001 expected failures.

Per policy (MODEL §14): ``smart`` over (p, b), ``blind`` over (p, b, pending), ``optimal``
(the failure-aware oracle of MODEL §10 picks the band, the planner the moves) over (p, b).

Cache: ``<cache_dir>/optimum-v<FORMAT>-<key>-costs.npz`` (the costs) and
``…-<key>-<policy>-<objective>.npz`` (values and actions), ``cache_dir`` as for the radio map.
The costs key covers the radio-map key and every setting the costs read (thresholds, noise,
bandwidth, Nakagami m, fading and rate mode, interference scope, ``rate_cost_cap``, quadrature
nodes); the solution key adds the reward weights, the destination, the policy and the
objective. Writes are atomic; an unusable file is reported with :class:`OptimumCacheWarning`
and recomputed.
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.fileio import load_npz, save_npz
from multiuav.optimum import costs as costs_mod
from multiuav.optimum.costs import DEFAULT_NODES, StepCosts, step_costs
from multiuav.physics.radiomap import default_cache_dir, get_radio_map, radio_map_key
from multiuav.sim.band_rules import (
    FAILURE_SWITCH_COST,
    FAILURE_TRAVEL_COST,
    OBJECTIVES,
    BandRule,
    band_rule,
    check_plannable,
    plan_objective,
    plannable_rules,
)
from multiuav.sim.problem import DecisionProblem

__all__ = ["FAILURE_SWITCH_COST", "FAILURE_TRAVEL_COST", "OBJECTIVES", "OPTIMUM_FORMAT_VERSION",
           "OPTIMUM_POLICIES", "Optimum", "OptimumCacheWarning", "clear_memory_cache",
           "get_step_costs", "plan_capped", "solve"]

OPTIMUM_FORMAT_VERSION = 2  # 2: content digests in the meta entry
#: The band policies with a planning view (:func:`multiuav.sim.band_rules.plannable_rules`).
OPTIMUM_POLICIES = plannable_rules()
# bump when the planners' results change (the K-capped fallback; the model-state layout)
_PLANNER_VERSION = 3
_COST_FIELDS = ("p_fail", "c_rate", "pass_cost", "oracle_keep", "oracle_rate_cost")


class OptimumCacheWarning(UserWarning):
    """An optimum cache file was unusable (corrupt, stale) and is being recomputed."""


@dataclass(frozen=True)
class Optimum:
    """An exact optimum: ``value`` and ``action`` in the band rule's model-state layout (S, P)
    [state, point] — the state is the band (smart, optimal) or band + 2 · pending (blind),
    :meth:`~multiuav.sim.band_rules.BandRule.model_state` —, a time-indexed smart action
    (K, 2, P); costs are minimised, so the expected return from a start is −value (see the
    module docstring)."""

    scenario: Scenario
    policy: str
    objective: str
    value: NDArray
    action: NDArray
    dest_point: int
    info: dict = field(default_factory=dict)


def _sha(fields: dict) -> str:
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def _cost_key_fields(scenario: Scenario, nodes: int) -> dict:
    ch = scenario.channel
    return {
        "format_version": OPTIMUM_FORMAT_VERSION, "radio_map": radio_map_key(scenario),
        "threshold_bps": list(scenario.threshold_bps),
        "bands": [{k: getattr(b, k) for k in ("bandwidth_hz", "noise_figure_db",
                                              "nakagami_m_los", "nakagami_m_nlos")}
                  for b in scenario.bands],
        "fading": ch.fading, "rate": ch.rate, "ergodic_draws": ch.ergodic_draws,
        "interference_scope": scenario.network.interference_scope,
        "rate_cost_cap": scenario.reward.rate_cost_cap,
        "quadrature": {"nodes": nodes, "tail": costs_mod._TAIL,
                       "bisections": costs_mod._BISECTIONS,
                       "ln_sinr_range": list(costs_mod._LN_SINR_RANGE)},
    }


def _solution_key_fields(scenario: Scenario, nodes: int, policy: str, objective: str) -> dict:
    r = scenario.reward
    return {"costs": _sha(_cost_key_fields(scenario, nodes)), "planner": _PLANNER_VERSION,
            "max_moves": scenario.episode.max_moves, "policy": policy,
            "objective": objective, "weights": [r.time, r.rate, r.switch],
            "failure_costs": [FAILURE_TRAVEL_COST, FAILURE_SWITCH_COST],
            "destination": list(scenario.episode.destination_m), "area": scenario.area.to_dict()}


def _path(cache_dir, key: str, suffix: str) -> Path:
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return directory / f"optimum-v{OPTIMUM_FORMAT_VERSION}-{key[:24]}-{suffix}.npz"


def _save(path: Path, key: str, arrays: dict, meta: dict) -> None:
    # compressed: a time-indexed policy is K copies
    save_npz(path, arrays, {**meta, "key": key}, compressed=True, default=float)


def _load(path: Path, key: str, shapes: dict,
          ranges: dict | None = None) -> tuple[dict, dict] | None:
    """The arrays and meta of a cache file, or None (with a warning) if it is unusable.
    ``ranges``: name → n, an index array whose entries must lie in 0 .. n - 1 (``load_npz``)."""
    if not path.exists():
        return None
    try:
        meta, data = load_npz(path, ranges)
        if meta.get("key") != key:
            raise ValueError("the file's key does not match")
        arrays = {name: data[name] for name in shapes}
        for name, shape in shapes.items():
            got = arrays[name].shape
            if got[len(got) - len(shape):] != shape or len(got) > len(shape) + 1 or np.isnan(
                    arrays[name]).any():
                raise ValueError(f"array {name} has shape {arrays[name].shape}, expected {shape}")
        return arrays, meta
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        warnings.warn(f"optimum cache file {str(path)!r} is unusable ({exc}); recomputing it",
                      OptimumCacheWarning, stacklevel=3)
        return None


def get_step_costs(scenario: Scenario, nodes: int = DEFAULT_NODES, cache_dir=None,
                   use_disk: bool = True, progress: bool = False) -> tuple[StepCosts, dict]:
    """The step costs of ``scenario`` (from the cache when there) and ``{"seconds", "cached"}``."""
    key = _sha(_cost_key_fields(scenario, nodes))
    path = _path(cache_dir, key, "costs")
    radio_map = get_radio_map(scenario, cache_dir=cache_dir)
    n_points = int(np.prod(radio_map.shape))
    started = time.perf_counter()
    loaded = _load(path, key, dict.fromkeys(_COST_FIELDS, (2, n_points))) if use_disk else None
    if loaded is not None:
        return StepCosts(*(loaded[0][k] for k in _COST_FIELDS)), {
            "seconds": time.perf_counter() - started, "cached": True,
            "build_seconds": loaded[1].get("build_seconds")}
    costs = step_costs(scenario, radio_map, nodes, progress=progress, cache_dir=cache_dir)
    seconds = time.perf_counter() - started
    if use_disk:
        _save(path, key, {k: getattr(costs, k) for k in _COST_FIELDS},
              {"build_seconds": seconds, "nodes": nodes})
    return costs, {"seconds": seconds, "cached": False, "build_seconds": seconds}


_MEMORY: dict[str, Optimum] = {}


def clear_memory_cache() -> None:
    """Forget the solution kept in this process (disk files are kept)."""
    _MEMORY.clear()


def solve(scenario: Scenario, policy: str = "smart", objective: str = "reward",
          nodes: int = DEFAULT_NODES, cache_dir=None, use_disk: bool = True,
          progress: bool = False) -> Optimum:
    """The exact optimum of one UAV on ``scenario`` (its active threshold) for ``policy`` in
    :data:`OPTIMUM_POLICIES` and ``objective`` in :data:`OBJECTIVES` (module docstring).

    ``info``: ``costs_seconds``, ``costs_cached``, ``plan_seconds``, ``plan_cached``,
    ``iterations``, ``nodes``, ``max_planned_moves`` (smart: the longest planned path from any
    start of the start region on either band) and ``horizon``. The planners solve the
    stationary problem (no episode cap, the paper's observation has no time). Where a smart
    plan is longer than the cap K (cheap detours, e.g. the ``failures`` objective), smart is
    re-solved with the constraint "arrive within K moves" as a time-indexed policy
    (``horizon`` = K, ``action`` (K, 2, P), flown with the ``time`` feature). Blind and optimal
    paths are random: their arrival within K is measured by the evaluation (1.000 on
    ``paper``, README).
    """
    check_plannable(policy)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if scenario.episode.destination_m is None:
        raise ValueError(f"scenario {scenario.name!r} draws a destination per episode; the "
                         "exact optimum needs a fixed destination (episode.destination_m)")
    key = _sha(_solution_key_fields(scenario, nodes, policy, objective))
    if key in _MEMORY:
        return _MEMORY[key]
    problem = DecisionProblem(scenario, policy)
    dest = problem.dest_point
    shape = (problem.rule.n_model_states, problem.lattice.n_points)
    costs_info: dict = {"seconds": 0.0, "cached": True}
    path = _path(cache_dir, key, f"{policy}-{objective}")
    started = time.perf_counter()
    loaded = _load(path, key, {"value": shape, "action": shape},
                   {"action": problem.actions.n}) if use_disk else None
    if loaded is not None:
        arrays, meta = loaded
        value, action = arrays["value"], arrays["action"]
        info = {**meta, "plan_cached": True, "plan_seconds": time.perf_counter() - started}
        info.pop("key", None)
    else:
        costs, costs_info = get_step_costs(scenario, nodes, cache_dir, use_disk, progress)
        started = time.perf_counter()
        value, action, info = plan_capped(policy, objective, scenario, costs, problem, dest)
        info.update(nodes=nodes, costs_seconds=costs_info["seconds"],
                    costs_cached=costs_info["cached"])
        info.update(plan_seconds=time.perf_counter() - started, plan_cached=False)
        if use_disk:
            _save(path, key, {"value": value, "action": action},
                  {k: v for k, v in info.items() if k != "plan_cached"})
    optimum = Optimum(scenario, policy, objective, value, action, dest, info)
    _MEMORY.clear()  # one solution at a time (they are ~10 MB each on paper)
    _MEMORY[key] = optimum
    return optimum


def plan_capped(policy: str, objective: str, scenario: Scenario, costs: StepCosts,
                problem: DecisionProblem, dest: int, starts: NDArray | None = None
                ) -> tuple[NDArray, NDArray, dict]:
    """Plan ``policy`` for ``objective`` to the flat lattice point ``dest`` on ``costs`` (the
    band rule's planner on its expected-cost form); return ``(value, action, info)`` as
    :func:`solve` stores them (no cache). Where a deterministic plan (smart) from some start of
    the start region of ``dest`` (MODEL §9), or of the extra flat ``starts``, is longer than
    the cap K, it is re-planned to arrive within K moves (time-indexed, :func:`solve`).
    ``info``: ``iterations``, ``max_planned_moves``, ``horizon`` (None or K) and, when
    re-planned, ``stationary_max_planned_moves`` and ``stationary_iterations``."""
    rule = band_rule(policy)
    region = problem.start_points(dest)
    if starts is not None:
        region = np.union1d(region, np.asarray(starts, dtype=region.dtype))
    expected = rule.expected_costs(costs)
    target = plan_objective(scenario.reward, objective)
    nxt = problem.lattice.next_point
    solution = rule.plan(nxt, dest, expected, target)
    value, action = solution.value, solution.action
    longest = _max_planned_moves(rule, nxt, expected, action, dest, region, problem.max_moves)
    info = {"iterations": solution.iterations, "max_planned_moves": longest, "horizon": None}
    if longest is not None and not 0 < longest <= problem.max_moves:
        # Some planned path is longer than the episode cap K: solve the time-constrained
        # problem (arrive within K moves) with a time-indexed policy instead.
        solution = rule.plan(nxt, dest, expected, target, horizon=problem.max_moves)
        value, action = solution.value, solution.action
        info.update(horizon=problem.max_moves, stationary_max_planned_moves=longest,
                    stationary_iterations=info["iterations"], iterations=solution.iterations,
                    max_planned_moves=_max_planned_moves(rule, nxt, expected, action, dest,
                                                         region, problem.max_moves))
    return value, action, info


def _max_planned_moves(rule: BandRule, next_point: NDArray, expected, action: NDArray,
                       dest: int, starts: NDArray, max_moves: int) -> int | None:
    """For a rule whose planned path is deterministic (smart): the longest planned path
    (moves) from any of the flat ``starts``, from every band (None for rules with random
    paths); −1 if some start never arrives (within K moves for a time-indexed policy)."""
    point = np.tile(starts, 2)
    state = rule.model_state(np.repeat([0, 1], point.size // 2))
    timed = action.ndim == 3
    limit = action.shape[0] if timed else 4 * max_moves
    for moves in range(1, limit + 1):
        a = action[limit - moves, state, point] if timed else action[state, point]
        out = rule.outcomes(next_point, point, state, a.astype(np.intp), expected)
        if out.next_state.shape[1] != 1:
            return None
        point, state = out.next_point, out.next_state[:, 0]
        live = point != dest
        if not live.any():
            return moves
        point, state = point[live], state[live]
    return -1
