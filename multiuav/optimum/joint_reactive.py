"""``reactive``: every UAV decides on what it sees now, on the exact model (MODEL §15).

The N-UAV rule a decentralised learner can at best represent when it sees its own state and the
cell loads (``load`` of :mod:`multiuav.envs.codec`), with a perfect radio map and no plan of the
others: at every step each flying UAV u takes the ``smart`` action a minimising

    c_t(a) = time + w · c(b', p' | n, activity) + switch cost + V_u(b', p')

where (p', b') is where a takes it, n and the activity are the time share and band activity
of MODEL §8 with the other UAVs at their *current* cells and bands (they move at the same
time; u cannot know where to), c the exact expected step cost (:class:`~multiuav.optimum.
joint_model.JointModel`) and V_u the cost to go of u's one-UAV optimum to its destination. All
UAVs decide at once. ``smart`` decisions depend on points and bands only, so the joint paths
are deterministic and their evaluation (:func:`~multiuav.optimum.joint_model.evaluate_joint`)
is exact.

It is a diagnostic, not a bound: it says how much of the gap between a learned
parameter-shared network and ``coordinated`` is the decentralised rule itself rather than the
learning (the CU learner's targets, :mod:`train.cu`, are this rule on the learned map).
"""

from __future__ import annotations

import time

import numpy as np

from multiuav.optimum.joint_model import JointModel, JointPlan, coupling_terms, make_plan
from multiuav.sim.lattice import N_MOVES

__all__ = ["reactive"]


def _values(model: JointModel, start: np.ndarray, dest: np.ndarray) -> dict[int, np.ndarray]:
    """The one-UAV smart optimum's cost to go per destination: (2, P), or (K, 2, P) for a
    time-indexed plan."""
    from multiuav.optimum.joint_alone import _plan_capped

    out = {}
    for d in np.unique(dest).tolist():
        value, _, _ = _plan_capped(model, int(d), start[dest == d])
        out[int(d)] = np.asarray(value)
    return out


def reactive(model: JointModel, start: np.ndarray, dest: np.ndarray) -> JointPlan:
    """The ``reactive`` joint plan of the UAVs from flat ``start`` to flat ``dest`` (N,)
    (module docstring); ``info``: ``method``, ``seconds``."""
    started = time.perf_counter()
    lk, nxt = model.links, model.lattice.next_point
    n, k_max = start.size, model.max_moves
    values = _values(model, start, dest)
    p = start.astype(np.intp).copy()
    b = np.full(n, model.initial_band, dtype=np.intp)
    flying = p != dest
    pts, bds = [p.copy()], [b.copy()]
    n_act = 2 * N_MOVES
    move = np.tile(np.arange(N_MOVES), 2)
    switch = np.repeat([0, 1], N_MOVES)
    for t in range(k_max):
        fly = np.flatnonzero(flying)
        if not fly.size:
            break
        cells = lk.serving_cell[b, p]
        f = fly.size
        cand_p = nxt[np.repeat(p[fly], n_act), np.tile(move, f)]  # (f·12,)
        cand_b = np.where(np.tile(switch, f) == 1, 1 - np.repeat(b[fly], n_act),
                          np.repeat(b[fly], n_act))
        groups = f * n_act
        # group g = (u, a): the other flying UAVs where they are, and u at its candidate
        owner = np.repeat(fly, n_act)
        other = np.tile(fly, groups).reshape(groups, f)
        keep = other != owner[:, None]
        o_cells = np.broadcast_to(cells[fly], (groups, f))[keep]
        o_bands = np.broadcast_to(b[fly], (groups, f))[keep]
        o_group = np.repeat(np.arange(groups), f - 1)
        gc = np.concatenate([o_cells, lk.serving_cell[cand_b, cand_p]])
        gb = np.concatenate([o_bands, cand_b])
        gg = np.concatenate([o_group, np.arange(groups)])
        share, act = coupling_terms(gc, gb, gg, groups, lk.n_cells, model.full_buffer)
        mine = slice(o_group.size, None)
        pf, cr = model.step_terms(cand_b, cand_p, share[mine], None if act is None
                                  else act[mine])
        ahead = np.empty(groups)
        for d, v in values.items():
            rows = np.flatnonzero(dest[owner] == d)
            vt = v if v.ndim == 2 else v[min(t + 1, v.shape[0] - 1)]
            ahead[rows] = np.where(cand_p[rows] == d, 0.0, vt[cand_b[rows], cand_p[rows]])
        cost = (model.time_cost + model.objective_cost(pf, cr)
                + model.switch_cost * np.tile(switch, f) + ahead)
        best = cost.reshape(f, n_act).argmin(axis=1)
        pick = np.arange(f) * n_act + best
        p[fly], b[fly] = cand_p[pick], cand_b[pick]
        flying &= p != dest
        pts.append(p.copy())
        bds.append(b.copy())
    info = {"method": "reactive", "seconds": time.perf_counter() - started}
    return make_plan(model, "smart", start, dest, np.array(pts).T, np.array(bds).T, info)
