"""Joint plans with the failure-aware oracle band (``optimal``, MODEL §10) for N UAVs:
mean-field evaluation and coordination (MODEL §15).

With the oracle the band is random: after each move it picks, from u's two instantaneous rates
at the new point with the other UAVs' bands held at their values before the decision, the band
of MODEL §10. A joint plan here fixes each UAV's *moves* (an open-loop path; the band stays the
oracle's), so positions are deterministic and a plan flies through
:class:`~multiuav.optimum.joint_policy.JointPlanPolicy` like a smart one.

Evaluation (:func:`evaluate_oracle`). One UAV alone: its band is a Markov chain along the path
(keep probability ``oracle_keep`` per (band, point)); carrying its law forward is exact. N > 1,
mean field — three stated approximations:

1. the UAVs' bands are independent (each UAV's law is carried forward on its own);
2. within a step the others' bands are those before the decision, for u's decision *and* for
   u's rate (the simulator re-evaluates the rate after every UAV's decision);
3. ``network_band``: every other cell's band activity is its expected band mix
   (:func:`_mean_activity`; exact where at most one other UAV can be in the cell), and u's
   cost is taken at that activity (the time shares are not approximated: the law of the
   number of UAVs in each of u's two candidate cells is convolved exactly from the others'
   band laws).

Given the shares (n0, n1) and the activities, u's step is exact: the two bands' rates are
independent, threshold n_b R_TH, interferers a_j I_j (:func:`~multiuav.optimum.costs.
link_costs` with ``oracle=True``). Without fading every law is a point mass and the evaluation
is the simulator's own run (exact). The error of the mean field against flights is measured
(MODEL §15).

Coordination (:func:`oracle_coordinated`): rounds of single-UAV best responses over moves on
the corridor of :mod:`multiuav.optimum.joint_br` — a time-indexed shortest path whose step cost
at (t, p) is u's mean-field cost with its band law of the current plan, plus the change it
causes in the others' mean-field costs at t — each kept only if the mean-field team cost drops
by more than ``tol``. ``selfish`` here is each UAV's best open-loop path alone (the same search
with no others, from its one-UAV smart path), flown together.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from multiuav.optimum.costs import link_costs
from multiuav.optimum.joint_alone import alone_paths
from multiuav.optimum.joint_br import corridor
from multiuav.optimum.joint_model import JointModel, JointPaths, JointPlan, _pad, arrival_steps

__all__ = ["evaluate_oracle", "oracle_coordinated", "oracle_plan", "oracle_selfish_plan"]


# --------------------------------------------------------------------------- step terms


def oracle_terms(model: JointModel, point, n0, n1, act0=None, act1=None):
    """Exact oracle terms of M steps at flat ``point`` (M,) with time shares n0, n1 (M,) on
    the two bands and activities ``act0``, ``act1`` (M, C) (None: all 1): (p_fail (2, M),
    keep (2, M) P(the oracle keeps b | arriving on b), rate (2, M) its expected rate cost)."""
    point = np.asarray(point, dtype=np.intp)
    n = np.stack([np.asarray(n0), np.asarray(n1)]).astype(np.int64)
    m = point.size
    acts = [act0, act1]
    lk = model.links
    if not model.fading:
        return _deterministic(model, point, n, acts)
    canon = [np.ones((m, lk.n_cells)) if a is None else
             np.where(lk.interferer[b, point] > 0, a, 1.0) for b, a in enumerate(acts)]
    rows = np.ascontiguousarray(np.concatenate([point[:, None], n.T, canon[0], canon[1]], 1)
                                .astype(float))
    void = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1])))[:, 0]
    uniq, first, inverse = np.unique(void, return_index=True, return_inverse=True)
    keys = [k.tobytes() for k in uniq]
    cache = model.oracle_cache
    missing = [i for i, k in enumerate(keys) if k not in cache]
    if missing:
        idx = first[missing]
        got = _quadrature(model, point[idx], n[:, idx], [c[idx] for c in canon])
        for j, i in enumerate(missing):
            cache[keys[i]] = got[:, :, j]
    vals = np.stack([cache[k] for k in keys])[inverse]  # (M, 3, 2)
    return vals[:, 0].T, vals[:, 1].T, vals[:, 2].T


def _quadrature(model, point, n, acts) -> NDArray:
    lk = model.links
    links = []
    for b in (0, 1):
        m_sig = np.where(lk.serving_los[b, point], lk.m_los[b], lk.m_nlos[b]).astype(int)
        if lk.m_los[b] == lk.m_nlos[b]:
            m_int = float(lk.m_los[b])
        else:
            los = lk.los[point][:, np.arange(lk.n_cells) // lk.n_sectors]
            m_int = np.where(los, lk.m_los[b], lk.m_nlos[b]).astype(float)
        links.append((lk.signal[b, point], lk.interferer[b, point] * acts[b],
                      float(lk.noise_mw[b]), m_sig, m_int))
    ratio = n * (lk.threshold_bps / lk.bandwidth_hz)[:, None]
    got = link_costs(links, ratio, model.cap, model.nodes, oracle=True)
    model.evaluations += point.size
    return np.stack([got["p_fail"], got["oracle_keep"], got["oracle_rate_cost"]])  # (3, 2, M)


def _deterministic(model, point, n, acts):
    """Without fading: the rates on both bands and the oracle's deterministic choice."""
    lk = model.links
    fail, rate_ratio = np.empty((2, point.size)), np.empty((2, point.size))
    for b in (0, 1):
        interferer = lk.interferer[b, point]
        weight = interferer if acts[b] is None else interferer * acts[b]
        sinr = lk.signal[b, point] / (lk.noise_mw[b] + weight.sum(axis=-1))
        rate = ((1.0 / n[b]) * lk.bandwidth_hz[b]) * np.log2(1.0 + sinr)
        fail[b] = rate < lk.threshold_bps[b]
        rate_ratio[b] = rate / lk.threshold_bps[b]
    cost = np.minimum(1.0 / np.maximum(rate_ratio, 1e-300), model.cap)
    keep = np.empty((2, point.size))
    for b in (0, 1):
        o = 1 - b
        switch = fail[b].astype(bool) & (~fail[o].astype(bool) | (rate_ratio[o] > rate_ratio[b]))
        keep[b] = ~switch
    rate = np.stack([np.where(keep[b] > 0, cost[b], cost[1 - b]) for b in (0, 1)])
    return fail, keep, rate


