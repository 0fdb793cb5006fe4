"""Exact expected step costs of N coupled UAVs (MODEL §8) and the exact evaluation of a fixed
joint plan (MODEL §15): the basis of the N-UAV yardsticks of :mod:`multiuav.optimum.joint`.

A step t (t = 1..K, after the t-th move) of a joint plan fixes, for every UAV u still flying at
its start (the set U_t; a UAV that arrives at step t is in U_t and leaves afterwards), its
point p_u, band b_u and so its serving cell k_u = ``LinkTables.serving_cell[b_u, p_u]``. Then
(MODEL §8) u's time share is τ_u = 1/n_u, ``n_u = |{v ∈ U_t : k_v = k_u}|`` (either band), and every
other cell j interferes with weight a_j on u's band: ``network_band`` a_j = (UAVs j serves on
u's band) / (UAVs j serves) for a busy cell, (UAVs of U_t on u's band) / ``|U_t|`` for an idle
one; ``full_buffer`` a_j = 1. The fading is independent of everything else, so u's rate is
R = (B / n_u) log2(1 + g_0 S / (N + Σ_j a_j g_j I_j)) and

    P(R < R_TH) and E[min(R_TH / R, c_max)]

are the one-UAV costs of :mod:`multiuav.optimum.costs` with interferer powers a_j I_j and
threshold n_u · R_TH (:func:`~multiuav.optimum.costs.link_costs`; exact to the quadrature's
error, 1e-4). Under ``full_buffer`` they depend on (band, point, n) only. Without fading they
are the indicator and the capped ratio of the rate the simulator computes, the same floating
point operations as :func:`multiuav.sim.coupling.evaluate`.

:class:`JointModel` holds one scenario's tables and caches every cost it computes (keys: band,
point, n and, under ``network_band``, the activity vector with the entries of non-interfering
cells set to 1). :func:`evaluate_joint` sums a joint plan's step costs: for ``smart`` plans
(deterministic paths) these are the exact expectations of the coupled model, whatever the
coupling.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from multiuav.config import BAND_NAMES, Scenario
from multiuav.optimum.costs import DEFAULT_NODES, _check_supported, link_costs
from multiuav.optimum.solve import FAILURE_SWITCH_COST, FAILURE_TRAVEL_COST, OBJECTIVES
from multiuav.sim.band_rules import OPTIMAL
from multiuav.sim.core import Simulator
from multiuav.sim.lattice import ActionCodec

__all__ = ["JointModel", "JointPaths", "JointPlan", "coupling_terms", "evaluate_joint",
           "make_plan", "path_actions"]


#: The smart action layout (move + 6 · switch) of every joint plan.
SMART_ACTIONS = ActionCodec(2)


@dataclass(frozen=True, eq=False)
class JointPaths:
    """Deterministic paths of N UAVs: ``points`` (N, T+1) flat lattice indices (column 0 the
    starts), ``bands`` (N, T+1) the band during each step (column 0 the initial band; a change
    from column t−1 to t is a switch at step t, applied before the move), ``destinations`` (N,)
    flat. After its arrival a UAV's columns repeat its destination and last band."""

    points: NDArray
    bands: NDArray
    destinations: NDArray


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


