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

__all__ = ["evaluate_table", "policy_table", "start_points"]


def start_points(sim: Simulator) -> NDArray:
    """Flat indices of every lattice point a start can be drawn at (MODEL §9)."""
    ep = sim.scenario.episode
    manhattan = np.abs(sim._coords[:, :2] - sim.fixed_dest[:2]).sum(axis=1) * sim.step_m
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
    p_fail, c_rate, w = np.asarray(costs.p_fail), np.asarray(costs.c_rate), scenario.reward
    dest = int(sim.fixed_dest @ sim._lattice_strides)
    point = start_points(sim)
    band = np.full(point.size, 0 if scenario.episode.initial_band == "sub6" else 1)
    live = np.ones(point.size, dtype=bool)
    steps, fails, switches, ret = (np.zeros(point.size) for _ in range(4))
    for _ in range(sim.max_moves):
        action = table[band, point]
        switched = action >= 6
        band2, point2 = band ^ switched, nxt[point, action % 6]
        steps += live
        fails += np.where(live, p_fail[band2, point2], 0.0)
        switches += live & switched
        ret -= np.where(live, w.time + w.rate * c_rate[band2, point2] + w.switch * switched, 0.0)
        point, band = np.where(live, point2, point), np.where(live, band2, band)
        live &= point != dest
        if not live.any():
            break
    arrived = ~live
    return {"arrival": float(arrived.mean()),
            "failure_pct": float(100.0 * fails.sum() / steps.sum()),
            "switches": float(switches.mean()), "return": float(ret.mean()),
            "mission_steps": float(steps[arrived].mean()) if arrived.any() else float("nan"),
            "n_starts": int(point.size)}