# --------------------------------------------------------------------------- mean field


def _share_law(k0, k1, c0, c1, q, skip=None) -> NDArray:
    """(R, O+1, O+1) law of (x0, x1) = other UAVs in cells k0[r], k1[r] (R,) when each other
    UAV v is on band 1 with probability q[v] (O,) and then in cell c1[v], else in c0[v].
    ``skip`` (R,): row r leaves UAV skip[r] out (every UAV's own row among all of them; the
    law is then (R, O, O))."""
    r, o = k0.size, q.size
    law = np.zeros((r, o + 2, o + 2))
    law[:, 0, 0] = 1.0
    shifted = np.zeros((4, r, o + 2, o + 2))  # law moved by (da, db) at index da + 2 db
    rows = np.arange(r)
    for v in range(o):
        shifted[0] = law
        shifted[1, :, 1:, :] = law[:, :-1, :]
        shifted[2, :, :, 1:] = law[:, :, :-1]
        shifted[3, :, 1:, 1:] = law[:, :-1, :-1]
        nxt = np.zeros_like(law)
        for prob, cell in ((1.0 - q[v], c0[v]), (q[v], c1[v])):
            if prob <= 0:
                continue
            nxt += prob * shifted[(cell == k0) + 2 * (cell == k1), rows]
        if skip is not None:
            own = skip == v
            nxt[own] = law[own]
        law = nxt
    top = o + 1 if skip is None else o
    return law[:, :top, :top]


def _mean_activity(model, c0, c1, q) -> NDArray:
    """(F, 2, C) the activity a_j^o seen by each of F flying UAVs on option o (approximation
    3): cell j's expected band mix, P(j serves another UAV) · E[others on o in j] / E[others
    in j] + P(j serves none) · (E[others on o] + 1) / F (exact where at most one other UAV
    can be in j); the UAVs on band 1 with probability q (F,), then in cell c1, else c0."""
    n_cells = model.links.n_cells
    f = q.size
    p_in = np.zeros((f, n_cells, 2))
    p_in[np.arange(f), c0, 0] += 1.0 - q
    p_in[np.arange(f), c1, 1] += q
    total = p_in.sum(axis=0)  # (C, 2)
    others = total[None] - p_in  # (F, C, 2) expected others in j on o
    absent = 1.0 - p_in.sum(axis=2)  # (F, C) P(v not in j)
    # P(no other UAV in j): the product over the others v != u, in their order (u's own
    # factor set to 1, which leaves the product exact)
    none = np.prod(np.where(np.eye(f, dtype=bool)[:, :, None], 1.0, absent[None]), axis=1)
    on_o = np.stack([(1.0 - q).sum() - (1.0 - q), q.sum() - q], axis=1)  # (F, 2)
    idle = (on_o + 1.0) / f  # (F, 2)
    m = others.sum(axis=2)  # (F, C)
    mix = others / np.maximum(m, 1e-300)[..., None]
    act = np.where((m > 0)[..., None], (1.0 - none)[..., None] * mix
                   + none[..., None] * idle[:, None, :], idle[:, None, :])
    return act.transpose(0, 2, 1)