class JointModel:
    """One scenario's link tables and objective, with a cache of exact expected step costs.

    Args:
        scenario: the scenario (its coupling, threshold, fading; fixed beams only).
        objective: ``reward`` (λ1 + λ2 min(R_TH/R, c_max) + λ3 · switch per step) or
            ``failures`` (P(failure) + 1e-3 per move + 1e-3 per switch).
        nodes: quadrature nodes (:mod:`multiuav.optimum.costs`).
        cache_dir, use_disk: the disk cache of the one-UAV step costs
            (:func:`~multiuav.optimum.solve.get_step_costs`) and, with ``cache_plans``, of the
            one-UAV plans (:func:`~multiuav.optimum.joint_alone.alone_paths`).

    Attributes: ``links`` (:class:`~multiuav.sim.problem.LinkTables`), ``lattice``,
    ``problem`` (the simulator's), ``full_buffer``, ``fading``, ``max_moves`` (K),
    ``initial_band``, ``time_cost``, ``rate_weight``, ``switch_cost`` (the objective's per-step
    weights: step cost = time_cost + rate_weight · (c_rate or p_fail) + switch_cost · switch),
    ``base`` (the one-UAV :class:`~multiuav.optimum.StepCosts`, n = 1, a = 1).
    """

    def __init__(self, scenario: Scenario, objective: str = "reward", nodes: int = DEFAULT_NODES,
                 cache_dir=None, use_disk: bool = True, cache_plans: bool = True) -> None:
        from multiuav.optimum.solve import get_step_costs

        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        if any(b.beam != "fixed" for b in scenario.bands):
            raise NotImplementedError("the joint yardsticks need fixed beams (bands.*.beam = "
                                      "'fixed'): a steered beam couples the UAVs by direction")
        _check_supported(scenario)
        self.scenario = scenario
        self.objective = objective
        self.nodes = nodes
        self.cache_dir, self.use_disk = cache_dir, use_disk
        self.cache_plans = use_disk and cache_plans
        sim = Simulator(scenario, 1, "smart", cache_dir=cache_dir)
        self.links = sim.links
        self.lattice = sim.lattice
        self.problem = sim.problem
        self.full_buffer = scenario.network.coupling == "full_buffer"
        self.fading = bool(scenario.channel.fading)
        self.max_moves = int(scenario.episode.max_moves)
        self.initial_band = BAND_NAMES.index(scenario.episode.initial_band)
        r = scenario.reward
        if objective == "reward":
            self.time_cost, self.rate_weight, self.switch_cost = r.time, r.rate, r.switch
        else:
            self.time_cost, self.rate_weight = FAILURE_TRAVEL_COST, 1.0
            self.switch_cost = FAILURE_SWITCH_COST
        self.base, self.base_info = get_step_costs(scenario, nodes, cache_dir, use_disk)
        self.cap = float(self.links.rate_cost_cap)
        self._n_points = self.lattice.n_points
        self._shared: dict[int, NDArray] = {}  # n -> (2, 2, P) [p_fail | c_rate, band, point]
        self._active: dict[bytes, tuple[float, float]] = {}
        self._du_of_cell = np.arange(self.links.n_cells) // self.links.n_sectors
        self.evaluations = 0  # link cost evaluations done (quadrature), for the reports
        self.oracle_cache: dict[bytes, NDArray] = {}  # the optimal band rule's step terms

    # ------------------------------------------------------------------ step costs
    def step_terms(self, band, point, share, activity=None) -> tuple[NDArray, NDArray]:
        """Exact (p_fail, c_rate) (M,) of M steps: UAV on ``band`` (M,) at flat ``point`` (M,)
        sharing its cell with ``share`` (M,) ≥ 1 UAVs (itself included), every other cell j
        weighted by ``activity`` (M, C) (None: all 1, the ``full_buffer`` case)."""
        band = np.asarray(band, dtype=np.intp)
        point = np.asarray(point, dtype=np.intp)
        share = np.asarray(share, dtype=np.int64)
        m = band.size
        if not self.fading:
            return self._deterministic(band, point, share, activity)
        p_fail, c_rate = np.empty(m), np.empty(m)
        plain = np.ones(m, dtype=bool)
        if activity is not None:
            act = self._canonical(band, point, activity)
            plain = (act == 1.0).all(axis=1)
        for n in np.unique(share[plain]).tolist():
            rows = np.flatnonzero(plain & (share == n))
            table = self._shared_table(n, band[rows], point[rows])
            p_fail[rows] = table[0, band[rows], point[rows]]
            c_rate[rows] = table[1, band[rows], point[rows]]
        rows = np.flatnonzero(~plain)
        if rows.size:
            key_rows = np.ascontiguousarray(np.concatenate(
                [np.stack([band[rows], point[rows], share[rows]], 1).astype(float), act[rows]],
                axis=1))
            void = key_rows.view(np.dtype((np.void, key_rows.dtype.itemsize
                                           * key_rows.shape[1])))[:, 0]
            uniq, first, inverse = np.unique(void, return_index=True, return_inverse=True)
            keys = [k.tobytes() for k in uniq]
            cache = self._active
            missing = [i for i, k in enumerate(keys) if k not in cache]
            if missing:
                idx = rows[first[missing]]
                pf, cr = self._quadrature(band[idx], point[idx], share[idx], act[idx])
                for i, a, b in zip(missing, pf.tolist(), cr.tolist(), strict=True):
                    cache[keys[i]] = (a, b)
            vals = np.array([cache[k] for k in keys]).reshape(-1, 2)
            p_fail[rows], c_rate[rows] = vals[inverse, 0], vals[inverse, 1]
        return p_fail, c_rate

    def _canonical(self, band, point, activity) -> NDArray:
        """The activity with the entries of cells that do not interfere at (band, point) set to
        1 (they do not change the cost; one key for equal costs)."""
        interferer = self.links.interferer[band, point]  # (M, C)
        return np.where(interferer > 0, np.asarray(activity, dtype=float), 1.0)

    def _shared_table(self, n: int, band, point) -> NDArray:
        """The ``full_buffer`` costs with n sharers, filled where needed: (2, 2, P)."""
        if n == 1:
            return np.stack([self.base.p_fail, self.base.c_rate])
        table = self._shared.get(n)
        if table is None:
            table = self._shared[n] = np.full((2, 2, self._n_points), np.nan)
        need = np.isnan(table[0, band, point])
        if need.any():
            key = np.unique(band[need] * self._n_points + point[need])
            b, p = key // self._n_points, key % self._n_points
            pf, cr = self._quadrature(b, p, np.full(b.size, n), None)
            table[0, b, p], table[1, b, p] = pf, cr
        return table

    def _quadrature(self, band, point, share, activity) -> tuple[NDArray, NDArray]:
        """link_costs per band on the given steps (M,)."""
        lk = self.links
        p_fail, c_rate = np.empty(band.size), np.empty(band.size)
        for b in (0, 1):
            rows = np.flatnonzero(band == b)
            if not rows.size:
                continue
            p = point[rows]
            interferer = lk.interferer[b, p]
            if activity is not None:
                interferer = interferer * activity[rows]
            m_sig = np.where(lk.serving_los[b, p], lk.m_los[b], lk.m_nlos[b]).astype(int)
            if lk.m_los[b] == lk.m_nlos[b]:
                m_int = float(lk.m_los[b])
            else:
                los = lk.los[p][:, self._du_of_cell]
                m_int = np.where(los, lk.m_los[b], lk.m_nlos[b]).astype(float)
            ratio = share[rows] * lk.threshold_bps[b] / lk.bandwidth_hz[b]
            got = link_costs([(lk.signal[b, p], interferer, float(lk.noise_mw[b]), m_sig,
                               m_int)], ratio[None], self.cap, self.nodes)
            p_fail[rows], c_rate[rows] = got["p_fail"][0], got["c_rate"][0]
            self.evaluations += rows.size
        return p_fail, c_rate

    def _deterministic(self, band, point, share, activity) -> tuple[NDArray, NDArray]:
        """Without fading: the simulator's rate (multiuav.sim.coupling.evaluate's operations),
        its failure indicator and its rate cost."""
        lk = self.links
        interferer = lk.interferer[band, point]
        weight = interferer if activity is None else interferer * activity
        sinr = lk.signal[band, point] / (lk.noise_mw[band] + weight.sum(axis=-1))
        rate = ((1.0 / share) * lk.bandwidth_hz[band]) * np.log2(1.0 + sinr)
        threshold = lk.threshold_bps[band]
        fail = (rate < threshold).astype(float)
        cost = np.minimum(threshold, self.cap * rate) / np.maximum(rate, 1e-300)
        return fail, cost

    def objective_cost(self, p_fail, c_rate) -> NDArray:
        """The objective's radio term of a step: rate_weight · c_rate (reward) or p_fail."""
        return self.rate_weight * (c_rate if self.objective == "reward" else p_fail)

    # ------------------------------------------------------------------ points
    def flat_points(self, values, name: str) -> NDArray:
        """(N,) flat indices from (N, 3) metres or (N,) flat indices; ValueError naming
        ``name``."""
        arr = np.asarray(values)
        if arr.ndim == 1 and arr.size and np.issubdtype(arr.dtype, np.integer):
            if (arr < 0).any() or (arr >= self._n_points).any():
                raise ValueError(f"{name}: flat lattice indices must lie in [0, "
                                 f"{self._n_points}), got {arr.tolist()}")
            return arr.astype(np.intp)
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
            raise ValueError(f"{name} must be (N, 3) positions in metres or (N,) flat lattice "
                             f"indices, N >= 1; got shape {arr.shape}")
        try:
            idx = np.stack([self.problem.index_of_metres(row) for row in arr.astype(float)])
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
        return np.asarray(self.lattice.flat(idx), dtype=np.intp)

    def to_metres(self, points) -> NDArray:
        """(…, 3) metres of flat lattice points."""
        return self.lattice.to_metres(self.lattice.coords[np.asarray(points)])


