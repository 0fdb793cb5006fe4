"""The generic planners against brute force on small hand-made lattices (MODEL §14)."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from multiuav.optimum import plan_blind, plan_oracle, plan_smart
from multiuav.sim.lattice import _move_table

SHAPE = (3, 2, 1)  # 6 points; moves in z are always blocked (they stay and cost a step)
COORDS, NEXT = _move_table(SHAPE)
P = len(COORDS)
DEST = 5  # (2, 1, 0)


def _costs(seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 2.0, size=(2, P)), rng.uniform(0.05, 0.95, size=(2, P))


def _smart_brute(cost, tc, sc, max_len):
    """Least cost of every action sequence of length ≤ max_len that reaches DEST."""
    best = np.full((2, P), np.inf)
    for b0, p0 in itertools.product(range(2), range(P)):
        if p0 == DEST:
            best[b0, p0] = 0.0
            continue
        for length in range(1, max_len + 1):
            for seq in itertools.product(range(12), repeat=length):
                b, p, total = b0, p0, 0.0
                for a in seq:
                    switch = a >= 6
                    b ^= switch
                    p = NEXT[p, a % 6]
                    total += tc + cost[b, p] + sc * switch
                    if p == DEST:
                        break
                if p == DEST:
                    best[b0, p0] = min(best[b0, p0], total)
    return best


@pytest.mark.parametrize("seed", [0, 1])
def test_smart_equals_brute_force_over_paths(seed):
    cost, _ = _costs(seed)
    tc, sc = 0.3, 0.25
    sol = plan_smart(NEXT, DEST, cost, tc, sc)
    # Follow the plan: its path cost is the value, and it is short enough for the enumeration.
    longest = 0
    for b0, p0 in itertools.product(range(2), range(P)):
        b, p, total, n = b0, p0, 0.0, 0
        while p != DEST:
            a = int(sol.action[b, p])
            b ^= a >= 6
            p = NEXT[p, a % 6]
            total += tc + cost[b, p] + sc * (a >= 6)
            n += 1
            assert n < 20
        assert total == pytest.approx(sol.value[b0, p0])
        longest = max(longest, n)
    assert longest <= 4
    np.testing.assert_allclose(sol.value, _smart_brute(cost, tc, sc, 4), rtol=1e-12)


def test_smart_prefers_a_detour_when_the_direct_path_is_expensive():
    cost = np.ones((2, P)) * 0.1
    cost[:, 2] = cost[:, 4] = 50.0  # (1,0) and (2,0): the direct row is costly on both bands
    sol = plan_smart(NEXT, DEST, cost, 0.1, 0.1)
    # From (0,0): via (0,1), (1,1), (2,1) = 3 steps costing 0.2 each
    assert sol.value[0, 0] == pytest.approx(0.6)


def _expectimin(kind, cost, prob, tc, sc, depth):
    """Finite-horizon expected cost with ``depth`` moves left, by explicit recursion."""

    @functools.cache
    def v(b, pending, p, k):
        if p == DEST:
            return 0.0
        if k == 0:
            return np.inf
        best = np.inf
        for m in range(6):
            q = NEXT[p, m]
            if kind == "blind":
                b2 = b ^ pending
                f = prob[b2, q]
                total = tc + cost[b2, q] + sc * pending
                total += f * v(b2, 1, q, k - 1) + (1 - f) * v(b2, 0, q, k - 1)
            else:  # oracle: keep b with probability prob[b, q]
                keep = prob[b, q]
                total = tc + cost[b, q] + keep * v(b, 0, q, k - 1) + (1 - keep) * v(
                    1 - b, 0, q, k - 1)
            best = min(best, total)
        return best

    return v


@pytest.mark.parametrize("seed", [0, 3])
def test_blind_equals_the_expectimin_recursion(seed):
    cost, fail = _costs(seed)
    tc, sc = 0.2, 0.4
    sol = plan_blind(NEXT, DEST, cost, fail, tc, sc, tol=1e-13)
    v = _expectimin("blind", cost, fail, tc, sc, 400)
    for b, pend, p in itertools.product(range(2), range(2), range(P)):
        assert sol.value[b, pend, p] == pytest.approx(v(b, pend, p, 400), rel=1e-9)
    assert sol.value[0, 1, 0] == pytest.approx(sol.value[1, 0, 0] + sc)


@pytest.mark.parametrize("seed", [0, 4])
def test_oracle_equals_the_expectimin_recursion(seed):
    cost, keep = _costs(seed)
    tc = 0.2
    sol = plan_oracle(NEXT, DEST, cost, keep, tc, tol=1e-13)
    v = _expectimin("oracle", cost, keep, tc, 0.0, 400)
    for b, p in itertools.product(range(2), range(P)):
        assert sol.value[b, p] == pytest.approx(v(b, 0, p, 400), rel=1e-9)


def test_stochastic_policies_achieve_their_value_by_simulation():
    cost, fail = _costs(5)
    tc, sc = 0.2, 0.4
    sol = plan_blind(NEXT, DEST, cost, fail, tc, sc)
    rng = np.random.default_rng(0)
    totals = []
    for _ in range(4000):
        b, pend, p, total = 0, 0, 0, 0.0
        while p != DEST:
            m = sol.action[b, pend, p]
            total += sc * pend
            b ^= pend
            p = NEXT[p, m]
            total += tc + cost[b, p]
            pend = int(rng.random() < fail[b, p])
        totals.append(total)
    assert np.mean(totals) == pytest.approx(sol.value[0, 0, 0], abs=4 * np.std(totals) / 63)


def test_unreachable_states_keep_infinite_value():
    nxt = NEXT.copy()
    nxt[0] = 0  # point 0 can never leave
    sol = plan_smart(nxt, DEST, np.zeros((2, P)), 1.0, 0.0)
    assert np.isinf(sol.value[:, 0]).all() and np.isfinite(sol.value[:, 1:]).all()


def test_bad_input_is_named():
    cost = np.zeros((2, P))
    with pytest.raises(ValueError, match="next_point"):
        plan_smart(NEXT[:, :5], DEST, cost, 1.0, 0.0)
    with pytest.raises(ValueError, match="time_cost"):
        plan_smart(NEXT, DEST, cost, 0.0, 0.0)
    with pytest.raises(ValueError, match="dest_point"):
        plan_smart(NEXT, P, cost, 1.0, 0.0)
    with pytest.raises(ValueError, match="fail_prob"):
        plan_blind(NEXT, DEST, cost, cost + 2, 1.0, 0.0)
    with pytest.raises(ValueError, match="step_cost"):
        plan_oracle(NEXT, DEST, cost[:1], cost, 1.0)


@pytest.mark.parametrize("shape", [(3, 2, 1), (1, 4, 3), (2, 1, 5), (4, 3, 2)])
def test_the_lattice_fast_path_equals_the_gather(shape):
    from multiuav.sim.planners import _best_move, _lattice_shape

    _, nxt = _move_table(shape)
    assert _lattice_shape(nxt) == shape
    arrive = np.random.default_rng(1).uniform(size=(2, len(nxt)))
    np.testing.assert_array_equal(_best_move(arrive, nxt, shape), _best_move(arrive, nxt))
    other = nxt.copy()
    other[0, :] = len(nxt) - 1  # no longer a lattice: the planners gather
    assert _lattice_shape(other) is None


def test_argmin_fast_path_equals_the_gather():
    from multiuav.sim.planners import _best_move_arg

    _, nxt = _move_table((4, 3, 2))
    arrive = np.random.default_rng(2).integers(0, 3, size=(2, len(nxt))).astype(float)
    fast, slow = _best_move_arg(arrive, nxt, (4, 3, 2)), _best_move_arg(arrive, nxt, None)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])  # ties: the lowest move in both


def test_smart_horizon_is_the_time_constrained_optimum():
    cost = np.ones((2, P)) * 0.1
    cost[:, 2] = cost[:, 4] = 50.0
    # with 3 moves left the cheap path of the test above fits
    sol3 = plan_smart(NEXT, DEST, cost, 0.1, 0.1, horizon=3)
    sol2 = plan_smart(NEXT, DEST, cost, 0.1, 0.1, horizon=2)
    sol1 = plan_smart(NEXT, DEST, cost, 0.1, 0.1, horizon=1)
    assert sol3.value[0, 0] == pytest.approx(0.6)
    assert sol2.action.shape == (2, 2, P) and np.isinf(sol1.value[0, 0])
    assert np.isinf(sol2.value[0, 0])  # (0, 0) is 3 moves from the destination
    brute = _smart_brute(cost, 0.1, 0.1, 3)
    np.testing.assert_allclose(sol3.value, brute)
    stationary = plan_smart(NEXT, DEST, cost, 0.1, 0.1)
    long = plan_smart(NEXT, DEST, cost, 0.1, 0.1, horizon=12)
    np.testing.assert_array_equal(long.value, stationary.value)


@pytest.mark.parametrize("shape", [SHAPE, (7, 5, 3)])
def test_the_graph_planner_is_the_sweeping_planner(shape):
    # Dijkstra on the reversed (band, point) graph: the sweeps' values up to rounding and
    # the same actions (random costs have no ties), also at the corners where moves collapse
    from multiuav.sim.planners import plan_smart_graph

    _, nxt = _move_table(shape)
    rng = np.random.default_rng(len(nxt))
    for dest in (0, len(nxt) - 1, len(nxt) // 2):
        cost = rng.uniform(0.0, 2.0, size=(2, len(nxt)))
        sweeps = plan_smart(nxt, dest, cost, 0.7, 0.3)
        graph = plan_smart_graph(nxt, dest, cost, 0.7, 0.3)
        np.testing.assert_allclose(graph.value, sweeps.value, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(graph.action, sweeps.action)
    with pytest.raises(ValueError, match="time_cost"):
        plan_smart_graph(nxt, 0, cost, 0.0, 0.3)