def _step_costs(model, pts, q_prev, flying, query=None):
    """Mean-field step terms at one step of the flying UAVs (``pts`` (N,) points, ``q_prev``
    (N,) P(band 1) before the decision): dict of (N,) ``fail``, ``switch``, ``rate``,
    ``q`` (P(band 1) after). ``query``: (u, points (R,)) — the same terms of UAV u at other
    points instead (for its best response), returned as (R,) arrays."""
    return _many_step_costs(model, [_step_rows(model, pts, q_prev, flying, query)])[0]


def _step_rows(model, pts, q_prev, flying, query=None) -> dict:
    """What :func:`_step_costs` asks of :func:`oracle_terms`: the rows (point, shares,
    activities) with their weights and owners, and how to put the answers together."""
    lk = model.links
    uavs = np.flatnonzero(flying)
    c0_all, c1_all = lk.serving_cell[0, pts], lk.serving_cell[1, pts]
    if not model.full_buffer:
        activity = _mean_activity(model, c0_all[uavs], c1_all[uavs], q_prev[uavs])
    if query is None:  # every flying UAV at its own point, the others around it: one law
        law = _share_law(c0_all[uavs], c1_all[uavs], c0_all[uavs], c1_all[uavs],
                         q_prev[uavs], skip=np.arange(uavs.size))
        owner, x0, x1 = np.nonzero(law > 1e-15)
        point = pts[uavs[owner]]
        who = owner  # the row's UAV, as an index into uavs
    else:  # UAV u at each of the query's points
        u, points = query
        o = uavs[uavs != u]
        k0, k1 = lk.serving_cell[0, points], lk.serving_cell[1, points]
        law = _share_law(k0, k1, c0_all[o], c1_all[o], q_prev[o])
        owner, x0, x1 = np.nonzero(law > 1e-15)
        point = points[owner]
        who = np.full(owner.size, np.flatnonzero(uavs == u)[0])
    spec = {"point": point, "n0": 1 + x0, "n1": 1 + x1, "w": law[owner, x0, x1],
            "owner": owner, "uavs": uavs, "query": query, "q_prev": q_prev}
    if not model.full_buffer:  # the activity each row's UAV sees
        spec["act0"], spec["act1"] = activity[who, 0], activity[who, 1]
    return spec


def _many_step_costs(model, specs: list[dict]) -> list[dict]:
    """:func:`_step_costs` of several :func:`_step_rows` specs, with one :func:`oracle_terms`
    call for all their rows (the same terms, computed once where rows repeat)."""
    cat = {k: np.concatenate([s[k] for s in specs]) for k in ("point", "n0", "n1")
           + (() if model.full_buffer else ("act0", "act1"))}
    pf, keep, rate = oracle_terms(model, cat["point"], cat["n0"], cat["n1"], cat.get("act0"),
                                  cat.get("act1"))
    bounds = np.cumsum([0] + [s["point"].size for s in specs])
    return [_finish(s, pf[:, lo:hi], keep[:, lo:hi], rate[:, lo:hi])
            for s, lo, hi in zip(specs, bounds[:-1], bounds[1:], strict=True)]