def coupling_terms(cells: NDArray, bands: NDArray, group: NDArray, n_groups: int,
                   n_cells: int, full_buffer: bool) -> tuple[NDArray, NDArray | None]:
    """Time share and band activity of M flying UAV-steps (MODEL §8).

    ``cells``, ``bands`` (M,): serving cell and band of each; ``group`` (M,) in
    [0, n_groups): the steps that are one step of one episode (the set U). Returns ``share``
    (M,) n_u (UAVs of the group that the UAV's cell serves, itself included) and ``activity``
    (M, C) the weight a_j of every cell on the UAV's band (None under ``full_buffer``: all 1);
    the entry of the UAV's own cell is that cell's own band mix (it does not interfere)."""
    key = group * n_cells + cells
    served = np.bincount(key, minlength=n_groups * n_cells).reshape(n_groups, n_cells)
    share = served[group, cells]
    if full_buffer:
        return share, None
    on = np.bincount((group * 2 + bands) * n_cells + cells,
                     minlength=n_groups * 2 * n_cells).reshape(n_groups, 2, n_cells)
    size = np.bincount(group, minlength=n_groups).astype(float)
    band_tot = on.sum(axis=2).astype(float)  # (G, 2)
    busy = on[group, bands] / np.maximum(served[group], 1)  # (M, C)
    idle = band_tot[group, bands] / np.maximum(size[group], 1.0)  # (M,)
    return share, np.where(served[group] > 0, busy, idle[:, None])


