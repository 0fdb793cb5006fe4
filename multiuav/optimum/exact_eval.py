"""Exact evaluation of a deterministic one-UAV smart policy over the whole start distribution.

A smart policy that sees only (position, band) — the paper's state, and what the learned
Q-networks see — flies a deterministic path from each start: moves and switches do not depend
on the fading. Its expected failures, return and switches along that path follow from the
expected step costs of :mod:`multiuav.optimum.costs` without any Monte Carlo, and its arrival
is exact (a path either reaches the destination within K moves or loops). Averaged over every
start point of MODEL §9 (uniform, initial band), these are the numbers an evaluation over
infinitely many episodes would give: a noise-free yardstick next to the seeded evaluations.

    table = policy_table(policy, scenario)            # (2, P) actions of a policy with predict
    evaluate_table(scenario, table)                   # exact metrics, dict
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.envs.codec import ObservationCodec
from multiuav.sim.core import Simulator

__all__ = ["evaluate_table", "expected_episodes", "policy_table", "start_points"]


def start_points(sim: Simulator, dest: NDArray | None = None) -> NDArray:
    """Flat indices of every lattice point a start can be drawn at (MODEL §9) for the
    destination ``dest`` ((3,) lattice indices; default the scenario's fixed one)."""
    ep = sim.scenario.episode
    dest = sim.fixed_dest if dest is None else np.asarray(dest)
    manhattan = np.abs(sim._coords[:, :2] - dest[:2]).sum(axis=1) * sim.step_m
    ok = (manhattan >= ep.start_min_manhattan_m - 1e-9) & (
        manhattan <= ep.start_max_manhattan_m + 1e-9)
    return np.flatnonzero(ok)


def policy_table(policy, scenario: Scenario, obs_features: tuple[str, ...] | None = None,
                 chunk: int = 65_536) -> NDArray:
    """(2, P) int64: ``policy.predict(obs, deterministic=True)`` at every (band, lattice point)
    of the one-UAV smart env, with the observation the env would give there (``obs_features``
    as the policy was trained with; only position and band may vary: a policy that reads
    other features, e.g. time, has no single table)."""
    features = tuple(obs_features) if obs_features is not None else ("position", "band")
    if set(features) - {"position", "band"}:
        raise ValueError(f"a policy table needs observations of position and band only, got "
                         f"{features}")
    sim = Simulator(scenario, 1, "smart")
    codec = ObservationCodec(scenario, features, n_neighbours=0)
    coords = sim._coords
    n = coords.shape[0]
    table = np.zeros((2, n), dtype=np.int64)
    for band in (0, 1):
        for i in range(0, n, chunk):
            pos = coords[i:i + chunk]
            obs = codec.encode(pos, pos, np.full(len(pos), band), None, 0,
                               np.ones(len(pos), dtype=bool))
            action, _ = policy.predict(obs, deterministic=True)
            table[band, i:i + chunk] = np.asarray(action, dtype=np.int64).reshape(-1)
    return table


def expected_episodes(costs, next_point: NDArray, action: NDArray, dest: int,
                      starts: NDArray, initial_band: int, max_moves: int,
                      policy: str = "smart", weights=None) -> dict[str, NDArray]:
    """Exact expectations of one episode of a one-UAV policy from each start, no Monte Carlo.

    ``action``: the policy's table, indexed [band, point] (``smart``: 0..11, a = move + 6 ·
    switch; ``optimal``: moves 0..5, the failure-aware oracle of MODEL §10 picks the band after
    each move) or, for a time-indexed smart table (K-capped, :func:`~multiuav.optimum.solve`),
    [k − 1, band, point] with k = K − t moves left. ``dest``: the destination's flat index;
    ``starts``: (S,) flat indices; every episode starts on ``initial_band`` (0 sub-6) and is
    truncated after ``max_moves`` (K) moves; ``costs``: the scenario's
    :class:`~multiuav.optimum.StepCosts`; ``weights``: the reward's ``(time, rate, switch)``
    weights λ1..λ3 for ``return`` (default: no ``return``).

    A step that arrives at p' on band b' fails with probability ``p_fail[b', p']`` (smart, the
    band after its own switch) or ``both_fail[p']`` (the oracle fails exactly when both bands
    do), as the env counts a step's failure at its new position. Smart's path is deterministic;
    the oracle's band is random (it keeps b with probability ``oracle_keep[b, p']``), so its
    distribution over (point, band) is carried forward exactly, step by step.

    Returns (S,) float arrays: ``steps`` (expected moves), ``failures`` (expected failure
    steps), ``switches`` (expected), ``arrival`` (probability of arriving within K),
    ``arrived_steps`` (E[moves · 1{arrived}]) and, with ``weights``, ``return`` (expected sum
    of the paper reward's time, rate and switch terms: −(λ1 + λ2 rate cost + λ3 switch) per
    step; the oracle's rate cost is that of the band it picks, ``oracle_rate_cost``).
    """
    if policy not in ("smart", "optimal"):
        raise ValueError(f"policy must be 'smart' or 'optimal', got {policy!r}")
    nxt = np.asarray(next_point)
    n_points = nxt.shape[0]
    starts = np.asarray(starts, dtype=np.intp).reshape(-1)
    n = starts.size
    timed = action.ndim == 3
    if policy == "optimal" and timed:
        raise ValueError("a time-indexed table is a smart policy's")
    oracle = policy == "optimal"
    p_fail, keep = np.asarray(costs.p_fail), np.asarray(costs.oracle_keep)
    both = np.asarray(costs.both_fail)
    rate_cost = np.asarray(costs.oracle_rate_cost if oracle else costs.c_rate)
    out = {k: np.zeros(n) for k in ("steps", "failures", "switches", "arrival",
                                    "arrived_steps")}
    ret = np.zeros(n)
    # the distribution over (start, point, band): one state per start for smart, at most two
    # per (start, point) for the oracle
    owner, point = np.arange(n), starts.copy()
    band, mass = np.full(n, int(initial_band), dtype=np.intp), np.ones(n)
    for t in range(max_moves):
        if point.size == 0:
            break
        a = (action[action.shape[0] - 1 - t, band, point] if timed
             else action[band, point]).astype(np.intp)
        if oracle:
            point2 = nxt[point, a]
            fail, stay = both[point2], keep[band, point2]
            switch = 1.0 - stay
            step_cost = rate_cost[band, point2]
        else:
            switched = a >= 6
            band = band ^ switched
            point2 = nxt[point, a % 6]
            fail, switch = p_fail[band, point2], switched.astype(float)
            step_cost = rate_cost[band, point2]
        for key, per_state in (("steps", 1.0), ("failures", fail), ("switches", switch)):
            out[key] += np.bincount(owner, mass * per_state, minlength=n)
        if weights is not None:
            w_time, w_rate, w_switch = weights
            ret -= np.bincount(owner, mass * (w_time + w_rate * step_cost + w_switch * switch),
                               minlength=n)
        if oracle:  # split on the oracle's choice, then merge equal states
            owner, point2 = np.tile(owner, 2), np.tile(point2, 2)
            band = np.concatenate([band, 1 - band])
            mass = np.concatenate([mass * stay, mass * switch])
        arrived = point2 == dest
        got = np.bincount(owner[arrived], mass[arrived], minlength=n)
        out["arrival"] += got
        out["arrived_steps"] += (t + 1) * got
        live = ~arrived & (mass > 0)
        owner, point, band, mass = owner[live], point2[live], band[live], mass[live]
        if oracle and point.size:
            key = (owner * n_points + point) * 2 + band
            unique, inverse = np.unique(key, return_inverse=True)
            mass = np.bincount(inverse, mass)
            owner, point, band = unique // (2 * n_points), unique // 2 % n_points, unique % 2
    if weights is not None:
        out["return"] = ret
    return out


def evaluate_table(scenario: Scenario, table: NDArray, costs=None) -> dict[str, float]:
    """Exact expected metrics of the smart policy ``table`` (2, P) (action per (band, point))
    from every start point with the initial band, each start equally likely (MODEL §9).

    Returns ``arrival`` (share of starts whose path reaches the destination within K moves),
    ``failure_pct`` (expected failure steps / steps, pooled over starts: the env's
    ``failure_pct`` in expectation), ``switches`` and ``return`` (expected, per episode;
    the paper reward's time, rate and switch terms), ``mission_steps`` (mean moves of the
    arriving paths), ``n_starts``. ``costs``: the :class:`~multiuav.optimum.StepCosts` of
    ``scenario`` (default: :func:`~multiuav.optimum.get_step_costs`, cached)."""
    from multiuav.optimum.solve import get_step_costs

    sim = Simulator(scenario, 1, "smart")
    if sim.fixed_dest is None:
        raise ValueError(f"scenario {scenario.name!r} draws a destination per episode; exact "
                         "evaluation needs a fixed destination")
    nxt = sim._next_point
    table = np.asarray(table)
    if table.shape != (2, nxt.shape[0]) or not np.issubdtype(table.dtype, np.integer):
        raise ValueError(f"table must be an integer array of shape (2, {nxt.shape[0]}), got "
                         f"{table.dtype} {table.shape}")
    if table.min() < 0 or table.max() > 11:
        raise ValueError("table actions must be smart actions 0..11")
    if costs is None:
        costs, _ = get_step_costs(scenario)
    w = scenario.reward
    dest = int(sim.fixed_dest @ sim._lattice_strides)
    point = start_points(sim)
    band0 = 0 if scenario.episode.initial_band == "sub6" else 1
    e = expected_episodes(costs, nxt, table, dest, point, band0, sim.max_moves, "smart",
                          (w.time, w.rate, w.switch))
    arrived = e["arrival"] > 0  # 0 or 1: a deterministic path
    return {"arrival": float(e["arrival"].mean()),
            "failure_pct": float(100.0 * e["failures"].sum() / e["steps"].sum()),
            "switches": float(e["switches"].mean()), "return": float(e["return"].mean()),
            "mission_steps": float(e["steps"][arrived].mean()) if arrived.any() else float("nan"),
            "n_starts": int(point.size)}