def _finish(spec: dict, pf, keep, rate) -> dict:
    """The step terms of one :func:`_step_rows` spec from its rows' oracle terms."""
    w, owner, query, uavs, q_prev = (spec[k] for k in ("w", "owner", "query", "uavs",
                                                       "q_prev"))
    n_out = uavs.size if query is None else query[1].size
    q_u = q_prev[uavs] if query is None else np.full(n_out, q_prev[query[0]])

    def agg(x):
        return np.bincount(owner, w * x, minlength=n_out)

    out = {"fail": agg(pf[0] * pf[1]),
           "switch": (1 - q_u) * agg(1 - keep[0]) + q_u * agg(1 - keep[1]),
           "rate": (1 - q_u) * agg(rate[0]) + q_u * agg(rate[1]),
           "q": (1 - q_u) * agg(1 - keep[0]) + q_u * agg(keep[1])}
    if query is not None:
        return out
    full = {}
    for k, v in out.items():
        arr = np.zeros(q_prev.size) if k != "q" else q_prev.copy()
        arr[uavs] = v
        full[k] = arr
    return full


def evaluate_oracle(model: JointModel, points: NDArray, dests: NDArray) -> dict[str, NDArray]:
    """Expected metrics of the oracle joint plan with moves ``points`` (N, T+1) to ``dests``
    (N,): the keys of :func:`~multiuav.optimum.joint_model.evaluate_joint` and ``band_prob``
    (N, K+1) P(mmWave) after each step (mean field; exact for one UAV and without fading)."""
    k_max = model.max_moves
    pts = _pad(np.asarray(points, dtype=np.intp), k_max)
    dests = np.asarray(dests, dtype=np.intp)
    steps, arrived = arrival_steps(JointPaths(pts, pts, dests), k_max)
    n = dests.size
    if not model.fading:
        return _simulate(model, pts, dests, steps, arrived)
    q = np.zeros((n, k_max + 1))
    q[:, 0] = model.initial_band
    acc = {k: np.zeros(n) for k in ("fail", "switch", "rate")}
    for t in range(1, int(steps.max()) + 1):
        flying = steps >= t
        got = _step_costs(model, pts[:, t], q[:, t - 1], flying)
        for k in acc:
            acc[k] += got[k]
        q[:, t] = np.where(flying, got["q"], q[:, t - 1])
    return _metrics(model, steps, arrived, acc["fail"], acc["rate"], acc["switch"], q)


def _metrics(model, steps, arrived, fail, rate, switch, q):
    r = model.scenario.reward
    out = {"failures": fail, "steps": steps.astype(float), "switches": switch,
           "arrival": arrived.astype(float), "rate_cost": rate}
    out["cost"] = model.time_cost * out["steps"] + model.objective_cost(fail, rate) \
        + model.switch_cost * switch
    out["return"] = -(r.time * out["steps"] + r.rate * rate + r.switch * switch)
    out["band_prob"] = q
    return out


def _simulate(model, pts, dests, steps, arrived):
    """Without fading: the simulator's deterministic run of the moves (exact)."""
    from multiuav.sim.core import Simulator
    from multiuav.sim.reward import REWARD_TERMS

    n, k_max = dests.size, model.max_moves
    sim = Simulator(model.scenario, n, "optimal")
    coords = model.lattice.coords
    state = sim.reset(0, starts={u: coords[pts[u, 0]] for u in range(n)},
                      destinations={u: coords[dests[u]] for u in range(n)})
    nxt = model.lattice.next_point
    moves = (nxt[pts[:, :-1]] == pts[:, 1:, None]).argmax(axis=2)  # (N, K)
    fail, rate, switch = np.zeros(n), np.zeros(n), np.zeros(n)
    q = np.zeros((n, k_max + 1))
    q[:, 0] = state.band
    col = REWARD_TERMS.index("rate")
    while state.flying.any():
        t = int(state.t)
        res = sim.step(state, moves[:, t])
        fail += res.failure
        rate -= res.terms[:, col]
        switch += res.switched
        q[:, t + 1] = state.band
    for t in range(1, k_max + 1):
        q[:, t] = np.where(steps >= t, q[:, t], q[:, t - 1])
    return _metrics(model, steps, arrived, fail, rate, switch, q)


# --------------------------------------------------------------------------- best response


def _objective(model, terms) -> NDArray:
    return model.objective_cost(terms["fail"], terms["rate"]) + model.switch_cost * terms[
        "switch"]


