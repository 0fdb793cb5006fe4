"""Expected step costs against Monte Carlo of the simulator itself (MODEL §14)."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.optimum.costs import quadrature_error, sinr_cdf, step_costs
from multiuav.sim.core import Simulator, oracle_band

POINTS = [(120.0, 60.0, 60.0), (300.0, 250.0, 70.0), (20.0, 380.0, 80.0)]


def _simulated(scenario, point_m, n):
    """Both bands' rates at ``point_m`` at reset of ``n`` episodes: the simulator's own fading."""
    sim = Simulator(scenario, 1, "optimal")
    start = sim.to_lattice(np.array([point_m]))[0]
    rates = np.array([sim.reset(seed, starts={0: start}).link.rate_bps[0] for seed in range(n)])
    return sim, int(start @ sim.lattice.strides), rates


@pytest.mark.parametrize("overrides", [{}, {"bands": {"mmwave": {"nakagami_m_nlos": 2.0}},
                                            "threshold": "T1"}])
def test_costs_match_monte_carlo_of_the_simulator(overrides):
    scenario = multiuav.get_scenario("tiny", overrides)
    costs = step_costs(scenario)
    n = 2000
    for point_m in POINTS:
        sim, p, rates = _simulated(scenario, point_m, n)
        th = sim.threshold_bps
        cap = scenario.reward.rate_cost_cap
        cost = np.minimum(th / np.maximum(rates, 1e-300), cap)  # (n, 2)
        for b in range(2):
            fail = rates[:, b] < th[b]
            se = max(np.sqrt(fail.mean() * (1 - fail.mean()) / n), 1 / n)
            assert costs.p_fail[b, p] == pytest.approx(fail.mean(), abs=4.5 * se)
            se = cost[:, b].std() / np.sqrt(n) + 1e-4
            assert costs.c_rate[b, p] == pytest.approx(cost[:, b].mean(), abs=4.5 * se)
            passing = np.where(~fail, cost[:, b], 0.0)
            assert costs.pass_cost[b, p] == pytest.approx(passing.mean(),
                                                          abs=4.5 * passing.std() / np.sqrt(n)
                                                          + 1e-4)
            chosen = oracle_band(rates, np.full(n, b), th, np.ones(n, dtype=bool))
            keep = chosen == b
            se = max(np.sqrt(keep.mean() * (1 - keep.mean()) / n), 1 / n)
            assert costs.oracle_keep[b, p] == pytest.approx(keep.mean(), abs=4.5 * se)
            oc = cost[np.arange(n), chosen]
            assert costs.oracle_rate_cost[b, p] == pytest.approx(
                oc.mean(), abs=4.5 * oc.std() / np.sqrt(n) + 1e-4)
        assert costs.both_fail[p] == pytest.approx(
            np.mean((rates < th).all(axis=1)), abs=4.5 * np.sqrt(0.25 / n))


def test_without_fading_the_costs_are_the_simulators_step_costs():
    scenario = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
    costs = step_costs(scenario)
    for point_m in POINTS:
        sim, p, rates = _simulated(scenario, point_m, 1)
        th = sim.threshold_bps
        np.testing.assert_array_equal(costs.p_fail[:, p], rates[0] < th)
        np.testing.assert_allclose(costs.c_rate[:, p], np.minimum(th / rates[0], 5.0),
                                   rtol=1e-9)
        chosen = oracle_band(rates, np.array([0]), th, np.ones(1, dtype=bool))[0]
        assert costs.oracle_keep[0, p] == float(chosen == 0)


def test_rayleigh_closed_form():
    rng = np.random.default_rng(0)
    signal, interferer = rng.uniform(1, 2, size=5), rng.uniform(0, 1, size=(5, 3))
    gamma = np.array([[0.1], [1.0], [3.0]]) * np.ones(5)
    want = 1 - np.exp(-gamma * 0.2 / signal) / np.prod(
        1 + gamma[..., None] * interferer / signal[:, None], axis=-1)
    got = sinr_cdf(gamma, signal, interferer, 0.2, np.ones(5, dtype=int), 1.0)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_quadrature_error_is_small_on_tiny():
    errors = quadrature_error(multiuav.get_scenario("tiny"))
    assert errors["p_fail"] == 0.0
    assert max(errors.values()) < 2e-3


def test_unsupported_settings_are_named():
    with pytest.raises(NotImplementedError, match="ergodic"):
        step_costs(multiuav.get_scenario("tiny", {"channel": {"rate": "ergodic"}}))
    with pytest.raises(NotImplementedError, match="nakagami_m_los"):
        step_costs(multiuav.get_scenario("tiny", {"bands": {"sub6": {"nakagami_m_los": 1.5}}}))
    with pytest.raises(ValueError, match="nodes"):
        step_costs(multiuav.get_scenario("tiny"), nodes=1)
