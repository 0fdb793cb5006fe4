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
import inspect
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
from multiuav.optimum.costs import DEFAULT_NODES
from multiuav.optimum.joint_br import OtherPlans, best_response
from multiuav.optimum.joint_model import (
    JointModel,
    JointPaths,
    arrival_steps,
    evaluate_joint,
    path_actions,
)
from multiuav.optimum.solve import OBJECTIVES, plan_capped
from multiuav.scenarios import get_scenario

__all__ = ["JOINT_FORMAT_VERSION", "JOINT_POLICIES", "JointCacheWarning", "JointPlan",
           "alone_expected", "coordinated_plan", "selfish_plan"]

JOINT_FORMAT_VERSION = 1
#: Band policies of the joint yardsticks (``optimal``: :mod:`multiuav.optimum.joint_oracle`).
JOINT_POLICIES = ("smart",)
#: Default starting plans of :func:`coordinated_plan`: ``selfish``, then prioritised planning
#: in the UAVs' index order, in reverse, and by decreasing selfish cost.
DEFAULT_STARTS = ("selfish", "index", "reverse", "cost")


class JointCacheWarning(UserWarning):
    """A joint-plan cache file was unusable (corrupt, stale) and is being recomputed."""


@dataclass(frozen=True, eq=False)
class JointPlan:
    """A joint plan of N UAVs.

    ``starts`` / ``destinations`` (N,) flat lattice indices; ``points`` (N, K+1) and ``bands``
    (N, K+1) the planned point and band at every step (column 0: start, initial band; after
    arrival the destination and the last band); ``actions`` (N, K) the ``smart`` action of
    each step (move + 6 · switch; −1 after arrival; for ``optimal`` the move); ``expected``:
    :func:`~multiuav.optimum.joint_model.evaluate_joint` of the plan (per-UAV (N,) arrays);
    ``team_cost`` = Σ ``expected["cost"]``; ``info``: how it was made (``rounds``,
    ``stopped`` "converged" | "round_cap", ``tolerance``, ``costs_per_round``, ``seconds``,
    ``corridor``, ``selfish_team_cost``, ``runs`` per starting plan, …)."""

    scenario: Scenario
    band_policy: str
    objective: str
    starts: NDArray
    destinations: NDArray
    points: NDArray
    bands: NDArray
    actions: NDArray
    expected: dict
    team_cost: float
    info: dict = field(default_factory=dict)

    @property
    def n_uavs(self) -> int:
        return int(self.starts.size)

    @property
    def paths(self) -> JointPaths:
        return JointPaths(self.points, self.bands, self.destinations)

    def starts_m(self) -> NDArray:
        """(N, 3) starts in metres (for env reset options)."""
        return _metres(self.scenario, self.starts)

    def destinations_m(self) -> NDArray:
        """(N, 3) destinations in metres."""
        return _metres(self.scenario, self.destinations)


def _metres(scenario: Scenario, points: NDArray) -> NDArray:
    from multiuav.sim.problem import DecisionProblem

    lat = DecisionProblem(scenario, "smart").lattice
    return lat.to_metres(lat.coords[np.asarray(points)])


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


def _plan_capped(model: JointModel, dest: int, starts: NDArray):
    """The one-UAV K-capped smart optimum to ``dest`` (:func:`~multiuav.optimum.solve.
    plan_capped`, whichever simulator view it takes)."""
    params = inspect.signature(plan_capped).parameters
    if "problem" in params:
        view = model.problem
    else:  # older signature: a Simulator
        from multiuav.sim.core import Simulator

        view = Simulator(model.scenario, 1, "smart")
    return plan_capped("smart", model.objective, model.scenario, model.base, view, int(dest),
                       starts)


def alone_paths(model: JointModel, starts: NDArray, dests: NDArray
                ) -> tuple[NDArray, NDArray]:
    """(N, K+1) points and bands of each UAV's one-UAV exact smart optimum (MODEL §14), one
    plan per distinct destination, followed from the start on the initial band. The paths are
    kept in memory and, with the model's ``use_disk``, on disk per destination
    (``joint-alone-v<FORMAT>-<key>.npz``; they do not depend on the coupling)."""
    k_max = model.max_moves
    n = starts.size
    pts = np.empty((n, k_max + 1), dtype=np.intp)
    bds = np.empty((n, k_max + 1), dtype=np.intp)
    base_key = _alone_key(model)
    for d in np.unique(dests).tolist():
        uavs = np.flatnonzero(dests == d)
        key = f"{base_key}-{d}"
        known = _ALONE.get(key)
        path = _cache_path(model.cache_dir, hashlib.sha256(key.encode()).hexdigest(), "alone")
        if known is None and model.use_disk:
            known = _load_alone(path, key, k_max)
        known = known or {}
        todo = [int(s) for s in np.unique(starts[uavs]).tolist() if int(s) not in known]
        if todo:
            p_new, b_new = _follow_alone(model, d, np.array(todo, dtype=np.intp))
            known.update({s: (p_new[i], b_new[i]) for i, s in enumerate(todo)})
            if model.use_disk:
                _save_alone(path, key, known)
        _ALONE[key] = known
        while len(_ALONE) > 256:
            _ALONE.pop(next(iter(_ALONE)))
        for u in uavs.tolist():
            pts[u], bds[u] = known[int(starts[u])]
    return pts, bds


