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
from multiuav.metrics import failure_pct
from multiuav.optimum.costs import StepCosts
from multiuav.optimum.solve import get_step_costs
from multiuav.sim.band_rules import ExpectedCosts, band_rule, plan_objective
from multiuav.sim.problem import DecisionProblem

__all__ = ["evaluate_table", "expected_episodes", "policy_table"]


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
    coords = DecisionProblem(scenario, "smart").lattice.coords
    codec = ObservationCodec(scenario, features, n_neighbours=0)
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
                      policy: str = "smart", reward=None) -> dict[str, NDArray]:
    """Exact expectations of one episode of a one-UAV policy from each start, no Monte Carlo.

    ``action``: the policy's table in the band rule's model-state layout [state, point]
    (:meth:`~multiuav.sim.band_rules.BandRule.model_state`: the band, or band + 2 · pending for
    ``blind``; smart actions 0..11, the others' moves 0..5) or, for a time-indexed smart table
    (K-capped, :func:`~multiuav.optimum.solve`), [k − 1, band, point] with k = K − t moves
    left. ``dest``: the destination's flat index; ``starts``: (S,) flat indices; every episode
    starts on ``initial_band`` with nothing pending and is truncated after ``max_moves`` (K)
    moves; ``costs``: the scenario's :class:`~multiuav.optimum.StepCosts` (or the rule's
    :class:`~multiuav.sim.band_rules.ExpectedCosts`); ``reward``: a ``RewardConfig`` for
    ``return`` (default: no ``return``).

    Each step follows the rule's exact step outcomes
    (:meth:`~multiuav.sim.band_rules.BandRule.outcomes`): the step's failure probability at
    its new position (smart: the band after its own switch; the oracle fails exactly when both
    bands do; blind: the band flown), its expected switches and rate cost, and the
    distribution of the next model state (random for blind's pending flag and the oracle's
    band), carried forward exactly, step by step, merging equal states.

    Returns (S,) float arrays: ``steps`` (expected moves), ``failures`` (expected failure
    steps), ``switches`` (expected), ``arrival`` (probability of arriving within K),
    ``arrived_steps`` (E[moves · 1{arrived}]) and, with ``reward``, ``return`` (expected sum
    of the paper reward's time, rate and switch terms: −(λ1 + λ2 rate cost + λ3 switch) per
    step).
    """
    rule = band_rule(policy)
    expected = costs if isinstance(costs, ExpectedCosts) else rule.expected_costs(costs)
    paper = plan_objective(reward, "reward") if reward is not None else None
    nxt = np.asarray(next_point)
    n_points = nxt.shape[0]
    n_states = rule.n_model_states
    starts = np.asarray(starts, dtype=np.intp).reshape(-1)
    n = starts.size
    timed = action.ndim == 3
    out = {k: np.zeros(n) for k in ("steps", "failures", "switches", "arrival",
                                    "arrived_steps")}
    ret = np.zeros(n)
    # the distribution over (start, point, model state)
    owner, point = np.arange(n), starts.copy()
    state = np.full(n, int(rule.model_state(initial_band, False)), dtype=np.intp)
    mass = np.ones(n)
    for t in range(max_moves):
        if point.size == 0:
            break
        a = (action[action.shape[0] - 1 - t, state, point] if timed
             else action[state, point]).astype(np.intp)
        step = rule.outcomes(nxt, point, state, a, expected)
        for key, per_state in (("steps", 1.0), ("failures", step.fail),
                               ("switches", step.switch)):
            out[key] += np.bincount(owner, mass * per_state, minlength=n)
        if paper is not None:
            ret -= np.bincount(owner, mass * step.step_cost(paper), minlength=n)
        k = step.next_state.shape[1]
        point2 = np.tile(step.next_point, k)
        owner = np.tile(owner, k)
        state = step.next_state.T.reshape(-1)
        mass = (mass[None, :] * step.prob.T).reshape(-1)
        arrived = point2 == dest
        got = np.bincount(owner[arrived], mass[arrived], minlength=n)
        out["arrival"] += got
        out["arrived_steps"] += (t + 1) * got
        live = ~arrived & (mass > 0)
        owner, point, state, mass = owner[live], point2[live], state[live], mass[live]
        if k > 1 and point.size:  # merge equal (start, point, state)
            key = (owner * n_points + point) * n_states + state
            unique, inverse = np.unique(key, return_inverse=True)
            mass = np.bincount(inverse, mass)
            owner = unique // (n_states * n_points)
            point, state = unique // n_states % n_points, unique % n_states
    if paper is not None:
        out["return"] = ret
    return out


def evaluate_table(scenario: Scenario, table: NDArray, costs: StepCosts | None = None
                   ) -> dict[str, float]:
    """Exact expected metrics of the smart policy ``table`` (2, P) (action per (band, point))
    from every start point with the initial band, each start equally likely (MODEL §9).

    Returns ``arrival`` (share of starts whose path reaches the destination within K moves),
    ``failure_pct`` (expected failure steps / steps, pooled over starts: the env's
    ``failure_pct`` in expectation), ``switches`` and ``return`` (expected, per episode;
    the paper reward's time, rate and switch terms), ``mission_steps`` (mean moves of the
    arriving paths), ``n_starts``. ``costs``: the :class:`~multiuav.optimum.StepCosts` of
    ``scenario`` (default: :func:`~multiuav.optimum.get_step_costs`, cached)."""
    problem = DecisionProblem(scenario, "smart")
    if problem.dest_point is None:
        raise ValueError(f"scenario {scenario.name!r} draws a destination per episode; exact "
                         "evaluation needs a fixed destination")
    nxt = problem.lattice.next_point
    table = np.asarray(table)
    if table.shape != (2, nxt.shape[0]) or not np.issubdtype(table.dtype, np.integer):
        raise ValueError(f"table must be an integer array of shape (2, {nxt.shape[0]}), got "
                         f"{table.dtype} {table.shape}")
    if table.min() < 0 or table.max() >= problem.actions.n:
        raise ValueError(f"table actions must be smart actions 0..{problem.actions.n - 1}")
    if costs is None:
        costs, _ = get_step_costs(scenario)
    point = problem.start_points()
    e = expected_episodes(costs, nxt, table, problem.dest_point, point, problem.initial_band,
                          problem.max_moves, "smart", scenario.reward)
    arrived = e["arrival"] > 0  # 0 or 1: a deterministic path
    return {"arrival": float(e["arrival"].mean()),
            "failure_pct": failure_pct(e["failures"].sum(), e["steps"].sum()),
            "switches": float(e["switches"].mean()), "return": float(e["return"].mean()),
            "mission_steps": float(e["steps"][arrived].mean()) if arrived.any() else float("nan"),
            "n_starts": int(point.size)}
