"""Exact planners of the one-UAV MDPs on given cost arrays (MODEL §14), pure numpy.

The planners know nothing about radio: they take the lattice's move table and per-(band, point)
cost arrays, so they plan as well on the exact expected costs of :mod:`multiuav.optimum.costs`
as on costs estimated from a *learned* radio map. All arrays are indexed by the flat lattice
index p (``Simulator`` order: ``(ix * n_y + iy) * n_h + ih``) and band b (0 sub-6, 1 mmWave).

API (stable)::

    plan_smart(next_point, dest_point, step_cost, time_cost, switch_cost, horizon=None)
        -> SmartSolution(value (2, P), action (2, P) in 0..11 — or (K, 2, P) with
           horizon=K, action[k − 1] with k moves left —, iterations)
    plan_smart_graph(next_point, dest_point, step_cost, time_cost, switch_cost)
        -> SmartSolution: the stationary plan_smart by Dijkstra (scipy), ~10x faster
    plan_blind(next_point, dest_point, step_cost, fail_prob, time_cost, switch_cost)
        -> BlindSolution(value (2, 2, P) [band, pending, p], action (2, 2, P) in 0..5, ...)
    plan_oracle(next_point, dest_point, step_cost, keep_prob, time_cost)
        -> OracleSolution(value (2, P), action (2, P) in 0..5, iterations)

Common arguments:

- next_point: (P, 6) int, the flat index after each of the six moves of MODEL §9 (the point
  itself where the move is blocked; ``multiuav.sim.lattice.Lattice.next_point``).
- dest_point: int, the destination's flat index: the episode ends on arriving there, so
  V(dest, ·) = 0; the arrival step's cost counts.
- step_cost: (2, P) float ≥ 0, the expected cost of a step that *arrives* at p' on band b'
  (e.g. λ2 c_rate(p', b'); for the oracle see :func:`plan_oracle`).
- time_cost: float > 0, the cost of every move (λ1); it makes every cycle cost > 0.
- switch_cost: float ≥ 0, the cost of a band switch (λ3).

Semantics. Costs are minimised (rewards are their negatives). Value iteration starts from
V = +inf off the destination (Bellman–Ford), so after k sweeps V_k is the least expected cost
over policies that arrive *surely* within k moves; for ``smart`` (deterministic) it is exact
after as many sweeps as the longest optimal path has moves and stops when a sweep changes
nothing. The stochastic planners stop when no finite value moves by more than ``tol``. A
state that cannot reach the destination keeps value +inf (action 0). The planners solve the
stationary problem without the episode cap K (the observation has no time): the caller checks
that the planned paths from the start region are shorter than K (``multiuav.optimum.solve``
reports it; on ``paper`` they are far shorter, starts being ≤ 104 moves from the destination).
Ties between actions go to the lowest action index.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from multiuav.sim.lattice import N_MOVES, _move_table

__all__ = ["BlindSolution", "OracleSolution", "PlanSolution", "SmartSolution", "plan_blind",
           "plan_oracle", "plan_outcomes", "plan_smart", "plan_smart_graph"]


@dataclass(frozen=True)
class SmartSolution:
    """V(p, b) and the optimal action a = move + 6·switch (switch before the move)."""

    value: NDArray  # (2, P) float64, +inf where the destination is unreachable
    action: NDArray  # (2, P) int8 in 0..11
    iterations: int


@dataclass(frozen=True)
class BlindSolution:
    """V(p, b, pending) and the optimal move; ``pending`` = the last step failed, so the band
    switches before this move."""

    value: NDArray  # (2, 2, P) [band, pending, point]
    action: NDArray  # (2, 2, P) int8 in 0..5
    iterations: int
    residual: float  # max |V_k − V_{k−1}| over finite values at the last sweep


@dataclass(frozen=True)
class OracleSolution:
    """V(p, b) and the optimal move when the band is chosen by the failure-aware oracle."""

    value: NDArray  # (2, P)
    action: NDArray  # (2, P) int8 in 0..5
    iterations: int
    residual: float


@dataclass(frozen=True)
class PlanSolution:
    """A plan in the rule's model-state layout: ``value`` (S, P) expected cost to go (+inf where
    the destination is unreachable) and ``action`` (S, P) — or (K, S, P) for a time-indexed plan,
    ``action[k − 1]`` with k moves left —, ``iterations`` (sweeps), ``residual`` (stochastic
    planners: the last sweep's largest change, else 0)."""

    value: NDArray
    action: NDArray
    iterations: int
    residual: float = 0.0



def _check(next_point, dest_point, time_cost, switch_cost=0.0, **arrays) -> tuple:
    next_point = np.asarray(next_point)
    if next_point.ndim != 2 or next_point.shape[1] != 6 or not np.issubdtype(
            next_point.dtype, np.integer):
        raise ValueError(f"next_point must be a (P, 6) integer array, got shape "
                         f"{next_point.shape} dtype {next_point.dtype}")
    n = next_point.shape[0]
    if next_point.min() < 0 or next_point.max() >= n:
        raise ValueError("next_point entries must be flat indices in [0, P)")
    if isinstance(dest_point, bool) or not 0 <= int(dest_point) < n:
        raise ValueError(f"dest_point must be a flat index in [0, {n}), got {dest_point!r}")
    if not np.isfinite(time_cost) or time_cost <= 0:
        raise ValueError(f"time_cost must be > 0 (every cycle must cost), got {time_cost!r}")
    if not np.isfinite(switch_cost) or switch_cost < 0:
        raise ValueError(f"switch_cost must be >= 0, got {switch_cost!r}")
    out = []
    for name, arr in arrays.items():
        arr = np.asarray(arr, dtype=float)
        if arr.shape != (2, n):
            raise ValueError(f"{name} must have shape (2, {n}), got {arr.shape}")
        if not np.all(np.isfinite(arr)) or arr.min() < 0:
            raise ValueError(f"{name} must be finite and >= 0")
        if name.endswith("prob") and arr.max() > 1:
            raise ValueError(f"{name} must be a probability in [0, 1]")
        out.append(arr)
    return next_point.astype(np.intp), int(dest_point), float(time_cost), float(switch_cost), out


def _mix(prob: NDArray, v_if: NDArray, v_else: NDArray) -> NDArray:
    """prob · v_if + (1 − prob) · v_else with 0 · inf = 0 (an outcome of probability 0 never
    happens, however bad it would be)."""
    with np.errstate(invalid="ignore"):
        a = np.where(prob > 0, prob * v_if, 0.0)
        b = np.where(prob < 1, (1.0 - prob) * v_else, 0.0)
    return a + b


def _lattice_shape(next_point: NDArray) -> tuple[int, int, int] | None:
    """The (n_x, n_y, n_h) of a standard lattice move table (MODEL §9), or None if
    ``next_point`` is some other graph (then the planners gather through it)."""
    n = next_point.shape[0]

    def chain(move):  # points reached from the origin by repeating ``move`` until blocked
        count, point = 1, 0
        while next_point[point, move] != point and count <= n:
            point, count = int(next_point[point, move]), count + 1
        return count

    n_h, n_y = chain(4), chain(2)
    if n % (n_h * n_y):
        return None
    shape = (n // (n_h * n_y), n_y, n_h)
    return shape if np.array_equal(_move_table(shape)[1], next_point) else None


def _best_move(arrive: NDArray, next_point: NDArray,
               shape: tuple[int, int, int] | None = None) -> NDArray:
    """(2, P): min over the six moves of ``arrive[b, next_point[p, m]]``; on a standard
    lattice (``shape``) by shifted slices instead of a gather (same result, ~10x faster)."""
    if shape is None:
        return np.stack([arrive[b][next_point].min(axis=1) for b in range(2)])
    a = arrive.reshape(2, *shape)
    out = np.full_like(a, np.inf)
    for axis in (1, 2, 3):
        def sl(start, stop, axis=axis):
            index = [slice(None)] * 4
            index[axis] = slice(start, stop)
            return tuple(index)

        # +1 along the axis (the last layer is blocked: it stays), then −1 (the first stays)
        np.minimum(out[sl(None, -1)], a[sl(1, None)], out=out[sl(None, -1)])
        np.minimum(out[sl(-1, None)], a[sl(-1, None)], out=out[sl(-1, None)])
        np.minimum(out[sl(1, None)], a[sl(None, -1)], out=out[sl(1, None)])
        np.minimum(out[sl(None, 1)], a[sl(None, 1)], out=out[sl(None, 1)])
    return out.reshape(2, -1)


def _best_move_arg(arrive: NDArray, next_point: NDArray,
                   shape: tuple[int, int, int] | None) -> tuple[NDArray, NDArray]:
    """(2, P) min and argmin (int8, ties: the lowest move) over the six moves of
    ``arrive[b, next_point[p, m]]``; on a standard lattice by shifted copies, not a gather."""
    if shape is None:
        options = np.stack([arrive[b][next_point] for b in range(2)])  # (2, P, 6)
        arg = options.argmin(axis=2)
        return np.take_along_axis(options, arg[..., None], 2)[..., 0], arg.astype(np.int8)
    a = arrive.reshape(2, *shape)
    best = np.full_like(a, np.inf)
    arg = np.zeros(a.shape, dtype=np.int8)
    for move in range(6):
        axis, step = 1 + move // 2, 1 if move % 2 == 0 else -1
        cand = a.copy()  # blocked at the far face: the point itself
        src = [slice(None)] * 4
        dst = [slice(None)] * 4
        src[axis], dst[axis] = (slice(1, None), slice(None, -1)) if step > 0 else (
            slice(None, -1), slice(1, None))
        cand[tuple(dst)] = a[tuple(src)]
        better = cand < best
        best = np.where(better, cand, best)
        arg[better] = move
    return best.reshape(2, -1), arg.reshape(2, -1)


def _argmin_move(arrive: NDArray, next_point: NDArray, shape=None) -> NDArray:
    return _best_move_arg(arrive, next_point, shape)[1]


def _residual(new: NDArray, old: NDArray) -> float:
    """max |new − old| over finite values; inf where the set of finite values changed."""
    finite = np.isfinite(new)
    if not np.array_equal(finite, np.isfinite(old)):
        return float("inf")
    return float(np.abs(new[finite] - old[finite]).max()) if finite.any() else 0.0


def _iterate(sweep, value: NDArray, dest: int, tol: float, max_iter: int, name: str
             ) -> tuple[NDArray, int, float]:
    """Apply ``sweep`` (with V(dest) = 0) until the residual is ≤ ``tol`` (0: until a sweep
    changes nothing); return the values, the sweeps done and the last residual."""
    residual = float("inf")
    for it in range(1, max_iter + 1):
        new = sweep(value)
        new[..., dest] = 0.0
        residual = _residual(new, value)
        value = new
        if residual <= tol:
            return value, it, residual
    raise RuntimeError(f"{name} did not converge in {max_iter} sweeps (residual {residual:.3g})")


def _smart_step(arrive: NDArray, nxt: NDArray, shape, sc: float) -> tuple[NDArray, NDArray]:
    """One Bellman sweep of smart: the best value (2, P) and action (2, P) in 0..11 (ties: the
    lowest action; a switch only when strictly better)."""
    move_value, move = _best_move_arg(arrive, nxt, shape)
    switched = move_value[::-1] + sc
    switch = switched < move_value
    action = np.where(switch, move[::-1] + 6, move).astype(np.int8)
    return np.where(switch, switched, move_value), action


def plan_smart(next_point, dest_point, step_cost, time_cost: float, switch_cost: float,
               max_iter: int = 100_000, horizon: int | None = None) -> SmartSolution:
    """Shortest path over (p, b): V(p, b) = min over 12 actions of time_cost + step_cost(b', p')
    + switch_cost·[switch] + V(p', b') with b' = b XOR switch, p' = next_point[p, move].

    ``horizon`` = K: the time-constrained problem instead — exactly K sweeps; ``value`` is then
    the least cost of arriving within K moves (+inf if impossible) and ``action`` is
    (K, 2, P), ``action[k − 1]`` the best action with k moves left (the stationary policy can
    plan paths longer than K when detours are cheap; ``multiuav.optimum.solve`` falls back to
    this then)."""
    nxt, dest, tc, sc, (cost,) = _check(next_point, dest_point, time_cost, switch_cost,
                                        step_cost=step_cost)
    n, shape = nxt.shape[0], _lattice_shape(nxt)
    value = np.full((2, n), np.inf)
    value[:, dest] = 0.0
    base = tc + cost
    if horizon is not None:
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        actions = np.zeros((horizon, 2, n), dtype=np.int8)
        for k in range(horizon):
            value, actions[k] = _smart_step(base + value, nxt, shape, sc)
            value[:, dest] = 0.0
            actions[k, :, dest] = 0
        return SmartSolution(value, actions, horizon)

    def sweep(value):
        move = _best_move(base + value, nxt, shape)  # (2, P): best move arriving on band b
        return np.minimum(move, move[::-1] + sc)  # keep the band, or switch then move

    value, it, _ = _iterate(sweep, value, dest, 0.0, max_iter, "plan_smart")
    _, action = _smart_step(base + value, nxt, shape, sc)
    action[:, dest] = 0
    return SmartSolution(value, action, it)


class _ReverseGraph:
    """The smart MDP's (band, point) graph, reversed, as a CSR structure for scipy: node
    b·P + p; an edge (b', p') → (b, p) for every action taking (p, b) to (p', b') (one edge
    per distinct pair: blocked moves that stay put collapse). Its weights are filled per plan:
    time_cost + step_cost(b', p') + switch_cost·[b' ≠ b]."""

    def __init__(self, next_point: NDArray) -> None:
        n = next_point.shape[0]
        p = np.arange(n)
        src, dst = [], []
        for b in (0, 1):
            for b2 in (0, 1):
                for m in range(N_MOVES):
                    src.append(b2 * n + next_point[:, m])
                    dst.append(b * n + p)
        pair = np.unique(np.concatenate(src) * (2 * n) + np.concatenate(dst))  # sorted by src
        src, dst = pair // (2 * n), pair % (2 * n)
        keep = src != dst  # a blocked move without a switch: a self-loop, never shorter
        src, dst = src[keep], dst[keep]
        self.src, self.indices = src, dst.astype(np.int32)
        self.switched = (src // n) != (dst // n)
        self.indptr = np.searchsorted(src, np.arange(2 * n + 1)).astype(np.int32)


@functools.lru_cache(maxsize=4)
def _lattice_graph(shape: tuple[int, int, int]) -> _ReverseGraph:
    """The reversed graph of a standard lattice (every plan on that lattice shares it)."""
    return _ReverseGraph(_move_table(shape)[1])


def plan_smart_graph(next_point, dest_point, step_cost, time_cost: float, switch_cost: float
                     ) -> SmartSolution:
    """:func:`plan_smart`'s stationary solution by Dijkstra's algorithm (scipy) on the reversed
    (band, point) graph instead of sweeps: the same values up to float rounding (sums in
    another order, ~1e-12) and the actions of one sweep on them, so ties closer than the
    rounding may go another way. About ten times faster on the paper lattice (0.2 s against
    2–3 s), for learners that plan for many destinations on one map. ``iterations`` is 0.
    Needs scipy (the ``train`` extra)."""
    from multiuav.extras import require_extra

    require_extra("train", "plan_smart_graph")
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    nxt, dest, tc, sc, (cost,) = _check(next_point, dest_point, time_cost, switch_cost,
                                        step_cost=step_cost)
    n, shape = nxt.shape[0], _lattice_shape(nxt)
    graph = _lattice_graph(shape) if shape is not None else _ReverseGraph(nxt)
    weight = tc + cost.reshape(-1)[graph.src] + sc * graph.switched
    matrix = csr_matrix((weight, graph.indices, graph.indptr), shape=(2 * n, 2 * n))
    value = dijkstra(matrix, directed=True, indices=[dest, n + dest], min_only=True)
    value = value.reshape(2, n)
    value[:, dest] = 0.0
    _, action = _smart_step(tc + cost + value, nxt, shape, sc)
    action[:, dest] = 0
    return SmartSolution(value, action, 0)


def plan_blind(next_point, dest_point, step_cost, fail_prob, time_cost: float,
               switch_cost: float, tol: float = 1e-10, max_iter: int = 100_000
               ) -> BlindSolution:
    """Value iteration over (p, b, pending): the band switches before the move when pending
    (cost switch_cost); the step arriving at (p', b') costs time_cost + step_cost(b', p') and
    sets pending ~ Bernoulli(fail_prob(b', p'))."""
    nxt, dest, tc, sc, (cost, fail) = _check(next_point, dest_point, time_cost, switch_cost,
                                             step_cost=step_cost, fail_prob=fail_prob)
    n, shape = nxt.shape[0], _lattice_shape(nxt)
    # U[b, p] = V(p, band b, not pending); V(p, b, pending) = U[1 − b, p] + switch_cost.
    u = np.full((2, n), np.inf)
    u[:, dest] = 0.0

    def arrive(u):
        pending = u[::-1] + sc
        pending[:, dest] = 0.0  # arriving ends the episode: no switch follows
        return tc + cost + _mix(fail, pending, u)

    u, it, residual = _iterate(lambda u: _best_move(arrive(u), nxt, shape), u, dest, tol,
                               max_iter, "plan_blind")
    move = _argmin_move(arrive(u), nxt, shape)  # (2, P): best move once on band b
    value = np.stack([np.stack([u[b], u[1 - b] + sc]) for b in range(2)])
    action = np.stack([np.stack([move[b], move[1 - b]]) for b in range(2)])
    value[:, :, dest] = 0.0
    action[:, :, dest] = 0
    return BlindSolution(value, action, it, residual)


def plan_oracle(next_point, dest_point, step_cost, keep_prob, time_cost: float,
                tol: float = 1e-10, max_iter: int = 100_000) -> OracleSolution:
    """Value iteration over (p, b) when the band after each move is chosen by the oracle:
    arriving at p' on band b, the oracle keeps b with probability keep_prob(b, p') and takes
    the other band otherwise. ``step_cost(b, p')`` is the expected cost of that step given the
    band b it arrives on, *all* outcomes of the oracle's choice included (rate cost of the band
    chosen, switch cost times the switch probability; :func:`multiuav.optimum.costs.oracle_costs`).
    """
    nxt, dest, tc, _, (cost, keep) = _check(next_point, dest_point, time_cost,
                                            step_cost=step_cost, keep_prob=keep_prob)
    n, shape = nxt.shape[0], _lattice_shape(nxt)
    value = np.full((2, n), np.inf)
    value[:, dest] = 0.0

    def arrive(v):
        return tc + cost + _mix(keep, v, v[::-1])

    value, it, residual = _iterate(lambda v: _best_move(arrive(v), nxt, shape), value, dest,
                                   tol, max_iter, "plan_oracle")
    action = _argmin_move(arrive(value), nxt, shape)
    action[:, dest] = 0
    return OracleSolution(value, action, it, residual)


def plan_outcomes(rule, next_point, dest_point, costs, objective, tol: float = 1e-9,
                  max_iter: int = 100_000):
    """Value iteration of any band rule on its own exact step outcomes (MODEL §14): V(s, p) =
    min over the rule's actions of E[step cost] + Σ_k prob_k · V(s'_k, p'), V(·, dest) = 0,
    from V = +inf off the destination (Bellman–Ford: after k sweeps, the least expected cost
    over policies that arrive surely within k moves). ``rule``: a
    :class:`~multiuav.sim.band_rules.BandRule` with ``outcomes``; ``costs`` its
    ``ExpectedCosts``; ``objective`` a ``PlanObjective``. Returns a
    :class:`PlanSolution` (value, action (S, P)); ties go to the
    lowest action. The built-in rules plan with the faster specialised planners above."""
    nxt = np.asarray(next_point, dtype=np.intp)
    n_points, n_states = nxt.shape[0], rule.n_model_states
    n_actions = N_MOVES * rule.switch_actions
    point = np.tile(np.arange(n_points), n_states)
    state = np.repeat(np.arange(n_states), n_points)
    steps = [rule.outcomes(nxt, point, state, np.full(point.size, a), costs)
             for a in range(n_actions)]
    step_cost = [s.step_cost(objective) for s in steps]
    value = np.full((n_states, n_points), np.inf)
    value[:, dest_point] = 0.0
    action = np.zeros((n_states, n_points), dtype=np.int64)
    for it in range(1, max_iter + 1):
        best = np.full(point.size, np.inf)
        arg = np.zeros(point.size, dtype=np.int64)
        for a, (s, c) in enumerate(zip(steps, step_cost, strict=True)):
            ahead = _mix_outcomes(s.prob, value[s.next_state, s.next_point[:, None]])
            q = c + ahead
            better = q < best
            best = np.where(better, q, best)
            arg = np.where(better, a, arg)
        new = best.reshape(n_states, n_points)
        new[:, dest_point] = 0.0
        residual = _residual(new, value)
        value, action = new, arg.reshape(n_states, n_points)
        if residual <= tol:
            return PlanSolution(value, action, it, residual)
    raise RuntimeError(f"value iteration of band rule {rule.name!r} did not converge in "
                       f"{max_iter} sweeps (residual {residual:.3g})")


def _mix_outcomes(prob: NDArray, value: NDArray) -> NDArray:
    """Σ_k prob_k · value_k with 0 · inf = 0 (an outcome of probability 0 never happens)."""
    with np.errstate(invalid="ignore"):
        return np.where(prob > 0, prob * value, 0.0).sum(axis=1)
