"""One UAV's best response to the others' fixed time-indexed plans (MODEL §15), on a corridor.

Given the other UAVs' plans (their point and band at every step, hence their serving cells),
every step t fixes for UAV u (MODEL §8): the share it would get in cell k, n = 1 + (others
that k serves at t), and, under ``network_band``, one activity vector per band b,
a_j = (others j serves on b) / (others j serves) for a busy cell and (others on b + 1) /
(others flying + 1) for an idle one (u itself on b). So u's exact expected step cost at
(t, p, b) is the one-UAV Nakagami law with interferers a_j I_j and threshold n R_TH
(:class:`~multiuav.optimum.joint_model.JointModel`). With ``team=True`` the cost u re-plans on
also holds what u does to the others at t: their exact expected costs with u in cell k on band
b minus without u (the share it takes from the UAVs of k; under ``network_band`` the busy
cell's band mix and the idle cells' network mix it changes), a function of (t, k, b) only. The
sum over u's steps of both is then exactly the change of the team cost, so the best response
is exact **on the corridor** it searches.

Corridor (the approximation of the best response; every plan it returns is evaluated
exactly): the states (t, p) with p within lattice (Manhattan, 3-D) distance ``radius`` of u's
current path at some step τ with |τ − t| ≤ ``slack``, reachable from the start in t moves and
able to reach the destination in the K − t moves left; both bands everywhere. With a radius
that covers the lattice and a slack of K it is the exact time-indexed best response.

Backward DP over t = K..0 on the corridor (arrival within K enforced; V = 0 at the
destination), the 12 smart actions, ties to the lowest action (no switch, then the lowest
move), then the path forward from (start, initial band).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.optimum.joint_model import SMART_ACTIONS, JointModel

__all__ = ["BestResponse", "OtherPlans", "best_response"]


@dataclass(frozen=True)
class OtherPlans:
    """The fixed plans of the other UAVs, per step t = 0..K (row 0 unused): ``served``
    (K+1, C) UAVs each cell serves, ``on`` (K+1, 2, C) per band, ``size`` (K+1,) UAVs
    flying, ``band_tot`` (K+1, 2); and their flying steps as rows ``t``, ``uav``, ``point``,
    ``band``, ``cell`` (R,)."""

    served: NDArray
    on: NDArray
    size: NDArray
    band_tot: NDArray
    t: NDArray
    uav: NDArray
    point: NDArray
    band: NDArray
    cell: NDArray

    @classmethod
    def of(cls, model: JointModel, points: NDArray, bands: NDArray, steps: NDArray
           ) -> OtherPlans:
        """From padded (M, K+1) points and bands of M UAVs and their (M,) moves flown."""
        k_max, n_cells = model.max_moves, model.links.n_cells
        t_idx = np.arange(k_max + 1)
        flying = (t_idx[None, :] >= 1) & (t_idx[None, :] <= np.asarray(steps)[:, None])
        uav, t = np.nonzero(flying)
        point, band = points[uav, t], bands[uav, t]
        cell = model.links.serving_cell[band, point]
        served = np.bincount(t * n_cells + cell, minlength=(k_max + 1) * n_cells)
        on = np.bincount((t * 2 + band) * n_cells + cell, minlength=(k_max + 1) * 2 * n_cells)
        on = on.reshape(k_max + 1, 2, n_cells)
        return cls(served.reshape(k_max + 1, n_cells), on,
                   np.bincount(t, minlength=k_max + 1), on.sum(axis=2), t, uav, point, band,
                   cell)


@dataclass(frozen=True)
class BestResponse:
    """u's best path on the corridor: ``points`` (K+1,), ``bands`` (K+1,) (padded after
    arrival), ``steps`` (moves), ``value`` (its DP cost: u's own expected objective cost plus,
    with ``team``, the change it causes in the others' costs), ``current`` (the same for the
    path it started from), ``corridor`` (states (t, p) searched)."""

    points: NDArray
    bands: NDArray
    steps: int
    value: float
    current: float
    corridor: int


def _ball(radius: int) -> NDArray:
    r = np.arange(-radius, radius + 1)
    off = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    return off[np.abs(off).sum(axis=1) <= radius]


def corridor(model: JointModel, path: NDArray, dest: int, radius: int, slack: int
             ) -> list[NDArray]:
    """The corridor's points per step t = 0..K (module docstring) around the padded path
    (K+1,) flat points."""
    lat = model.lattice
    k_max = model.max_moves
    shape = np.array(lat.shape)
    coords = lat.coords[path]  # (K+1, 3)
    start_c, dest_c = lat.coords[path[0]], lat.coords[dest]
    wide = radius >= int(shape.sum()) or (2 * radius + 1) ** 3 > 8 * lat.n_points
    if not wide:
        cand = coords[:, None, :] + _ball(radius)[None]  # (K+1, B, 3)
        inside = np.all((cand >= 0) & (cand < shape), axis=-1)
        flat = np.where(inside, cand @ lat.strides, -1)
    everything = np.arange(lat.n_points)
    out = [np.array([path[0]], dtype=np.intp)]
    for t in range(1, k_max + 1):
        lo, hi = max(0, t - slack), min(k_max, t + slack)
        if radius >= int(shape.sum()):
            pts = everything
        elif wide:  # distances from every point to the window's path points
            d = np.abs(lat.coords[:, None, :] - coords[None, lo:hi + 1]).sum(axis=2)
            pts = everything[d.min(axis=1) <= radius]
        else:
            pts = np.unique(flat[lo:hi + 1])
            pts = pts[pts >= 0]
        c = lat.coords[pts]
        ok = (np.abs(c - start_c).sum(axis=1) <= t) & (np.abs(c - dest_c).sum(axis=1)
                                                       <= k_max - t)
        out.append(pts[ok])
    return out


def _own_activity(model: JointModel, others: OtherPlans) -> NDArray | None:
    """(K+1, 2, C) the activity seen by u on each band at each step (None: full buffer)."""
    if model.full_buffer:
        return None
    busy = others.on / np.maximum(others.served, 1)[:, None, :]
    idle = (others.band_tot + 1.0) / (others.size + 1.0)[:, None]  # (K+1, 2)
    return np.where((others.served > 0)[:, None, :], busy, idle[:, :, None])


def _team_delta(model: JointModel, others: OtherPlans, t: NDArray, cell: NDArray,
                band: NDArray) -> NDArray:
    """(O,) the change of the others' expected objective cost at step t[o] when u is in
    ``cell[o]`` on ``band[o]`` instead of absent (exact, MODEL §8)."""
    n_opt = t.size
    # each option against every other UAV flying at its step (rows of ``others`` by step)
    order = np.argsort(others.t, kind="stable")
    counts = np.bincount(others.t, minlength=model.max_moves + 1)
    first = np.concatenate([[0], np.cumsum(counts)])
    reps = counts[t]
    if reps.sum() == 0:
        return np.zeros(n_opt)
    opt = np.repeat(np.arange(n_opt), reps)
    offset = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
    row = order[first[t][opt] + offset]
    ts, kv, bv, pv = others.t[row], others.cell[row], others.band[row], others.point[row]
    ku, bu = cell[opt], band[opt]
    share0 = others.served[ts, kv]
    share1 = share0 + (kv == ku)
    if model.full_buffer:
        move = share1 != share0
        d = np.zeros(opt.size)
        if move.any():
            pf0, cr0 = model.step_terms(bv[move], pv[move], share0[move])
            pf1, cr1 = model.step_terms(bv[move], pv[move], share1[move])
            d[move] = model.objective_cost(pf1, cr1) - model.objective_cost(pf0, cr0)
        return np.bincount(opt, d, minlength=n_opt)
    served = others.served[ts]  # (R, C)
    on = others.on[ts, bv]  # (R, C) others on v's band
    idle0 = others.band_tot[ts, bv] / np.maximum(others.size[ts], 1)
    act0 = np.where(served > 0, on / np.maximum(served, 1), idle0[:, None])
    at_k = np.arange(served.shape[1])[None, :] == ku[:, None]
    served1 = served + at_k
    on1 = on + at_k * (bu == bv)[:, None]
    idle1 = (others.band_tot[ts, bv] + (bu == bv)) / (others.size[ts] + 1.0)
    act1 = np.where(served1 > 0, on1 / np.maximum(served1, 1), idle1[:, None])
    pf0, cr0 = model.step_terms(bv, pv, share0, act0)
    pf1, cr1 = model.step_terms(bv, pv, share1, act1)
    d = model.objective_cost(pf1, cr1) - model.objective_cost(pf0, cr0)
    return np.bincount(opt, d, minlength=n_opt)


def best_response(model: JointModel, others: OtherPlans, path: NDArray, bands: NDArray,
                  dest: int, radius: int = 2, slack: int = 4, team: bool = True
                  ) -> BestResponse:
    """UAV u's best (point, band) path on the corridor around its current padded ``path``
    (K+1,) / ``bands`` (K+1,) to flat ``dest``, given the other UAVs' plans ``others``
    (module docstring). ``team``: re-plan on the team's cost (u's own plus the change of the
    others'), else on u's own cost."""
    k_max = model.max_moves
    lk = model.links
    tube = corridor(model, path, dest, radius, slack)
    local = np.unique(np.concatenate(tube))
    n_loc = local.size
    nbr = np.searchsorted(local, model.lattice.next_point[local])
    nbr = np.minimum(nbr, n_loc - 1)
    nbr = np.where(local[nbr] == model.lattice.next_point[local], nbr, n_loc)  # n_loc: outside
    is_dest = local == dest
    # step costs of every corridor state (t >= 1), both bands
    t_rows = np.concatenate([np.full(p.size, t) for t, p in enumerate(tube) if t >= 1])
    p_rows = np.concatenate(tube[1:])
    l_rows = np.searchsorted(local, p_rows)
    t2, p2, l2 = (np.concatenate([x, x]) for x in (t_rows, p_rows, l_rows))
    b2 = np.repeat([0, 1], t_rows.size)
    cell = lk.serving_cell[b2, p2]
    share = 1 + others.served[t2, cell]
    act = _own_activity(model, others)
    pf, cr = model.step_terms(b2, p2, share, None if act is None else act[t2, b2])
    radio = model.objective_cost(pf, cr)
    if team and others.t.size:
        key = (t2 * 2 + b2) * lk.n_cells + cell
        uniq, inv = np.unique(key, return_inverse=True)
        tk, bk, kk = uniq // (2 * lk.n_cells), uniq // lk.n_cells % 2, uniq % lk.n_cells
        radio = radio + _team_delta(model, others, tk, kk, bk)[inv]
    cost = np.full((k_max + 1, 2, n_loc + 1), np.inf)
    cost[t2, b2, l2] = radio + model.time_cost
    sc = model.switch_cost
    value = np.full((2, n_loc + 1), np.inf)
    value[:, :n_loc][:, is_dest] = 0.0  # at step K only the destination counts
    actions = np.zeros((k_max, 2, n_loc), dtype=np.int8)
    cont = np.zeros((2, n_loc + 1))
    for t in range(k_max - 1, -1, -1):
        cont[:, :n_loc] = np.where(is_dest, 0.0, value[:, :n_loc])
        cont[:, n_loc] = np.inf
        arrive = cost[t + 1] + cont  # (2, L+1): step t+1 arriving at (b', p')
        options = arrive[:, nbr]  # (2, L, 6)
        move = options.argmin(axis=2)
        best = np.take_along_axis(options, move[..., None], 2)[..., 0]  # (2, L)
        switched = best[::-1] + sc
        switch = switched < best
        new = np.where(switch, switched, best)
        actions[t] = np.where(switch, move[::-1] + 6, move)
        value = np.full((2, n_loc + 1), np.inf)
        value[:, :n_loc] = new
    start_l = int(np.searchsorted(local, path[0]))
    b0 = int(bands[0])
    total = float(value[b0, start_l])
    # the current path's DP cost (it lies in the corridor)
    cur = 0.0
    for t in range(1, k_max + 1):
        li = int(np.searchsorted(local, path[t]))
        cur += cost[t, bands[t], li] + sc * (bands[t] != bands[t - 1])
        if path[t] == dest:
            break
    pts, bds = np.empty(k_max + 1, dtype=np.intp), np.empty(k_max + 1, dtype=np.intp)
    pts[0], bds[0] = path[0], b0
    li, b, steps = start_l, b0, k_max
    for t in range(k_max):
        a = int(actions[t, b, li])
        move, switch = SMART_ACTIONS.decode(a)
        b ^= bool(switch)
        li = int(nbr[li, move])
        pts[t + 1], bds[t + 1] = local[li], b
        if local[li] == dest:
            steps = t + 1
            pts[t + 2:], bds[t + 2:] = dest, b
            break
    return BestResponse(pts, bds, steps, total, cur, int(sum(p.size for p in tube)))