_ALONE: dict[str, dict[int, tuple[NDArray, NDArray]]] = {}


def _alone_key(model: JointModel) -> str:
    """What a one-UAV plan depends on: the scenario but its coupling, the objective, nodes."""
    fields = json.loads(model.scenario.to_json())
    fields["network"].pop("coupling", None)
    text = json.dumps({"format": JOINT_FORMAT_VERSION, "scenario": fields,
                       "objective": model.objective, "nodes": model.nodes},
                      sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def _follow_alone(model: JointModel, d: int, starts: NDArray) -> tuple[NDArray, NDArray]:
    k_max = model.max_moves
    nxt = model.lattice.next_point
    _, action, _ = _plan_capped(model, d, starts)
    timed = action.ndim == 3
    p = starts.copy()
    b = np.full(starts.size, model.initial_band, dtype=np.intp)
    pts = np.empty((starts.size, k_max + 1), dtype=np.intp)
    bds = np.empty((starts.size, k_max + 1), dtype=np.intp)
    pts[:, 0], bds[:, 0] = p, b
    done = np.zeros(starts.size, dtype=bool)
    for t in range(k_max):
        a = (action[action.shape[0] - 1 - t, b, p] if timed else action[b, p]).astype(np.intp)
        a = np.where(done, 0, a)
        b = np.where(done, b, b ^ (a >= 6))
        p = np.where(done, p, nxt[p, a % 6])
        pts[:, t + 1], bds[:, t + 1] = p, b
        done |= p == d
    return pts, bds


def _save_alone(path: Path, key: str, known: dict) -> None:
    starts = np.array(sorted(known), dtype=np.int64)
    pts = np.stack([known[s][0] for s in starts.tolist()])
    bds = np.stack([known[s][1] for s in starts.tolist()])

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps({"key": key})), starts=starts,
                                points=pts, bands=bds)

    atomic_write(path, write)