def _paths(model: JointModel, paths) -> JointPaths:
    """Validate ``paths`` (JointPaths, or a tuple (points, bands[, destinations]); a 2-tuple
    takes each UAV's last point as its destination)."""
    if isinstance(paths, JointPaths):
        points, bands, dest = paths.points, paths.bands, paths.destinations
    elif isinstance(paths, tuple | list) and len(paths) in (2, 3):
        points, bands = paths[0], paths[1]
        dest = paths[2] if len(paths) == 3 else np.asarray(points)[:, -1]
    else:
        raise ValueError("paths must be JointPaths or a tuple (points (N, T+1), bands (N, T+1)"
                         "[, destinations (N,)])")
    points, bands = np.asarray(points), np.asarray(bands)
    if points.ndim != 2 or points.shape != bands.shape or points.shape[1] < 2:
        raise ValueError(f"points and bands must both be (N, T+1) with T >= 1, got shapes "
                         f"{points.shape} and {bands.shape}")
    if not (np.issubdtype(points.dtype, np.integer) and np.issubdtype(bands.dtype, np.integer)):
        raise ValueError("points and bands must be integer arrays")
    n, width = points.shape
    dest = np.asarray(dest, dtype=np.intp).reshape(-1)
    if dest.size != n:
        raise ValueError(f"destinations: expected {n} (one per UAV), got {dest.size}")
    if width - 1 > model.max_moves:
        raise ValueError(f"paths have {width - 1} moves, more than K = {model.max_moves}")
    if points.min() < 0 or points.max() >= model.lattice.n_points:
        raise ValueError("points must be flat lattice indices")
    if bands.min() < 0 or bands.max() > 1:
        raise ValueError("bands must be 0 (sub6) or 1 (mmwave)")
    if (dest < 0).any() or (dest >= model.lattice.n_points).any():
        raise ValueError("destinations must be flat lattice indices")
    if (points[:, 0] == dest).any():
        raise ValueError(f"UAV {int(np.flatnonzero(points[:, 0] == dest)[0])}: start equals "
                         "destination")
    out = JointPaths(points.astype(np.intp), bands.astype(np.intp), dest)
    steps, _ = arrival_steps(out, model.max_moves)
    nxt = model.lattice.next_point
    step_ok = (nxt[points[:, :-1]] == points[:, 1:, None]).any(axis=2)
    step_ok |= np.arange(width - 1)[None, :] >= steps[:, None]  # after arrival: ignored
    if not step_ok.all():
        u, t = np.argwhere(~step_ok)[0]
        raise ValueError(f"UAV {u}: point {points[u, t + 1]} at step {t + 1} is not one move "
                         f"from {points[u, t]}")
    return out


