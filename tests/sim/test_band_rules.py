"""Band rules as objects (:mod:`multiuav.sim.band_rules`): each rule alone, the registry, and a
toy rule registered here flown end to end through the simulator, the codec and the env."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.config import BAND_NAMES
from multiuav.envs.codec import ActionCodec, default_features
from multiuav.sim import BAND_POLICIES, BAND_RULES, BandRule, Simulator, band_rule, register
from multiuav.sim.band_rules import other_band

TH = np.array([400e3, 4e6])
ACTED = np.array([True, True, True, False])
BAND = np.array([0, 1, 0, 0])


def test_registry_holds_the_six_policies_in_order():
    assert BAND_POLICIES == ("smart", "blind", "optimal", "max_rate", "sub6", "mmwave",
                             "first_fit")
    assert tuple(BAND_RULES)[:7] == BAND_POLICIES
    with pytest.raises(ValueError, match="band_policy must be one of"):
        band_rule("greedy")
    with pytest.raises(TypeError, match="subclass BandRule"):
        register(dict)


def test_other_band_swaps_the_two_bands():
    np.testing.assert_array_equal(other_band(np.array([0, 1, 1])), [1, 0, 0])


def test_smart_switches_the_requests_of_flying_uavs_only():
    rule = band_rule("smart")
    switch = np.array([True, False, True, True])
    np.testing.assert_array_equal(rule.before_move(ACTED, switch, ~ACTED), [1, 0, 1, 0])
    assert rule.before_move(ACTED, None, ACTED) is None
    assert rule.after_link(np.ones((4, 2)), BAND, TH, ACTED) is None


def test_blind_applies_and_sets_the_pending_switch():
    rule = band_rule("blind")
    pending = np.array([True, True, False, True])
    np.testing.assert_array_equal(rule.before_move(ACTED, None, pending), [1, 1, 0, 0])
    failure = np.array([False, True, False, False])
    assert rule.pending_after(failure, pending) is failure


def test_optimal_and_max_rate_choose_after_the_link():
    rates = np.array([[300e3, 5e6], [9e6, 5e6], [360e3, 1e6], [0.0, 9e9]])
    np.testing.assert_array_equal(band_rule("optimal").after_link(rates, BAND, TH, ACTED),
                                  [True, False, False, False])
    # max-rate: mmWave on UAV 2 although it is further below its threshold; UAV 3 did not act
    np.testing.assert_array_equal(band_rule("max_rate").after_link(rates, BAND, TH, ACTED),
                                  [True, True, True, False])
    # first-fit: only where the band fails and the other passes (UAV 2: both fail, kept)
    np.testing.assert_array_equal(band_rule("first_fit").after_link(rates, BAND, TH, ACTED),
                                  [True, False, False, False])


@pytest.mark.parametrize("name", ["sub6", "mmwave"])
def test_single_band_rules_start_on_their_band(name):
    rule = band_rule(name)
    assert BAND_NAMES[rule.initial_band(multiuav.get_scenario("tiny"))] == name
    assert rule.before_move(ACTED, ACTED, ACTED) is None
    assert rule.pending_after(ACTED, ~ACTED) is not ACTED


def test_attributes_drive_the_action_space_and_default_state():
    scenario = multiuav.get_scenario("tiny")
    for name, cls in BAND_RULES.items():
        assert ActionCodec(name).n == 6 * cls.switch_actions
        assert ("band" in default_features(scenario, name)) == cls.observes_band
    assert ActionCodec("smart").n == 12 and ActionCodec("blind").n == 6


class Alternate(BandRule):
    """A toy rule: every flying UAV switches band before each move; the agent sees its band."""

    name = "test_alternate"
    observes_band = True

    def before_move(self, acted, switch, pending):
        return acted.copy()


@pytest.fixture
def alternate():
    register(Alternate)
    yield Alternate
    del BAND_RULES[Alternate.name]


def test_a_registered_toy_rule_works_end_to_end(alternate):
    sim = Simulator(multiuav.get_scenario("tiny"), 2, alternate.name)
    state = sim.reset(0)
    start = state.band.copy()
    for t in range(1, 4):
        r = sim.step(state, np.zeros(2, dtype=np.int64))
        assert r.switched.all()
        np.testing.assert_array_equal(state.band, (start + t) % 2)
    np.testing.assert_array_equal(state.n_switches, [3, 3])

    env = multiuav.parallel_env("tiny", n_uavs=1, band_policy=alternate.name)
    assert env.action_space("uav_0").n == 6
    assert env.obs_codec.features[-1] == "band"
    obs, infos = env.reset(seed=3)
    bands = [infos["uav_0"]["band"]]
    while env.agents:
        obs, _, _, _, infos = env.step({"uav_0": 0})
        bands.append(infos["uav_0"]["band"])
        assert obs["uav_0"][-1] == bands[-1] and infos["uav_0"]["switched"]
    assert bands[1:] == [(bands[0] + t) % 2 for t in range(1, len(bands))]
    assert infos["uav_0"]["n_switches"] == len(bands) - 1


# ---------------------------------------------------------------- planning views

@pytest.fixture
def mmwave_first():
    """The worked example of examples/band_rule.py: a new rule in one file, registered."""
    import runpy
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "band_rule.py"
    rule = runpy.run_path(str(path), run_name="band_rule_example")["MmWaveFirst"]
    yield rule
    del BAND_RULES[rule.name]


@pytest.mark.parametrize("name", ["smart", "blind", "optimal"])
def test_the_generic_planner_equals_each_built_in_planner(name):
    from multiuav.optimum import get_step_costs
    from multiuav.sim.band_rules import plan_objective
    from multiuav.sim.planners import plan_outcomes

    scenario = multiuav.get_scenario("tiny")
    problem = Simulator(scenario, 1, name).problem
    rule = problem.rule
    costs, _ = get_step_costs(scenario, use_disk=False)
    expected = rule.expected_costs(costs)
    for objective in ("reward", "failures"):
        target = plan_objective(scenario.reward, objective)
        own = rule.plan(problem.lattice.next_point, problem.dest_point, expected, target)
        generic = plan_outcomes(rule, problem.lattice.next_point, problem.dest_point,
                                expected, target, tol=1e-12)
        np.testing.assert_allclose(generic.value, own.value, rtol=1e-7, atol=1e-9)


def test_a_new_plannable_rule_is_solved_evaluated_exactly_and_learned(mmwave_first, tmp_path):
    from multiuav.evaluation import rollout
    from multiuav.optimum import OptimumPolicy, get_step_costs, single_uav_reference, solve
    from multiuav.optimum.exact_eval import expected_episodes
    from train.dyna import DynaConfig, train_dyna

    scenario = multiuav.get_scenario("tiny")
    name = mmwave_first.name
    # its env behaviour: mmWave whenever it passes, else sub-6 when that passes, else keep
    rule = band_rule(name)
    rates = np.array([[5e5, 5e6], [5e5, 1e5], [1e4, 1e4], [1e4, 1e4]])
    threshold = np.array([4e5, 4e6])
    switched = rule.after_link(rates, np.array([0, 1, 0, 1]), threshold, np.ones(4, bool))
    np.testing.assert_array_equal(switched, [True, True, False, False])
    # its exact optimum, flown in the env, agrees with its exact evaluation from the same starts
    optimum = solve(scenario, name, use_disk=False)
    env = multiuav.parallel_env(scenario, band_policy=name, obs_features=("position", "band"))
    seeds = range(2_000_000, 2_000_300)
    records, _ = rollout(OptimumPolicy(optimum), lambda: env, seeds, policy_name="optimum")
    problem = env.sim.problem
    starts = np.array([int(env.sim.reset(seed).point[0]) for seed in seeds])
    costs, _ = get_step_costs(scenario, use_disk=False)
    exact = expected_episodes(costs, problem.lattice.next_point, optimum.action,
                              problem.dest_point, starts, problem.initial_band,
                              problem.max_moves, name, scenario.reward)
    np.testing.assert_allclose(exact["return"], -optimum.value[0, starts], rtol=1e-6)
    for key in ("failures", "switches", "steps"):  # the path depends on the random band
        flown = np.array([getattr(r, key) for r in records], dtype=float)
        se = flown.std() / np.sqrt(len(flown))
        assert abs(flown.mean() - exact[key].mean()) < 4 * se + 1e-3, key
    ref = single_uav_reference(scenario, problem.lattice.to_metres(
        problem.lattice.coords[starts[:3]]), [scenario.episode.destination_m] * 3, name,
        use_disk=False, progress=False)
    np.testing.assert_allclose(ref.failures, exact["failures"][:3], rtol=1e-9)
    # the model-based learner learns it like the oracle (both bands' rates at each point)
    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        measurements=1280, n_flights=64, eval_every=1280, replan_every=640,
        updates_per_step=1, onpolicy_starts=16, eval_plan=True,
        ddqn={"n_eval_episodes": 2, "batch_size": 32, "net_arch": [32, 32],
              "band_policy": name, "obs_features": ["position", "band"]})
    run = train_dyna(config, runs_dir=tmp_path, progress=False)
    saved = np.load(run / "radio_map_estimate.npz")
    assert "switch_sum" in saved.files and saved["count"][0].sum() == saved["count"][1].sum()