def oracle_best_response(model: JointModel, u: int, pts: NDArray, dests: NDArray,
                         steps: NDArray, q: NDArray, radius: int, slack: int,
                         team: bool = True) -> tuple[NDArray, float, float]:
    """UAV u's best moves on its corridor given the others' paths ``pts`` (N, K+1) and the
    band laws ``q`` (N, K+1) of the current plan (module docstring): (new padded path (K+1,),
    its DP cost, the current path's DP cost)."""
    k_max = model.max_moves
    tube = corridor(model, pts[u], int(dests[u]), radius, slack)
    local = np.unique(np.concatenate(tube))
    n_loc = local.size
    nxt = model.lattice.next_point[local]
    nbr = np.minimum(np.searchsorted(local, nxt), n_loc - 1)
    nbr = np.where(local[nbr] == nxt, nbr, n_loc)
    cost = np.full((k_max + 1, n_loc + 1), np.inf)
    others_flying = steps[None, :] >= np.arange(k_max + 1)[:, None]  # (K+1, N)
    # every step's terms in one batch: u's own at each corridor point and, for the team
    # cost, the others' without u and with u in each of its candidate cell pairs
    specs, plan = [], []
    for t in range(1, k_max + 1):
        points = tube[t]
        if points.size == 0:
            continue
        flying = others_flying[t].copy()
        flying[u] = True
        qt = q[:, t - 1].copy()
        specs.append(_step_rows(model, pts[:, t], qt, flying, query=(u, points)))
        entry = {"t": t, "points": points, "own": len(specs) - 1}
        if team and (flying.sum() > 1):
            entry.update(_team_delta_rows(model, u, pts[:, t], qt, flying, points, specs))
        plan.append(entry)
    got = _many_step_costs(model, specs) if specs else []
    for entry in plan:
        c = _objective(model, got[entry["own"]])
        if "others" in entry:
            c = c + _team_delta(model, entry, got)
        cost[entry["t"], np.searchsorted(local, entry["points"])] = c + model.time_cost
    is_dest = local == dests[u]
    value = np.where(is_dest, 0.0, np.inf)
    moves = np.zeros((k_max, n_loc), dtype=np.int8)
    for t in range(k_max - 1, -1, -1):
        cont = np.append(np.where(is_dest, 0.0, value), np.inf)
        arrive = cost[t + 1] + cont
        options = arrive[nbr]  # (L, 6)
        moves[t] = options.argmin(axis=1)
        value = np.take_along_axis(options, moves[t][:, None].astype(np.intp), 1)[:, 0]
    li = int(np.searchsorted(local, pts[u, 0]))
    total = float(value[li])
    path = np.empty(k_max + 1, dtype=np.intp)
    path[0] = pts[u, 0]
    for t in range(k_max):
        li = int(nbr[li, moves[t, li]])
        path[t + 1] = local[li]
        if local[li] == dests[u]:
            path[t + 2:] = dests[u]
            break
    current = 0.0
    for t in range(1, int(steps[u]) + 1):
        current += cost[t, int(np.searchsorted(local, pts[u, t]))]
    return path, total, current


def _team_delta_rows(model, u, pts_t, q_t, flying, points, specs: list) -> dict:
    """The :func:`_step_rows` specs (appended to ``specs``) of the change of the others'
    mean-field costs at one step with u at each of ``points`` (its band law q_t[u]) instead of
    absent, a function of u's two candidate cells: the others without u, then with u in each
    distinct cell pair; returns where they are (for :func:`_team_delta`)."""
    lk = model.links
    without = flying.copy()
    without[u] = False
    specs.append(_step_rows(model, pts_t, q_t, without))
    base = len(specs) - 1
    key = lk.serving_cell[0, points] * lk.n_cells + lk.serving_cell[1, points]
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    for j in first.tolist():
        moved = pts_t.copy()
        moved[u] = points[j]
        specs.append(_step_rows(model, moved, q_t, flying))
    return {"others": np.flatnonzero(without), "base": base, "inv": inv}


def _team_delta(model, entry: dict, got: list) -> NDArray:
    """(R,) the change of the others' costs of :func:`_team_delta_rows`' entry, from the
    step terms ``got`` of its specs."""
    others, base = entry["others"], entry["base"]
    before = _objective(model, got[base])[others].sum()
    n_pairs = int(entry["inv"].max()) + 1
    delta = np.array([_objective(model, got[base + 1 + i])[others].sum() - before
                      for i in range(n_pairs)])
    return delta[entry["inv"]]


# --------------------------------------------------------------------------- plans