def _load_alone(path: Path, key: str, k_max: int) -> dict | None:
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            starts, pts, bds = data["starts"], data["points"], data["bands"]
        if meta.get("key") != key:
            raise ValueError("the file's key does not match")
        if pts.shape != (starts.size, k_max + 1) or bds.shape != pts.shape:
            raise ValueError(f"arrays of shape {pts.shape}, expected {(starts.size, k_max + 1)}")
        return {int(s): (pts[i].astype(np.intp), bds[i].astype(np.intp))
                for i, s in enumerate(starts.tolist())}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        warnings.warn(f"joint plan cache file {str(path)!r} is unusable ({exc}); recomputing "
                      "it", JointCacheWarning, stacklevel=3)
        return None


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
        progress: unused (the plans take seconds); for a uniform signature.
        model: a :class:`~multiuav.optimum.joint_model.JointModel` to reuse (its caches).

    ``info["alone"]``: each UAV's one-UAV expectations (:func:`alone_expected`).
    """
    del progress
    started = time.perf_counter()
    scenario, model, start, dest = _setup(scenario, starts, destinations, band_policy,
                                          objective, nodes, cache_dir, use_disk, model)
    if band_policy == "optimal":
        from multiuav.optimum.joint_oracle import oracle_selfish_plan

        return oracle_selfish_plan(model, start, dest, started)
    pts, bds = alone_paths(model, start, dest)
    alone = _alone_of_paths(model, pts, bds, dest)
    info = {"method": "selfish", "seconds": time.perf_counter() - started, "alone": alone}
    return _make_plan(model, "smart", start, dest, pts, bds, info)


def _make_plan(model: JointModel, band_policy: str, start, dest, pts, bds, info,
               expected=None) -> JointPlan:
    paths = JointPaths(pts, bds, dest)
    if expected is None:
        expected = evaluate_joint(model, paths)
    actions = path_actions(paths, model.lattice.next_point, model.max_moves)
    if band_policy == "optimal":
        actions = np.where(actions >= 0, actions % 6, -1)
    return JointPlan(model.scenario, band_policy, model.objective, start, dest, pts, bds,
                     actions, expected, float(expected["cost"].sum()), info)


# --------------------------------------------------------------------------- coordinated


class _Search:
    """Iterated best response on a joint plan (module docstring of joint_br)."""

    def __init__(self, model, dest, radius, slack, team, tol, bar):
        self.model, self.dest = model, dest
        self.radius, self.slack, self.team, self.tol, self.bar = radius, slack, team, tol, bar
        self.best_responses = 0
        self.corridor_states = 0
        self.max_prediction_error = 0.0

    def steps(self, pts, uavs):
        return arrival_steps(JointPaths(pts, pts, self.dest[uavs]), self.model.max_moves)[0]

    def team_cost(self, pts, bds, uavs=None) -> float:
        uavs = np.arange(self.dest.size) if uavs is None else np.asarray(uavs)
        if uavs.size == 0:
            return 0.0
        e = evaluate_joint(self.model, JointPaths(pts[uavs], bds[uavs], self.dest[uavs]))
        return float(e["cost"].sum())

    def respond(self, pts, bds, u, present):
        """u's best response to the UAVs ``present`` (bool (N,), u excluded)."""
        others = present.copy()
        others[u] = False
        o = np.flatnonzero(others)
        plans = OtherPlans.of(self.model, pts[o], bds[o], self.steps(pts[o], o))
        br = best_response(self.model, plans, pts[u], bds[u], int(self.dest[u]), self.radius,
                           self.slack, self.team)
        self.best_responses += 1
        self.corridor_states += br.corridor
        if self.bar is not None:
            self.bar.update()
        return br

    def sequential(self, pts, bds, order):
        """Prioritised planning: each UAV of ``order`` best-responds to those before it."""
        pts, bds = pts.copy(), bds.copy()
        present = np.zeros(self.dest.size, dtype=bool)
        for u in order:
            br = self.respond(pts, bds, u, present)
            pts[u], bds[u] = br.points, br.bands
            present[u] = True
        return pts, bds

    def improve(self, pts, bds, order, n_rounds):
        """Rounds of best responses in ``order`` until none improves the team cost by more
        than ``tol`` (converged) or ``n_rounds`` (round cap)."""
        pts, bds = pts.copy(), bds.copy()
        cost = self.team_cost(pts, bds)
        best = (cost, pts.copy(), bds.copy())
        per_round, stopped, rounds = [cost], "round_cap", 0
        everyone = np.ones(self.dest.size, dtype=bool)
        for _ in range(n_rounds):
            rounds += 1
            improved = False
            for u in order:
                br = self.respond(pts, bds, u, everyone)
                if br.current - br.value <= self.tol:
                    continue
                new_pts, new_bds = pts.copy(), bds.copy()
                new_pts[u], new_bds[u] = br.points, br.bands
                new_cost = self.team_cost(new_pts, new_bds)
                if self.team:
                    self.max_prediction_error = max(self.max_prediction_error, abs(
                        (cost - new_cost) - (br.current - br.value)))
                    accept = cost - new_cost > self.tol
                else:  # own-cost best response: the UAV's own gain decides
                    accept = True
                if accept:
                    pts, bds, cost, improved = new_pts, new_bds, new_cost, True
                    if cost < best[0]:
                        best = (cost, pts.copy(), bds.copy())
            per_round.append(cost)
            if not improved:
                stopped = "converged"
                break
        return best[1], best[2], best[0], {"rounds": rounds, "stopped": stopped,
                                           "costs_per_round": per_round}


def _orders(starts, n, selfish_costs, seed):
    out = {}
    for name in starts:
        if name == "selfish":
            out[name] = None
        elif name == "index":
            out[name] = list(range(n))
        elif name == "reverse":
            out[name] = list(range(n))[::-1]
        elif name == "cost":
            out[name] = np.argsort(-selfish_costs, kind="stable").tolist()
        elif name.startswith("random"):
            rng = np.random.default_rng([seed, len(out)])
            out[name] = rng.permutation(n).tolist()
        else:
            raise ValueError(f"unknown starting plan {name!r}: use 'selfish', 'index', "
                             "'reverse', 'cost' or 'random<k>'")
    return out


