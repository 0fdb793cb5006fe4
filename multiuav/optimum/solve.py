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
from multiuav.fileio import atomic_write
from multiuav.optimum import costs as costs_mod
from multiuav.optimum.costs import DEFAULT_NODES, StepCosts, step_costs
from multiuav.optimum.exact_eval import start_points as _start_points
from multiuav.optimum.planners import plan_blind, plan_oracle, plan_smart
from multiuav.physics.radiomap import default_cache_dir, get_radio_map, radio_map_key
from multiuav.sim.core import Simulator

__all__ = ["FAILURE_SWITCH_COST", "FAILURE_TRAVEL_COST", "OBJECTIVES", "OPTIMUM_FORMAT_VERSION",
           "OPTIMUM_POLICIES", "Optimum", "OptimumCacheWarning", "clear_memory_cache",
           "get_step_costs", "plan_capped", "solve"]

OPTIMUM_FORMAT_VERSION = 1
OPTIMUM_POLICIES = ("smart", "blind", "optimal")
OBJECTIVES = ("reward", "failures")
FAILURE_TRAVEL_COST = 1e-3
FAILURE_SWITCH_COST = 1e-3
_PLANNER_VERSION = 2  # bump when the planners' results change (e.g. the K-capped fallback)
_COST_FIELDS = ("p_fail", "c_rate", "pass_cost", "oracle_keep", "oracle_rate_cost")


class OptimumCacheWarning(UserWarning):
    """An optimum cache file was unusable (corrupt, stale) and is being recomputed."""


@dataclass(frozen=True)
class Optimum:
    """An exact optimum: ``value`` and ``action`` as the planner returns them (smart, optimal:
    (2, P) [band, point]; blind: (2, 2, P) [band, pending, point]); costs are minimised, so
    the expected return from a start is −value (see the module docstring)."""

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
    payload = {"meta": np.array(json.dumps({**meta, "key": key}, default=float)), **arrays}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **payload)  # a time-indexed policy is K copies

    atomic_write(path, write)


def _load(path: Path, key: str, shapes: dict) -> tuple[dict, dict] | None:
    """The arrays and meta of a cache file, or None (with a warning) if it is unusable."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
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


def _plan(policy: str, objective: str, scenario: Scenario, costs: StepCosts, next_point,
          dest: int, horizon: int | None = None):
    r = scenario.reward
    if objective == "reward":
        time_cost, switch_cost = r.time, r.switch
        rate = r.rate * costs.c_rate
    else:
        time_cost, switch_cost = FAILURE_TRAVEL_COST, FAILURE_SWITCH_COST
        rate = costs.p_fail
    if policy == "smart":
        return plan_smart(next_point, dest, rate, time_cost, switch_cost, horizon=horizon)
    if policy == "blind":
        return plan_blind(next_point, dest, rate, costs.p_fail, time_cost, switch_cost)
    switch = costs.oracle_switch()
    if objective == "reward":
        step = r.rate * costs.oracle_rate_cost + switch_cost * switch
    else:
        step = np.broadcast_to(costs.both_fail, (2, costs.both_fail.size)) + switch_cost * switch
    return plan_oracle(next_point, dest, step, costs.oracle_keep, time_cost)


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
    if policy not in OPTIMUM_POLICIES:
        raise ValueError(f"policy must be one of {OPTIMUM_POLICIES}, got {policy!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if scenario.episode.destination_m is None:
        raise ValueError(f"scenario {scenario.name!r} draws a destination per episode; the "
                         "exact optimum needs a fixed destination (episode.destination_m)")
    key = _sha(_solution_key_fields(scenario, nodes, policy, objective))
    if key in _MEMORY:
        return _MEMORY[key]
    sim = Simulator(scenario, 1, policy, cache_dir=cache_dir)
    dest = int(sim.fixed_dest @ sim._lattice_strides)
    n_points = sim._next_point.shape[0]
    shape = (2, 2, n_points) if policy == "blind" else (2, n_points)
    costs_info: dict = {"seconds": 0.0, "cached": True}
    path = _path(cache_dir, key, f"{policy}-{objective}")
    started = time.perf_counter()
    loaded = _load(path, key, {"value": shape, "action": shape}) if use_disk else None
    if loaded is not None:
        arrays, meta = loaded
        value, action = arrays["value"], arrays["action"]
        info = {**meta, "plan_cached": True, "plan_seconds": time.perf_counter() - started}
        info.pop("key", None)
    else:
        costs, costs_info = get_step_costs(scenario, nodes, cache_dir, use_disk, progress)
        started = time.perf_counter()
        value, action, info = plan_capped(policy, objective, scenario, costs, sim, dest)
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
                sim: Simulator, dest: int, starts: NDArray | None = None
                ) -> tuple[NDArray, NDArray, dict]:
    """Plan ``policy`` for ``objective`` to the flat lattice point ``dest`` on ``costs``;
    return ``(value, action, info)`` as :func:`solve` stores them (no cache). Where a smart
    plan from some start of the start region of ``dest`` (MODEL §9), or of the extra flat
    ``starts``, is longer than the cap K, smart is re-planned to arrive within K moves
    (time-indexed, :func:`solve`). ``info``: ``iterations``, ``max_planned_moves``,
    ``horizon`` (None or K) and, when re-planned, ``stationary_max_planned_moves`` and
    ``stationary_iterations``."""
    region = _start_points(sim, sim._coords[dest])
    if starts is not None:
        region = np.union1d(region, np.asarray(starts, dtype=region.dtype))
    solution = _plan(policy, objective, scenario, costs, sim._next_point, dest)
    value, action = solution.value, solution.action
    longest = _max_planned_moves(sim, policy, action, dest, region)
    info = {"iterations": solution.iterations, "max_planned_moves": longest, "horizon": None}
    if longest is not None and not 0 < longest <= sim.max_moves:
        # Some planned path is longer than the episode cap K: solve the time-constrained
        # problem (arrive within K moves) with a time-indexed policy instead.
        solution = _plan(policy, objective, scenario, costs, sim._next_point, dest,
                         horizon=sim.max_moves)
        value, action = solution.value, solution.action
        info.update(horizon=sim.max_moves, stationary_max_planned_moves=longest,
                    stationary_iterations=info["iterations"], iterations=solution.iterations,
                    max_planned_moves=_max_planned_moves(sim, policy, action, dest, region))
    return value, action, info


def _max_planned_moves(sim: Simulator, policy: str, action: NDArray, dest: int,
                       starts: NDArray) -> int | None:
    """Smart: the longest planned path (moves) from any of the flat ``starts``, either band
    (None otherwise, as blind / optimal paths are random); −1 if some start never arrives
    (within K moves for a time-indexed policy)."""
    if policy != "smart":
        return None
    point = np.tile(starts, 2)
    band = np.repeat([0, 1], point.size // 2)
    timed = action.ndim == 3
    limit = action.shape[0] if timed else 4 * sim.max_moves
    for moves in range(1, limit + 1):
        a = action[limit - moves, band, point] if timed else action[band, point]
        band = band ^ (a >= 6)
        point = sim._next_point[point, a % 6]
        live = point != dest
        if not live.any():
            return moves
        point, band = point[live], band[live]
    return -1
