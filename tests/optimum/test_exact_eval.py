"""Exact evaluation of deterministic smart policy tables."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.optimum import OptimumPolicy, evaluate_table, get_step_costs, policy_table, solve
from multiuav.sim.core import Simulator


@pytest.fixture(scope="module")
def tiny():
    return multiuav.get_scenario("tiny")


def test_the_optimum_table_is_exact_and_its_return_is_minus_its_value(tiny):
    optimum = solve(tiny, "smart", use_disk=False)
    assert optimum.action.ndim == 2  # stationary on tiny
    table = policy_table(OptimumPolicy(optimum, ("position", "band")), tiny)
    np.testing.assert_array_equal(table, optimum.action)
    result = evaluate_table(tiny, table)
    sim = Simulator(tiny, 1, "smart")
    starts = sim.problem.start_points()
    assert result["n_starts"] == starts.size and result["arrival"] == 1.0
    assert result["return"] == pytest.approx(-optimum.value[0, starts].mean(), rel=1e-9)
    # the same policy flown in the env: the seeded estimate agrees within its noise
    env_fn = lambda: multiuav.parallel_env(tiny, band_policy="smart",  # noqa: E731
                                           obs_features=("position", "band"))
    from multiuav.evaluation import rollout

    records, _ = rollout(OptimumPolicy(optimum, ("position", "band")), env_fn,
                         range(3000, 3300), policy_name="optimum")
    steps = sum(r.steps for r in records)
    flown = 100.0 * sum(r.failures for r in records) / steps
    assert flown == pytest.approx(result["failure_pct"], abs=1.0)


def test_loops_lower_the_arrival_and_bad_tables_are_refused(tiny):
    n = Simulator(tiny, 1, "smart").lattice.n_points
    costs, _ = get_step_costs(tiny, use_disk=False)
    still = evaluate_table(tiny, np.full((2, n), 4), costs)  # always up: never arrives
    assert still["arrival"] == 0.0 and np.isnan(still["mission_steps"])
    with pytest.raises(ValueError, match="shape"):
        evaluate_table(tiny, np.zeros((2, n - 1), dtype=np.int64), costs)
    with pytest.raises(ValueError, match=r"0\.\.11"):
        evaluate_table(tiny, np.full((2, n), 12), costs)
    with pytest.raises(ValueError, match="position and band only"):
        policy_table(None, tiny, ("position", "band", "time"))


@pytest.mark.parametrize("policy", ["blind", "optimal"])
def test_the_exact_evaluation_of_a_random_rule_is_its_planned_value(tiny, policy):
    """Blind's pending flag and the oracle's band are random: the exact evaluation carries
    their distribution through the rule's step outcomes; the expected return from each start
    is minus the plan's value (the plans arrive surely well within K on tiny)."""
    from multiuav.optimum.exact_eval import expected_episodes

    optimum = solve(tiny, policy, use_disk=False)
    problem = Simulator(tiny, 1, policy).problem
    starts = problem.start_points()
    costs, _ = get_step_costs(tiny, use_disk=False)
    e = expected_episodes(costs, problem.lattice.next_point, optimum.action,
                          problem.dest_point, starts, problem.initial_band, problem.max_moves,
                          policy, tiny.reward)
    s0 = int(problem.rule.model_state(problem.initial_band, False))
    assert e["arrival"] == pytest.approx(np.ones(starts.size), abs=1e-6)
    np.testing.assert_allclose(e["return"], -optimum.value[s0, starts], rtol=1e-6)