def coordinated_plan(scenario, starts, destinations, band_policy: str = "smart",
                     objective: str = "reward", n_rounds: int = 10, tol: float = 1e-6,
                     cache_dir=None, use_disk: bool = True, progress: bool = False,
                     radius: int = 2, slack: int = 4, team: bool = True,
                     restarts: tuple[str, ...] = DEFAULT_STARTS, seed: int = 0,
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
    options = {"n_rounds": int(n_rounds), "tol": float(tol), "radius": int(radius),
               "slack": int(slack), "team": bool(team), "restarts": list(restarts),
               "seed": int(seed)}
    key = _key(scenario, band_policy, objective, start, dest, nodes, options)
    path = _cache_path(cache_dir, key)
    if use_disk:
        loaded = _load(path, key, start.size, model.max_moves)
        if loaded is not None:
            pts, bds, info = loaded
            info.update(cached=True, seconds=time.perf_counter() - started)
            return _finish(model, band_policy, start, dest, pts, bds, info)
    if band_policy == "optimal":
        from multiuav.optimum.joint_oracle import oracle_coordinated

        pts, bds, info = oracle_coordinated(model, start, dest, options, progress)
    else:
        pts, bds, info = _coordinate(model, start, dest, options, progress)
    info.update(seconds=time.perf_counter() - started, cached=False)
    if use_disk:
        _save(path, key, pts, bds, info)
    return _finish(model, band_policy, start, dest, pts, bds, info)


def _finish(model, band_policy, start, dest, pts, bds, info) -> JointPlan:
    if band_policy == "optimal":
        from multiuav.optimum.joint_oracle import oracle_plan

        return oracle_plan(model, start, dest, pts, info)
    return _make_plan(model, band_policy, start, dest, pts, bds, info)


def _coordinate(model, start, dest, options, progress):
    n = start.size
    self_pts, self_bds = alone_paths(model, start, dest)
    selfish = evaluate_joint(model, JointPaths(self_pts, self_bds, dest))
    orders = _orders(options["restarts"], n, selfish["cost"], options["seed"])
    bar = None
    if progress:
        import sys

        from tqdm.auto import tqdm

        total = sum((n if o is not None else 0) + n * options["n_rounds"]
                    for o in orders.values())
        bar = tqdm(total=total, desc=f"joint plan N={n}", unit="best response",
                   file=sys.stderr)
    search = _Search(model, dest, options["radius"], options["slack"], options["team"],
                     options["tol"], bar)
    runs, best = {}, None
    for name, order in orders.items():
        t0 = time.perf_counter()
        if order is None:
            pts, bds = self_pts, self_bds
            order = list(range(n))
        else:
            pts, bds = search.sequential(self_pts, self_bds, order)
        pts, bds, cost, run = search.improve(pts, bds, order, options["n_rounds"])
        run.update(team_cost=cost, seconds=time.perf_counter() - t0)
        runs[name] = run
        if best is None or cost < best[0] - 1e-12:
            best = (cost, pts, bds, name)
    if bar is not None:
        bar.close()
    cost, pts, bds, name = best
    run = runs[name]
    info = {"method": "coordinated", "rounds": run["rounds"], "stopped": run["stopped"],
            "tolerance": options["tol"], "costs_per_round": run["costs_per_round"],
            "runs": runs, "best_start": name, "selfish_team_cost": float(selfish["cost"].sum()),
            "corridor": {"radius": options["radius"], "slack": options["slack"],
                         "states": search.corridor_states},
            "best_responses": search.best_responses, "team": options["team"],
            "max_prediction_error": search.max_prediction_error,
            "evaluations": model.evaluations}
    return pts, bds, info


# --------------------------------------------------------------------------- cache


def _key(scenario, band_policy, objective, start, dest, nodes, options) -> str:
    fields = {"format": JOINT_FORMAT_VERSION, "scenario": json.loads(scenario.to_json()),
              "band_policy": band_policy, "objective": objective,
              "starts": start.tolist(), "destinations": dest.tolist(), "nodes": nodes,
              "options": options}
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def _cache_path(cache_dir, key: str, kind: str = "plan") -> Path:
    from multiuav.physics.radiomap import default_cache_dir

    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return directory / f"joint-{kind}-v{JOINT_FORMAT_VERSION}-{key[:24]}.npz"


def _save(path: Path, key: str, pts, bds, info) -> None:
    meta = json.dumps({"key": key, "info": info}, default=_jsonable)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(meta), points=pts, bands=bds)

    atomic_write(path, write)


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.integer | np.floating | np.bool_):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


def _load(path: Path, key: str, n: int, k_max: int):
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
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
