"""The oracle's mean-field step terms (MODEL §15, ``multiuav.optimum.joint_oracle``): the share
law against enumeration, and the batched terms against one step at a time."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import multiuav
from multiuav.optimum import joint_oracle as jo
from multiuav.optimum.joint_model import JointModel

STARTS = [(200.0, 200.0, 60.0), (220.0, 180.0, 60.0), (150.0, 250.0, 80.0),
          (300.0, 200.0, 60.0)]


def _enumerated_law(k0, k1, c0, c1, q):
    """The law of (others in k0, others in k1) by summing over every band choice."""
    o = q.size
    law = np.zeros((k0.size, o + 1, o + 1))
    for bands in itertools.product((0, 1), repeat=o):
        prob = np.prod([q[v] if b else 1.0 - q[v] for v, b in enumerate(bands)])
        cells = np.array([c1[v] if b else c0[v] for v, b in enumerate(bands)], dtype=int)
        for r in range(k0.size):
            law[r, (cells == k0[r]).sum(), (cells == k1[r]).sum()] += prob
    return law


@pytest.mark.parametrize("seed", range(4))
def test_share_law_is_the_law_of_every_band_choice(seed):
    rng = np.random.default_rng(seed)
    o, r = 5, 7
    c0, c1 = rng.integers(0, 3, o), rng.integers(0, 3, o)  # 3 cells: UAVs meet often
    q = rng.random(o)
    q[0] = 0.0  # a UAV surely on sub-6
    k0, k1 = rng.integers(0, 3, r), rng.integers(0, 3, r)
    law = jo._share_law(k0, k1, c0, c1, q)
    np.testing.assert_allclose(law, _enumerated_law(k0, k1, c0, c1, q), atol=1e-14)
    np.testing.assert_allclose(law.sum(axis=(1, 2)), 1.0, atol=1e-14)


def test_share_law_of_every_uav_among_the_others_is_each_rows_own_law():
    """``skip``: row u is UAV u's law among the others, to the last bit."""
    rng = np.random.default_rng(7)
    f = 6
    c0, c1 = rng.integers(0, 3, f), rng.integers(0, 3, f)
    q = rng.random(f)
    together = jo._share_law(c0, c1, c0, c1, q, skip=np.arange(f))
    for u in range(f):
        o = np.arange(f) != u
        alone = jo._share_law(c0[u:u + 1], c1[u:u + 1], c0[o], c1[o], q[o])
        np.testing.assert_array_equal(together[u], alone[0])


def test_mean_activity_counts_the_idle_cells_with_the_product_over_the_others():
    rng = np.random.default_rng(3)
    f, n_cells = 5, 4

    class Links:
        pass

    model = type("Model", (), {"links": Links()})()
    model.links.n_cells = n_cells
    c0, c1 = rng.integers(0, n_cells, f), rng.integers(0, n_cells, f)
    q = rng.random(f)
    act = jo._mean_activity(model, c0, c1, q)
    for u in range(f):
        for j in range(n_cells):
            others = [v for v in range(f) if v != u]
            on = np.array([sum((1 - q[v]) * (c0[v] == j) for v in others),
                           sum(q[v] * (c1[v] == j) for v in others)])
            none = np.prod([1 - (1 - q[v]) * (c0[v] == j) - q[v] * (c1[v] == j)
                            for v in others])
            idle = np.array([sum(1 - q[v] for v in others) + 1,
                             sum(q[v] for v in others) + 1]) / f
            want = (1 - none) * on / on.sum() + none * idle if on.sum() > 0 else idle
            np.testing.assert_allclose(act[u, :, j], want, atol=1e-12)


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_batched_step_terms_are_the_one_step_terms(coupling):
    """A best response asks for every step's terms in one batch; each is what it would be
    alone, to rounding (numpy's vectorised exp and log can round an element differently by
    its place in the array)."""
    scenario = multiuav.get_scenario("tiny", {"network": {"coupling": coupling}})
    model = JointModel(scenario, "reward", use_disk=False)
    pts = model.flat_points(STARTS, "starts")
    rng = np.random.default_rng(0)
    q = rng.random(len(STARTS))
    flying = np.array([True, True, False, True])
    nxt = model.lattice.next_point
    specs = [(pts, q, flying, None), (pts, q, flying, (1, nxt[pts[1]])),
             (nxt[pts, 2], 1 - q, flying, None), (pts, q, ~flying | (q > 0.5), (0, pts[:1]))]
    alone = [jo._step_costs(model, p, qq, fl, query) for p, qq, fl, query in specs]
    model.oracle_cache.clear()
    together = jo._many_step_costs(model, [jo._step_rows(model, p, qq, fl, query)
                                           for p, qq, fl, query in specs])
    for a, b in zip(alone, together, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-13, atol=1e-15)
