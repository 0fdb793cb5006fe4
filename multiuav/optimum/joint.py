"""Yardsticks for N UAVs (MODEL §15): ``alone``, ``selfish`` and ``coordinated`` joint plans.

* ``alone`` — each UAV's exact one-UAV optimum, the others ignored
  (:func:`~multiuav.optimum.single_uav_reference`; :func:`alone_expected` here). Under
  ``full_buffer`` it bounds every policy's expected failures and rate cost of each UAV from
  below (MODEL §15); under ``network_band`` it bounds nothing.
* ``selfish`` — every UAV flies its ``alone`` plan, all together, in the coupled model
  (:func:`selfish_plan`): what ignoring the others costs, evaluated exactly
  (:func:`~multiuav.optimum.joint_model.evaluate_joint`).
* ``coordinated`` — a joint time-indexed plan that knows every start and destination and
  minimises the team's expected cost (:func:`coordinated_plan`): iterated best response on the
  team cost (:mod:`multiuav.optimum.joint_br`) from several starting plans (``selfish`` and
  prioritised planning in a few orders), the best kept; never worse than ``selfish``.

Both return a :class:`JointPlan` (``smart``: the band is planned with the moves). Plans are
cached on disk (``<cache_dir>/joint-v<FORMAT>-<key>.npz``, ``cache_dir`` as for the radio map;
the key covers the scenario, the starts and destinations, the band policy, the objective,
every method option and the format version; writes are atomic; an unusable file is reported
with :class:`JointCacheWarning` and recomputed).

>>> import multiuav
>>> from multiuav.optimum.joint import coordinated_plan
>>> tiny = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
>>> plan = coordinated_plan(tiny, [(200.0, 200.0, 60.0), (220.0, 180.0, 60.0)],
...                         [(320.0, 320.0, 70.0)] * 2, use_disk=False)
>>> plan.points.shape, plan.info["stopped"] in ("converged", "round_cap")
((2, 61), True)
>>> plan.team_cost <= plan.info["selfish_team_cost"]
True
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from multiuav.fileio import load_npz, save_npz
from multiuav.optimum.costs import DEFAULT_NODES
from multiuav.optimum.joint_alone import (
    JOINT_FORMAT_VERSION,
    JointCacheWarning,
    alone_paths,
    cache_path,
    jsonable,
)
from multiuav.optimum.joint_model import (
    JointModel,
    JointPaths,
    JointPlan,
    evaluate_joint,
    make_plan,
)
from multiuav.optimum.joint_oracle import oracle_coordinated, oracle_plan, oracle_selfish_plan
from multiuav.optimum.joint_reactive import reactive
from multiuav.optimum.joint_search import coordinate
from multiuav.optimum.solve import OBJECTIVES
from multiuav.scenarios import get_scenario
from multiuav.sim.band_rules import OPTIMAL

__all__ = ["JOINT_FORMAT_VERSION", "JOINT_POLICIES", "JointCacheWarning", "JointPlan",
           "alone_expected", "coordinated_plan", "reactive_plan", "selfish_plan"]


#: Band policies of the joint yardsticks (``optimal``: :mod:`multiuav.optimum.joint_oracle`).
JOINT_POLICIES = ("smart", "optimal")
#: Default starting plans of :func:`coordinated_plan`: ``selfish``, then prioritised planning
#: in the UAVs' index order, in reverse, and by decreasing selfish cost.
DEFAULT_STARTS = ("selfish", "index", "reverse", "cost")


# --------------------------------------------------------------------------- input


def _setup(scenario, starts, destinations, band_policy, objective, nodes, cache_dir, use_disk,
           model: JointModel | None = None):
    if band_policy not in JOINT_POLICIES:
        raise ValueError(f"band_policy must be one of {JOINT_POLICIES}, got {band_policy!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    if model is None or model.scenario != scenario or model.objective != objective:
        model = JointModel(scenario, objective, nodes, cache_dir, use_disk)
    start = model.flat_points(starts, "starts")
    dest = model.flat_points(destinations, "destinations")
    if start.size != dest.size:
        raise ValueError(f"starts and destinations must have one row per UAV: got "
                         f"{start.size} starts and {dest.size} destinations")
    same = np.flatnonzero(start == dest)
    if same.size:
        raise ValueError(f"UAV {int(same[0])}: start equals destination")
    return scenario, model, start, dest


# --------------------------------------------------------------------------- alone / selfish


def alone_expected(scenario, starts, destinations, objective: str = "reward",
                   nodes: int = DEFAULT_NODES, cache_dir=None, use_disk: bool = True
                   ) -> dict[str, NDArray]:
    """Each UAV's one-UAV exact optimum alone in the city (the ``alone`` yardstick, MODEL §15):
    the :func:`~multiuav.optimum.joint_model.evaluate_joint` keys, (N,) arrays, each UAV
    evaluated with no other UAV (= :func:`~multiuav.optimum.single_uav_reference`)."""
    scenario, model, start, dest = _setup(scenario, starts, destinations, "smart", objective,
                                          nodes, cache_dir, use_disk)
    pts, bds = alone_paths(model, start, dest)
    return _alone_of_paths(model, pts, bds, dest)


def _alone_of_paths(model, pts, bds, dest) -> dict[str, NDArray]:
    rows = [evaluate_joint(model, JointPaths(pts[u:u + 1], bds[u:u + 1], dest[u:u + 1]))
            for u in range(dest.size)]
    return {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}


def selfish_plan(scenario, starts, destinations, band_policy: str = "smart",
                 objective: str = "reward", nodes: int = DEFAULT_NODES, cache_dir=None,
                 use_disk: bool = True, progress: bool = False,
                 model: JointModel | None = None) -> JointPlan:
    """Every UAV flies its own one-UAV optimum (``alone`` plan), all together, evaluated
    exactly in the coupled model of ``scenario`` (MODEL §15).

    Args:
        scenario: a Scenario or preset name; its ``network.coupling`` couples the UAVs.
        starts, destinations: (N, 3) lattice positions in metres or (N,) flat indices.
        band_policy: ``smart`` or ``optimal`` (:mod:`multiuav.optimum.joint_oracle`).
        objective: ``reward`` or ``failures`` (:func:`~multiuav.optimum.solve.solve`).
        nodes, cache_dir, use_disk: the step costs' quadrature and disk cache.
        progress: a tqdm bar over the one-UAV solves (one per destination, ≈ 10 s each on
            ``paper-multi``).
        model: a :class:`~multiuav.optimum.joint_model.JointModel` to reuse (its caches).

    ``info["alone"]``: each UAV's one-UAV expectations (:func:`alone_expected`).
    """
    started = time.perf_counter()
    scenario, model, start, dest = _setup(scenario, starts, destinations, band_policy,
                                          objective, nodes, cache_dir, use_disk, model)
    if band_policy == OPTIMAL:
        return oracle_selfish_plan(model, start, dest, started, progress)
    pts, bds = alone_paths(model, start, dest, progress)
    alone = _alone_of_paths(model, pts, bds, dest)
    info = {"method": "selfish", "seconds": time.perf_counter() - started, "alone": alone}
    return make_plan(model, "smart", start, dest, pts, bds, info)


def reactive_plan(scenario, starts, destinations, objective: str = "reward",
                  nodes: int = DEFAULT_NODES, cache_dir=None, use_disk: bool = True,
                  model: JointModel | None = None) -> JointPlan:
    """Every UAV decides on what it sees now, all at once (``smart``;
    :mod:`multiuav.optimum.joint_reactive`): the exact expected step cost with the others at
    their current cells and bands, plus its one-UAV cost to go. A diagnostic of what a
    decentralised rule on the cell loads reaches with a perfect map; evaluated exactly."""
    scenario, model, start, dest = _setup(scenario, starts, destinations, "smart", objective,
                                          nodes, cache_dir, use_disk, model)
    return reactive(model, start, dest)


# --------------------------------------------------------------------------- coordinated


def coordinated_plan(scenario, starts, destinations, band_policy: str = "smart",
                     objective: str = "reward", n_rounds: int = 10, tol: float = 1e-6,
                     cache_dir=None, use_disk: bool = True, progress: bool = False,
                     radius: int = 2, slack: int = 4, team: bool = True,
                     restarts: tuple[str, ...] = DEFAULT_STARTS, seed: int = 0,
                     pairs: int | None = None, pair_margin: int = 6,
                     nodes: int = DEFAULT_NODES, model: JointModel | None = None
                     ) -> JointPlan:
    """A joint plan of N UAVs minimising the team's expected cost (Σ over UAVs of the
    objective), MODEL §15: iterated best response over time-indexed (step, point, band)
    paths from several starting plans, the best kept.

    Args:
        scenario: a Scenario or preset name (its ``network.coupling``).
        starts, destinations: (N, 3) lattice positions in metres or (N,) flat indices; N =
            ``len(starts)``.
        band_policy: ``smart`` (exact evaluation) or ``optimal`` (the oracle picks the band;
            mean-field evaluation, :mod:`multiuav.optimum.joint_oracle`).
        objective: ``reward`` (the paper's λ1 + λ2 rate cost + λ3 switch, the default of
            ``eval.multi_reference``) or ``failures`` (expected failures + 1e-3 per move and
            per switch).
        n_rounds: the round cap of each best-response search (a round = every UAV once).
        tol: a best response is taken only if it lowers the team cost by more than ``tol``;
            the search has converged when a whole round takes none.
        cache_dir, use_disk: the plan's disk cache (and the step costs').
        progress: a tqdm bar over the best responses (stderr).
        radius, slack: the corridor of each best response (lattice steps; MODEL §15).
        team: re-plan each UAV on the team's cost (default) or on its own (plain best
            response; the team's best plan met is returned).
        restarts: starting plans: ``selfish``, and prioritised planning (each UAV
            best-responds to those before it) in the order ``index``, ``reverse``, ``cost``
            (decreasing selfish cost) or ``random<k>`` (seeded by ``seed``).
        pairs: pair moves per round (a joint re-plan of two UAVs that share a cell, in a
            window of their shared steps ± ``pair_margin``; :mod:`multiuav.optimum.
            joint_pair`), the pairs sharing most steps first; default N; 0: none. Two UAVs:
            their whole episodes.
        nodes: quadrature nodes.  model: a JointModel to reuse.

    Never worse than :func:`selfish_plan` in expected team cost: the ``selfish`` start only
    accepts improvements, and the best run is returned. ``info``: ``rounds``, ``stopped``,
    ``tolerance``, ``costs_per_round`` (of the best run), ``runs`` (per start: team cost,
    rounds, stopped, seconds), ``selfish_team_cost``, ``best_start``, ``corridor``
    ({radius, slack, states}), ``best_responses``, ``max_prediction_error`` (DP prediction vs
    exact evaluation of accepted moves), ``seconds``, ``cached``.
    """
    started = time.perf_counter()
    scenario, model, start, dest = _setup(scenario, starts, destinations, band_policy,
                                          objective, nodes, cache_dir, use_disk, model)
    for name, v, low in (("n_rounds", n_rounds, 1), ("radius", radius, 0), ("slack", slack, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be >= 0, got {tol!r}")
    restarts = tuple(restarts) or ("selfish",)
    pairs = start.size if pairs is None else pairs
    if isinstance(pairs, bool) or not isinstance(pairs, int | np.integer) or pairs < 0:
        raise ValueError(f"pairs must be an integer >= 0, got {pairs!r}")
    options = {"n_rounds": int(n_rounds), "tol": float(tol), "radius": int(radius),
               "slack": int(slack), "team": bool(team), "restarts": list(restarts),
               "seed": int(seed), "pairs": int(pairs), "pair_margin": int(pair_margin)}
    key = _key(scenario, band_policy, objective, start, dest, nodes, options)
    path = cache_path(cache_dir, key)
    if use_disk:
        loaded = _load(path, key, start.size, model.max_moves, model.lattice.n_points)
        if loaded is not None:
            pts, bds, info = loaded
            info.update(cached=True, seconds=time.perf_counter() - started)
            return _finish(model, band_policy, start, dest, pts, bds, info)
    if band_policy == OPTIMAL:
        pts, bds, info = oracle_coordinated(model, start, dest, options, progress)
    else:
        pts, bds, info = coordinate(model, start, dest, options, progress)
    info.update(seconds=time.perf_counter() - started, cached=False)
    if use_disk:
        _save(path, key, pts, bds, info)
    return _finish(model, band_policy, start, dest, pts, bds, info)


def _finish(model, band_policy, start, dest, pts, bds, info) -> JointPlan:
    if band_policy == OPTIMAL:
        return oracle_plan(model, start, dest, pts, info)
    return make_plan(model, band_policy, start, dest, pts, bds, info)


# --------------------------------------------------------------------------- cache


def _key(scenario, band_policy, objective, start, dest, nodes, options) -> str:
    fields = {"format": JOINT_FORMAT_VERSION, "scenario": json.loads(scenario.to_json()),
              "band_policy": band_policy, "objective": objective,
              "starts": start.tolist(), "destinations": dest.tolist(), "nodes": nodes,
              "options": options}
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def _save(path: Path, key: str, pts, bds, info) -> None:
    save_npz(path, {"points": pts, "bands": bds}, {"key": key, "info": info}, compressed=True,
             default=jsonable)


def _load(path: Path, key: str, n: int, k_max: int, n_points: int):
    if not path.exists():
        return None
    try:
        meta, data = load_npz(path, ranges={"points": n_points, "bands": 2})
        pts, bds = data["points"], data["bands"]
        if meta.get("key") != key:
            raise ValueError("the file's key does not match")
        if pts.shape != (n, k_max + 1) or bds.shape != pts.shape:
            raise ValueError(f"arrays of shape {pts.shape}, expected {(n, k_max + 1)}")
        return pts.astype(np.intp), bds.astype(np.intp), dict(meta["info"])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        warnings.warn(f"joint plan cache file {str(path)!r} is unusable ({exc}); recomputing "
                      "it", JointCacheWarning, stacklevel=3)
        return None
