"""Exact evaluation of deterministic smart policy tables."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.optimum import OptimumPolicy, evaluate_table, get_step_costs, policy_table, solve
from multiuav.optimum.exact_eval import start_points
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
    starts = start_points(sim)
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
    n = Simulator(tiny, 1, "smart")._next_point.shape[0]
    costs, _ = get_step_costs(tiny, use_disk=False)
    still = evaluate_table(tiny, np.full((2, n), 4), costs)  # always up: never arrives
    assert still["arrival"] == 0.0 and np.isnan(still["mission_steps"])
    with pytest.raises(ValueError, match="shape"):
        evaluate_table(tiny, np.zeros((2, n - 1), dtype=np.int64), costs)
    with pytest.raises(ValueError, match=r"0\.\.11"):
        evaluate_table(tiny, np.full((2, n), 12), costs)
    with pytest.raises(ValueError, match="position and band only"):
        policy_table(None, tiny, ("position", "band", "time"))