def _search(model, start, dest, pts, options, others_absent=False):
    """Rounds of oracle best responses from the moves ``pts`` (N, K+1); the best plan met."""
    n = dest.size
    tol = options["tol"]
    known: dict = {}  # the evaluations of the plans met (the same moves, the same numbers)

    def evaluate(p, rows):
        key = (tuple(rows), p[rows].tobytes())
        if key not in known:
            if len(known) > 4 * n:
                known.clear()
            known[key] = evaluate_oracle(model, p[rows], dest[rows])
        return known[key]

    def team(p):
        if others_absent:
            return sum(float(evaluate(p, [u])["cost"][0]) for u in range(n))
        return float(evaluate(p, list(range(n)))["cost"].sum())

    cost = team(pts)
    per_round, stopped, rounds, moves = [cost], "round_cap", 0, 0
    for _ in range(options["n_rounds"]):
        rounds += 1
        improved = False
        for u in range(n):
            rows = [u] if others_absent else list(range(n))
            e = evaluate(pts, rows)
            steps = e["steps"].astype(int)
            i = rows.index(u)
            new, value, current = oracle_best_response(
                model, i, pts[rows], dest[rows], steps, e["band_prob"], options["radius"],
                options["slack"], team=options["team"])
            moves += 1
            if current - value <= tol:
                continue
            cand = pts.copy()
            cand[u] = new
            new_cost = team(cand)
            if cost - new_cost > tol:
                pts, cost, improved = cand, new_cost, True
        per_round.append(cost)
        if not improved:
            stopped = "converged"
            break
    return pts, cost, {"rounds": rounds, "stopped": stopped, "costs_per_round": per_round,
                       "best_responses": moves}


def _alone_oracle_paths(model, start, dest, options, progress=False):
    """Each UAV's best open-loop path alone (the search with no others, from its one-UAV
    smart path)."""
    pts, _ = alone_paths(model, start, dest, progress)
    opts = {**options, "team": False}
    pts, _, info = _search(model, start, dest, pts, opts, others_absent=True)
    return pts, info


def oracle_selfish_plan(model: JointModel, start, dest, started: float,
                        progress: bool = False):
    """:func:`~multiuav.optimum.joint.selfish_plan` for ``optimal``."""
    opts = {"n_rounds": 10, "tol": 1e-6, "radius": 2, "slack": 4, "team": False}
    pts, info = _alone_oracle_paths(model, start, dest, opts, progress)
    alone = [evaluate_oracle(model, pts[u:u + 1], dest[u:u + 1]) for u in range(dest.size)]
    alone = {k: np.concatenate([a[k] for a in alone]) for k in alone[0] if k != "band_prob"}
    info = {"method": "selfish", "alone": alone, "alone_search": info,
            "seconds": time.perf_counter() - started, "approximation": "mean field"}
    return oracle_plan(model, start, dest, pts, info)


def oracle_coordinated(model: JointModel, start, dest, options, progress):
    """:func:`~multiuav.optimum.joint.coordinated_plan` for ``optimal``: (points, bands,
    info); ``bands`` holds the most likely band of each step (information only)."""
    pts, alone_info = _alone_oracle_paths(model, start, dest, options, progress)
    selfish = float(evaluate_oracle(model, pts, dest)["cost"].sum())
    pts, _, info = _search(model, start, dest, pts, options)
    e = evaluate_oracle(model, pts, dest)
    bands = (e["band_prob"] > 0.5).astype(np.intp)
    info.update(method="coordinated", tolerance=options["tol"], selfish_team_cost=selfish,
                corridor={"radius": options["radius"], "slack": options["slack"]},
                team=options["team"], alone_search=alone_info, approximation="mean field",
                evaluations=model.evaluations, best_start="selfish")
    return pts, bands, info


def oracle_plan(model: JointModel, start, dest, pts, info):
    """A :class:`~multiuav.optimum.joint.JointPlan` of the oracle moves ``pts``."""
    pts = _pad(np.asarray(pts, dtype=np.intp), model.max_moves)
    e = evaluate_oracle(model, pts, dest)
    bands = (e["band_prob"] > 0.5).astype(np.intp)
    steps, _ = arrival_steps(JointPaths(pts, pts, dest), model.max_moves)
    nxt = model.lattice.next_point
    actions = (nxt[pts[:, :-1]] == pts[:, 1:, None]).argmax(axis=2)
    actions[np.arange(model.max_moves)[None, :] >= steps[:, None]] = -1
    expected = {k: v for k, v in e.items() if k != "band_prob"}
    info = {**info, "band_prob": e["band_prob"]}
    return JointPlan(model.scenario, "optimal", model.objective, start, dest, pts, bands,
                     actions, expected, float(expected["cost"].sum()), info)
