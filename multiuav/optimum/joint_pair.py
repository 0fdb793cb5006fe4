"""A joint move of two UAVs: their best pair of paths in a time window, the others fixed
(MODEL §15).

Single-UAV best responses stop at plans that no one UAV can improve alone, e.g. two UAVs in one
cell that would both have to leave it (change band, or time) for either to gain. The pair
move re-plans UAVs u and v *together*: a backward DP over the joint state (t, s_u, s_v), each
s a (point, band) of its corridor (:func:`~multiuav.optimum.joint_br.corridor`) or "arrived",
with the team's exact step cost of the joint state: u's cost given v and the others, v's given
u and the others, and the change of the others' costs (MODEL §8; coupling within a step only).
The window [t0, t1]: the states at t0 − 1 are the current ones, and at t1 each UAV is back on
its current plan (or has arrived), so the rest of the plan is unchanged and its cost too. With
corridors covering the lattice and the whole episode, and two UAVs, this is the exact joint
optimum. Per step the joint minimisation is separable (the switch costs add up): first over
v's 12 actions, then over u's, (N_u · N_v · 12) each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.optimum.joint_br import OtherPlans, corridor
from multiuav.optimum.joint_model import SMART_ACTIONS, JointModel

__all__ = ["PairResponse", "pair_response"]


@dataclass(frozen=True)
class PairResponse:
    """The best joint paths of the pair: ``points`` (2, K+1), ``bands`` (2, K+1), ``value``
    and ``current`` (the window's team cost of the new and the current paths), ``states``
    (joint states searched)."""

    points: NDArray
    bands: NDArray
    value: float
    current: float
    states: int


class _Side:
    """One UAV's states per step of the window: (point, band) pairs and the "arrived" state
    (the last index)."""

    def __init__(self, model, path, bands, dest, steps, t0, t1, radius, slack):
        k_max = model.max_moves
        self.dest, self.t0, self.t1 = int(dest), t0, t1
        lat = model.lattice
        tube = corridor(model, path, int(dest), radius, slack)
        begin = lat.coords[path[t0 - 1]]
        end = lat.coords[path[min(t1, k_max)]]
        self.arrives = steps <= t1
        self.points, self.keys = {}, {}
        for t in range(t0 - 1, t1 + 1):
            if t == t0 - 1:
                pts = np.array([path[t0 - 1]])
            else:
                pts = tube[t]
                c = lat.coords[pts]
                ok = (np.abs(c - begin).sum(axis=1) <= t - t0 + 1) & (
                    np.abs(c - end).sum(axis=1) <= t1 - t)
                pts = pts[ok]
            if t == t0 - 1:
                pts_b = np.array([pts[0]]), np.array([bands[t0 - 1]])
            else:
                pts_b = np.repeat(pts, 2), np.tile([0, 1], pts.size)
            self.points[t] = pts_b
            self.keys[t] = pts_b[0] * 2 + pts_b[1]
        self.start_band = int(bands[t0 - 1])
        self.end_state = None if self.arrives else (int(path[t1]), int(bands[t1]))

    def size(self, t):
        return self.keys[t].size + 1  # + arrived

    def transitions(self, model, t):
        """(S_t, 12) next-state index at t + 1 (−1 impossible) and (12,) switch flags."""
        pts, bds = self.points[t]
        n_next = self.keys[t + 1].size
        nxt = model.lattice.next_point[pts]  # (S, 6)
        move, sw = SMART_ACTIONS.decode(SMART_ACTIONS.all())
        p2 = nxt[:, move]  # (S, 12)
        b2 = bds[:, None] ^ sw[None, :]
        key = p2 * 2 + b2
        order = np.argsort(self.keys[t + 1])
        sorted_keys = self.keys[t + 1][order]
        pos = np.minimum(np.searchsorted(sorted_keys, key), max(n_next - 1, 0))
        found = (sorted_keys[pos] == key) if n_next else np.zeros(key.shape, dtype=bool)
        out = np.where(found, order[pos] if n_next else -1, -1)
        at_dest = pts == self.dest
        out[at_dest] = -1
        out[at_dest, 0] = n_next  # arrived: to the arrived state, no switch
        done = np.full((1, 12), -1)
        done[0, 0] = n_next
        return np.concatenate([out, done]), sw


def _classes(model, side: _Side, t):
    """Per state of ``side`` at t: (cell, band) class index and the classes (k, b) (the last
    class -1 = absent)."""
    pts, bds = side.points[t]
    cell = model.links.serving_cell[bds, pts]
    key = np.concatenate([cell * 2 + bds, [-1]])
    uniq, inv = np.unique(key, return_inverse=True)
    return inv, uniq


def _own(model, others: OtherPlans, t, pts, bds, mate):
    """(S, M) objective radio cost of a UAV at (pts, bds) (S,) at step t, given the others and
    its mate in class mate[m] = cell * 2 + band, or −1 (absent)."""
    lk = model.links
    s, m = pts.size, mate.size
    if s == 0:
        return np.zeros((0, m))
    cell = lk.serving_cell[bds, pts]
    p = np.repeat(pts, m)
    b = np.repeat(bds, m)
    k = np.repeat(cell, m)
    mk, mb = np.tile(mate // 2, s), np.tile(mate % 2, s)
    present = np.tile(mate >= 0, s)
    share = 1 + others.served[t, k] + (present & (mk == k))
    act = None
    if not model.full_buffer:
        n_cells = lk.n_cells
        at = present[:, None] & (np.arange(n_cells)[None, :] == mk[:, None])
        served = others.served[t][None, :] + at
        on = others.on[t][b] + at * (mb == b)[:, None]
        idle = (others.band_tot[t][b] + present * (mb == b) + 1.0) / (others.size[t] + present
                                                                      + 1.0)
        act = np.where(served > 0, on / np.maximum(served, 1), idle[:, None])
    pf, cr = model.step_terms(b, p, share, act)
    return model.objective_cost(pf, cr).reshape(s, m)


def _others(model, others: OtherPlans, t, cls_u, cls_v):
    """(A, B) change of the others' objective cost at step t with u in class cls_u[a] and v
    in cls_v[b] (cell * 2 + band, or −1 absent), against both absent."""
    rows = np.flatnonzero(others.t == t)
    a, b = cls_u.size, cls_v.size
    if rows.size == 0:
        return np.zeros((a, b))
    lk = model.links
    n_cells = lk.n_cells
    kv, bv, pv = others.cell[rows], others.band[rows], others.point[rows]
    combos = np.stack(np.meshgrid(cls_u, cls_v, indexing="ij"), -1).reshape(-1, 2)  # (A·B, 2)
    c = np.repeat(combos, rows.size, axis=0)
    kw, bw, pw = (np.tile(x, len(combos)) for x in (kv, bv, pv))
    served = np.tile(others.served[t], (c.shape[0], 1)).astype(float)
    on = others.on[t][bw].astype(float)
    share = others.served[t, kw].astype(float)
    extra_size = np.zeros(c.shape[0])
    extra_on = np.zeros(c.shape[0])
    base_pf, base_cr = model.step_terms(bv, pv, others.served[t, kv], None if model.full_buffer
                                        else _act(others, t, bv, served[:rows.size],
                                                  on[:rows.size], 0.0, 0.0))
    for j in (0, 1):
        cls = c[:, j]
        present = cls >= 0
        k, bb = cls // 2, cls % 2
        at = present[:, None] & (np.arange(n_cells)[None, :] == k[:, None])
        served += at
        on += at * (bb == bw)[:, None]
        share += present & (k == kw)
        extra_size += present
        extra_on += present & (bb == bw)
    act = None if model.full_buffer else _act(others, t, bw, served, on, extra_on, extra_size)
    pf, cr = model.step_terms(bw, pw, share.astype(np.int64), act)
    d = model.objective_cost(pf, cr) - np.tile(model.objective_cost(base_pf, base_cr),
                                               len(combos))
    return d.reshape(len(combos), rows.size).sum(axis=1).reshape(a, b)


def _act(others, t, band, served, on, extra_on, extra_size):
    idle = (others.band_tot[t][band] + extra_on) / np.maximum(others.size[t] + extra_size, 1)
    return np.where(served > 0, on / np.maximum(served, 1), idle[:, None])


def pair_response(model: JointModel, others: OtherPlans, paths, bands, dests, steps,
                  t0: int, t1: int, radius: int = 2, slack: int = 4) -> PairResponse:
    """The best joint paths of UAVs u and v (rows 0, 1 of ``paths`` / ``bands`` (2, K+1),
    ``dests`` (2,), ``steps`` (2,) moves flown) in the window of steps [t0, t1] given the
    other UAVs' plans (module docstring). Both must fly at step t0 (t0 ≤ steps)."""
    k_max = model.max_moves
    if not 1 <= t0 <= t1 <= k_max or min(steps) < t0:
        raise ValueError(f"window [{t0}, {t1}] must lie in [1, K] with both UAVs flying at t0")
    sides = [_Side(model, paths[i], bands[i], dests[i], int(steps[i]), t0, t1, radius, slack)
             for i in (0, 1)]
    su, sv = sides
    sc, tc = model.switch_cost, model.time_cost
    # step costs of every joint state at t0..t1
    cost = {}
    for t in range(t0, t1 + 1):
        inv_u, cls_u = _classes(model, su, t)
        inv_v, cls_v = _classes(model, sv, t)
        pu, bu = su.points[t]
        pv, bv = sv.points[t]
        own_u = _own(model, others, t, pu, bu, cls_v) + tc  # (Su, Cv)
        own_v = _own(model, others, t, pv, bv, cls_u) + tc  # (Sv, Cu)
        own_u = np.vstack([own_u, np.zeros((1, cls_v.size))])  # arrived: no cost
        own_v = np.vstack([own_v, np.zeros((1, cls_u.size))])
        oth = _others(model, others, t, cls_u, cls_v)
        cost[t] = own_u[:, inv_v] + own_v[:, inv_u].T + oth[inv_u][:, inv_v]
    # end condition at t1
    value = np.full((su.size(t1), sv.size(t1)), np.inf)
    ends = []
    for side in sides:
        if side.arrives:
            pts, _ = side.points[t1]
            ok = np.concatenate([pts == side.dest, [True]])
        else:
            pts, bds = side.points[t1]
            ok = np.concatenate([(pts == side.end_state[0]) & (bds == side.end_state[1]),
                                 [False]])
        ends.append(ok)
    value[np.ix_(ends[0], ends[1])] = 0.0
    arg_u, arg_v = {}, {}
    for t in range(t1 - 1, t0 - 2, -1):
        arrive = cost[t + 1] + value  # (Su', Sv')
        arrive = np.pad(arrive, ((0, 1), (0, 1)), constant_values=np.inf)  # -1: impossible
        nu, swu = su.transitions(model, t)
        nv, swv = sv.transitions(model, t)
        # over v's actions: m1[su', sv] = min_a arrive[su', nv[sv, a]] + sc swv[a]
        opt_v = arrive[:, nv] + sc * (swv[None, None, :] & (nv[None] < sv.size(t + 1) - 1))
        av = opt_v.argmin(axis=2)
        m1 = np.take_along_axis(opt_v, av[..., None], 2)[..., 0]  # (Su'+1, Sv)
        opt_u = m1[nu] + sc * (swu[None, :, None] & (nu[:, :, None] < su.size(t + 1) - 1))
        au = opt_u.argmin(axis=1)  # (Su, Sv)
        value = np.take_along_axis(opt_u, au[:, None, :], 1)[:, 0, :]
        arg_u[t], arg_v[t] = au, av
    # forward from the current states at t0 - 1 (index 0 of each side)
    total = float(value[0, 0])
    out_p = np.array(paths, dtype=np.intp, copy=True)
    out_b = np.array(bands, dtype=np.intp, copy=True)
    iu = iv = 0
    for t in range(t0 - 1, t1):
        nu, _ = su.transitions(model, t)
        nv, _ = sv.transitions(model, t)
        a_u = int(arg_u[t][iu, iv])
        iu2 = int(nu[iu, a_u])
        a_v = int(arg_v[t][iu2, iv])
        iv2 = int(nv[iv, a_v])
        for r, side, i2 in ((0, su, iu2), (1, sv, iv2)):
            if i2 < side.size(t + 1) - 1:
                out_p[r, t + 1] = side.points[t + 1][0][i2]
                out_b[r, t + 1] = side.points[t + 1][1][i2]
            else:
                out_p[r, t + 1] = side.dest
                out_b[r, t + 1] = out_b[r, t]
        iu, iv = iu2, iv2
    for r, side in enumerate(sides):
        if side.arrives:  # the rest of the episode at the destination
            out_p[r, t1 + 1:] = side.dest
            out_b[r, t1 + 1:] = out_b[r, t1]
    # the window cost of the current paths, for the prediction
    current = 0.0
    for t in range(t0, t1 + 1):
        idx = []
        for r, side in enumerate(sides):
            if t > steps[r]:
                idx.append(side.size(t) - 1)
                continue
            hit = np.flatnonzero((side.points[t][0] == paths[r][t])
                                 & (side.points[t][1] == bands[r][t]))
            idx.append(int(hit[0]) if hit.size else -1)
            current += sc * float(bands[r][t] != bands[r][t - 1])
        if min(idx) < 0:
            current = float("inf")
            break
        current += float(cost[t][idx[0], idx[1]])
    states = int(sum(su.size(t) * sv.size(t) for t in range(t0, t1 + 1)))
    return PairResponse(out_p, out_b, total, current, states)