def arrival_steps(paths: JointPaths, max_moves: int) -> tuple[NDArray, NDArray]:
    """(N,) moves flown (the arrival step, or K) and (N,) bool arrived; ValueError if a path
    ends before both."""
    hit = paths.points[:, 1:] == paths.destinations[:, None]
    arrived = hit.any(axis=1)
    steps = np.where(arrived, hit.argmax(axis=1) + 1, max_moves)
    short = ~arrived & (paths.points.shape[1] - 1 < max_moves)
    if short.any():
        raise ValueError(f"UAV {int(np.flatnonzero(short)[0])}: the path ends after "
                         f"{paths.points.shape[1] - 1} moves, before its destination and "
                         f"before K = {max_moves}")
    return steps, arrived


def evaluate_joint(scenario: Scenario | JointModel, paths, objective: str = "reward",
                   per_step: bool = False) -> dict[str, NDArray]:
    """Exact expected metrics of one episode of the fixed ``smart`` joint plan ``paths`` in the
    coupled model of ``scenario`` (its ``network.coupling``), MODEL §8 and §15.

    Args:
        scenario: a :class:`~multiuav.config.Scenario` or a :class:`JointModel` (reuses its
            cost cache; its objective is then used).
        paths: :class:`JointPaths` or ``(points (N, T+1), bands (N, T+1))`` flat points and
            bands (column 0 the start and initial band; a UAV's destination is its last
            point) or ``(points, bands, destinations)``. Steps after a UAV's arrival are
            ignored; T ≤ K, and a path shorter than K must arrive.
        objective: ``reward`` or ``failures`` (the ``cost`` entry).
        per_step: also return the (N, K) step arrays ``step_p_fail``, ``step_c_rate``,
            ``step_share`` (n_u; 0 when not flying) and ``step_cost``.

    Returns (N,) float arrays: ``failures`` (expected failure steps), ``steps`` (moves flown),
    ``switches``, ``arrival`` (1 or 0), ``rate_cost`` (Σ E[min(R_TH/R, c_max)]), ``cost`` (the
    objective's expected cost: Σ time_cost + rate_weight · (c_rate | p_fail) + switch_cost ·
    switch) and ``return`` (the paper reward's expected return, −(λ1 steps + λ2 rate_cost +
    λ3 switches)). Exact: a smart plan's moves and bands do not depend on the fading.
    """
    model = scenario if isinstance(scenario, JointModel) else JointModel(scenario, objective)
    p = _paths(model, paths)
    n = p.points.shape[0]
    k_max = model.max_moves
    steps, arrived = arrival_steps(p, k_max)
    horizon = int(steps.max())
    pts = _pad(p.points, k_max)
    bds = _pad(p.bands, k_max)
    t_idx = np.arange(1, horizon + 1)
    flying = t_idx[None, :] <= steps[:, None]  # (N, H)
    u_of, t_of = np.nonzero(flying)
    point, band = pts[u_of, t_of + 1], bds[u_of, t_of + 1]
    cells = model.links.serving_cell[band, point]
    share, activity = coupling_terms(cells, band, t_of, horizon, model.links.n_cells,
                                     model.full_buffer)
    p_fail, c_rate = model.step_terms(band, point, share, activity)
    switched = (bds[u_of, t_of + 1] != bds[u_of, t_of]).astype(float)
    out = {"failures": np.bincount(u_of, p_fail, minlength=n),
           "steps": steps.astype(float), "switches": np.bincount(u_of, switched, minlength=n),
           "arrival": arrived.astype(float),
           "rate_cost": np.bincount(u_of, c_rate, minlength=n)}
    step_cost = (model.time_cost + model.objective_cost(p_fail, c_rate)
                 + model.switch_cost * switched)
    out["cost"] = np.bincount(u_of, step_cost, minlength=n)
    r = model.scenario.reward
    out["return"] = -(r.time * out["steps"] + r.rate * out["rate_cost"]
                      + r.switch * out["switches"])
    if per_step:
        for name, values in (("step_p_fail", p_fail), ("step_c_rate", c_rate),
                             ("step_share", share), ("step_cost", step_cost)):
            arr = np.zeros((n, k_max))
            arr[u_of, t_of] = values
            out[name] = arr
    return out


def _pad(arr: NDArray, k_max: int) -> NDArray:
    """(N, T+1) → (N, K+1), repeating the last column."""
    if arr.shape[1] == k_max + 1:
        return arr
    return np.concatenate([arr, np.repeat(arr[:, -1:], k_max + 1 - arr.shape[1], axis=1)], 1)


def make_plan(model: JointModel, band_policy: str, start, dest, pts, bds, info: dict,
              expected: dict | None = None) -> JointPlan:
    """The :class:`JointPlan` of paths ``pts`` / ``bds`` ((N, T+1) arrays, column 0 the starts;
    T < K: the last column is repeated), evaluated exactly unless ``expected`` is given;
    ``optimal`` plans keep the moves only as their actions."""
    pts, bds = _pad(np.asarray(pts), model.max_moves), _pad(np.asarray(bds), model.max_moves)
    paths = JointPaths(pts, bds, np.asarray(dest))
    if expected is None:
        expected = evaluate_joint(model, paths)
    actions = path_actions(paths, model.lattice.next_point, model.max_moves)
    if band_policy == OPTIMAL:  # its actions are the moves only
        actions = np.where(actions >= 0, SMART_ACTIONS.move(actions), -1)
    return JointPlan(model.scenario, band_policy, model.objective, start, paths.destinations,
                     pts, bds, actions, expected, float(expected["cost"].sum()), info)


def path_actions(paths: JointPaths, next_point: NDArray, max_moves: int) -> NDArray:
    """(N, K) smart actions (move + 6 · switch; the lowest move index that reaches the next
    point) that fly ``paths``; −1 after each UAV's arrival."""
    n = paths.points.shape[0]
    steps, _ = arrival_steps(paths, max_moves)
    pts, bds = _pad(paths.points, max_moves), _pad(paths.bands, max_moves)
    hit = next_point[pts[:, :-1]] == pts[:, 1:, None]  # (N, K, 6)
    move = hit.argmax(axis=2)
    switch = bds[:, 1:] != bds[:, :-1]
    actions = move + 6 * switch
    actions[np.arange(max_moves)[None, :] >= steps[:, None]] = -1
    return actions.reshape(n, max_moves)


def _metres(scenario: Scenario, points: NDArray) -> NDArray:
    from multiuav.sim.problem import DecisionProblem

    lat = DecisionProblem(scenario, "smart").lattice
    return lat.to_metres(lat.coords[np.asarray(points)])
