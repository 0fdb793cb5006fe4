"""The N-UAV yardsticks (MODEL §15): exact joint evaluation, selfish and coordinated plans."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.evaluation import rollout
from multiuav.optimum import single_uav_reference, solve
from multiuav.optimum.joint import coordinated_plan, selfish_plan
from multiuav.optimum.joint_br import OtherPlans, best_response
from multiuav.optimum.joint_model import JointModel, JointPaths, evaluate_joint
from multiuav.optimum.joint_policy import JOINT_FEATURES, FixedEpisodes, JointPlanPolicy
from multiuav.policies import ShortestPathPolicy

TINY_DEST = (320.0, 320.0, 70.0)
#: three UAVs of tiny to three destinations; two share a destination, all meet near it
STARTS = [(200.0, 200.0, 60.0), (220.0, 180.0, 60.0), (150.0, 250.0, 80.0)]
DESTS = [TINY_DEST, TINY_DEST, (300.0, 200.0, 60.0)]
FAST = {"use_disk": False}


def tiny(fading: bool, coupling: str = "network_band"):
    return multiuav.get_scenario("tiny", {"channel": {"fading": fading},
                                          "network": {"coupling": coupling}})


def _solve_path(scenario, objective, start_m):
    """The one-UAV optimum's path from ``start_m`` to tiny's destination (solve's table)."""
    opt = solve(scenario, "smart", objective, use_disk=False)
    model = JointModel(scenario, objective, use_disk=False)
    point = int(model.flat_points([start_m], "s")[0])
    band, points, bands = model.initial_band, [point], [model.initial_band]
    timed = opt.action.ndim == 3
    for t in range(model.max_moves):
        a = int(opt.action[opt.action.shape[0] - 1 - t, band, point] if timed
                else opt.action[band, point])
        band ^= a >= 6
        point = int(model.lattice.next_point[point, a % 6])
        points.append(point)
        bands.append(band)
        if point == opt.dest_point:
            break
    return opt.value[model.initial_band, points[0]], np.array(points), np.array(bands)


@pytest.mark.parametrize("fading", [False, True])
@pytest.mark.parametrize("objective", ["reward", "failures"])
def test_one_uav_coordinated_is_the_one_uav_optimum(fading, objective):
    scenario = tiny(fading)
    start = (150.0, 200.0, 70.0)
    plan = coordinated_plan(scenario, [start], [TINY_DEST], objective=objective, **FAST)
    value, points, bands = _solve_path(scenario, objective, start)
    steps = points.size - 1
    assert plan.team_cost == pytest.approx(value, rel=1e-9)
    np.testing.assert_array_equal(plan.points[0, :steps + 1], points)
    np.testing.assert_array_equal(plan.bands[0, :steps + 1], bands)
    assert (plan.points[0, steps:] == points[-1]).all() and plan.expected["steps"][0] == steps
    ref = single_uav_reference(scenario, [start], [TINY_DEST], objective=objective,
                               progress=False, **FAST)
    np.testing.assert_allclose(plan.expected["return"], ref.expected_return, rtol=1e-9)
    np.testing.assert_allclose(plan.expected["failures"], ref.failures, rtol=1e-9, atol=1e-12)


def _fly(plan, seeds):
    """Per-UAV flown (failures, steps, switches, arrived, paper return), (N, seeds) each."""
    env = multiuav.parallel_env(plan.scenario, n_uavs=plan.n_uavs, obs_features=JOINT_FEATURES)
    records, _ = rollout(JointPlanPolicy(plan), lambda: FixedEpisodes.of(env, plan), seeds,
                         "joint plan")
    out = {}
    for key in ("failures", "steps", "switches", "arrived", "paper_return"):
        out[key] = np.array([[getattr(r, key) for r in records if r.agent == f"uav_{u}"]
                             for u in range(plan.n_uavs)], dtype=float)
    return out


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_evaluate_joint_equals_the_flights_without_fading(coupling):
    plan = coordinated_plan(tiny(False, coupling), STARTS, DESTS, **FAST)
    flown = _fly(plan, [7])
    e = plan.expected
    for key, exact in (("failures", "failures"), ("steps", "steps"), ("switches", "switches"),
                       ("arrived", "arrival")):
        np.testing.assert_array_equal(flown[key][:, 0], e[exact])
    np.testing.assert_allclose(flown["paper_return"][:, 0], e["return"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_evaluate_joint_agrees_with_the_flights_within_their_ci(coupling):
    plan = selfish_plan(tiny(True, coupling), STARTS, DESTS, **FAST)
    flown = _fly(plan, range(1000, 1250))
    e = plan.expected
    for key, exact in (("failures", "failures"), ("paper_return", "return")):
        mean, se = flown[key].mean(axis=1), flown[key].std(axis=1) / np.sqrt(250)
        assert (np.abs(mean - e[exact]) <= 4.0 * se + 1e-9).all(), (key, mean, e[exact], se)
    np.testing.assert_array_equal(flown["steps"][:, 0], e["steps"])
    # the coupling matters here: the exact numbers differ from the UAVs alone
    assert (e["failures"] > plan.info["alone"]["failures"] + 0.05).any()


def test_coordinated_is_a_best_response_and_never_worse_than_selfish():
    scenario = tiny(True, "network_band")
    plan = coordinated_plan(scenario, STARTS, DESTS, radius=2, slack=3, **FAST)
    selfish = selfish_plan(scenario, STARTS, DESTS, **FAST)
    assert plan.info["stopped"] == "converged"
    assert plan.team_cost <= selfish.team_cost + 1e-12
    assert plan.team_cost < selfish.team_cost - 1.0  # it coordinates here
    assert plan.info["costs_per_round"] == sorted(plan.info["costs_per_round"], reverse=True)
    model = JointModel(scenario, "reward", use_disk=False)
    for u in range(plan.n_uavs):
        o = np.delete(np.arange(plan.n_uavs), u)
        others = OtherPlans.of(model, plan.points[o], plan.bands[o], plan.expected["steps"][o]
                               .astype(int))
        br = best_response(model, others, plan.points[u], plan.bands[u],
                           int(plan.destinations[u]), radius=2, slack=3)
        assert br.current - br.value <= plan.info["tolerance"]
        assert br.current == pytest.approx(br.value, abs=1e-6)


def test_coordinated_is_a_best_response_on_the_whole_lattice_without_fading():
    """With a corridor covering the lattice and every step, each UAV's best response is the
    exact time-indexed one: no UAV can improve the team cost alone."""
    scenario = tiny(False, "full_buffer")
    plan = coordinated_plan(scenario, STARTS[:2], DESTS[:2], radius=100, slack=60, **FAST)
    model = JointModel(scenario, "reward", use_disk=False)
    for u in (0, 1):
        o = [1 - u]
        others = OtherPlans.of(model, plan.points[o], plan.bands[o],
                               plan.expected["steps"][o].astype(int))
        br = best_response(model, others, plan.points[u], plan.bands[u],
                           int(plan.destinations[u]), radius=100, slack=60)
        assert br.value >= br.current - plan.info["tolerance"]


def test_the_alone_optimum_bounds_every_uav_under_full_buffer():
    scenario = tiny(True, "full_buffer")
    objective = "failures"
    plans = [selfish_plan(scenario, STARTS, DESTS, objective=objective, **FAST),
             coordinated_plan(scenario, STARTS, DESTS, objective=objective, **FAST)]
    alone = plans[0].info["alone"]
    model = JointModel(scenario, objective, use_disk=False)
    for plan in plans:
        # exactly in expectation: coupled costs of every UAV >= its alone optimum, and >= the
        # same path flown alone, step by step
        assert (plan.expected["cost"] >= alone["cost"] - 1e-12).all()
        for u in range(plan.n_uavs):
            own = evaluate_joint(model, JointPaths(plan.points[u:u + 1], plan.bands[u:u + 1],
                                                   plan.destinations[u:u + 1]))
            assert plan.expected["failures"][u] >= own["failures"][0] - 1e-12
        flown = _fly(plan, range(3000, 3150))
        cost = flown["failures"] + 1e-3 * (flown["steps"] + flown["switches"])
        mean, se = cost.mean(axis=1), cost.std(axis=1) / np.sqrt(150)
        assert (mean >= alone["cost"] - 3.0 * se - 1e-12).all()
    # any policy, e.g. the shortest lattice path on sub-6
    env = multiuav.parallel_env(scenario, n_uavs=3, obs_features=JOINT_FEATURES)
    records, _ = rollout(ShortestPathPolicy(scenario, JOINT_FEATURES),
                         lambda: FixedEpisodes(env, STARTS, DESTS), range(150), "shortest")
    for u in range(3):
        rows = [r for r in records if r.agent == f"uav_{u}"]
        cost = np.array([r.failures + 1e-3 * (r.steps + r.switches) for r in rows])
        assert cost.mean() >= alone["cost"][u] - 3.0 * cost.std() / np.sqrt(len(rows))


def test_bad_input_is_refused_naming_it():
    scenario = tiny(False)
    with pytest.raises(ValueError, match="one row per UAV"):
        coordinated_plan(scenario, STARTS, DESTS[:2], **FAST)
    with pytest.raises(ValueError, match=r"starts must be \(N, 3\)"):
        coordinated_plan(scenario, [(0.0, 0.0)], [TINY_DEST], **FAST)
    with pytest.raises(ValueError, match="UAV 1: start equals destination"):
        selfish_plan(scenario, [STARTS[0], TINY_DEST], [TINY_DEST] * 2, **FAST)
    with pytest.raises(ValueError, match="band_policy must be one of"):
        coordinated_plan(scenario, STARTS, DESTS, band_policy="blind", **FAST)
    with pytest.raises(ValueError, match="objective must be one of"):
        coordinated_plan(scenario, STARTS, DESTS, objective="x", **FAST)
    with pytest.raises(ValueError, match=r"destinations: .*lattice"):
        coordinated_plan(scenario, STARTS[:1], [(900.0, 0.0, 60.0)], **FAST)
    with pytest.raises(ValueError, match="n_rounds must be an integer >= 1"):
        coordinated_plan(scenario, STARTS, DESTS, n_rounds=0, **FAST)
    model = JointModel(scenario, use_disk=False)
    points = np.zeros((2, 5), dtype=int)
    with pytest.raises(ValueError, match="both be"):
        evaluate_joint(model, (points, points[:1]))
    with pytest.raises(ValueError, match="destinations: expected 2"):
        evaluate_joint(model, (points + 1, points, [3]))
    with pytest.raises(ValueError, match="not one move"):
        evaluate_joint(model, (np.array([[0, 500, 501]]), np.zeros((1, 3), int)))
    with pytest.raises(ValueError, match="before its destination"):
        evaluate_joint(model, (np.array([[0, 1, 2]]), np.zeros((1, 3), int), [9]))


def _fly_oracle(plan, seeds):
    env = multiuav.parallel_env(plan.scenario, n_uavs=plan.n_uavs, band_policy="optimal",
                                obs_features=JOINT_FEATURES)
    records, _ = rollout(JointPlanPolicy(plan), lambda: FixedEpisodes.of(env, plan), seeds,
                         "oracle plan")
    return {key: np.array([[getattr(r, key) for r in records if r.agent == f"uav_{u}"]
                           for u in range(plan.n_uavs)], dtype=float)
            for key in ("failures", "steps", "switches", "paper_return")}


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_oracle_plans_without_fading_are_the_simulator_run(coupling):
    scenario = tiny(False, coupling)
    plan = coordinated_plan(scenario, STARTS, DESTS, band_policy="optimal", n_rounds=2, **FAST)
    selfish = selfish_plan(scenario, STARTS, DESTS, band_policy="optimal", **FAST)
    assert plan.team_cost <= selfish.team_cost + 1e-12
    flown = _fly_oracle(plan, [3])
    for key, exact in (("failures", "failures"), ("steps", "steps"), ("switches", "switches")):
        np.testing.assert_array_equal(flown[key][:, 0], plan.expected[exact])
    np.testing.assert_allclose(flown["paper_return"][:, 0], plan.expected["return"], atol=1e-9)


def test_one_uav_oracle_plan_is_exact_against_flights():
    """One UAV: the oracle's band law along the planned moves is carried forward exactly."""
    plan = coordinated_plan(tiny(True), STARTS[2:], DESTS[2:], band_policy="optimal",
                            objective="failures", **FAST)
    flown = _fly_oracle(plan, range(2000, 2400))
    for key, exact in (("failures", "failures"), ("switches", "switches"),
                       ("paper_return", "return")):
        mean, se = flown[key].mean(axis=1), flown[key].std(axis=1) / np.sqrt(400)
        assert (np.abs(mean - plan.expected[exact]) <= 4.0 * se + 1e-9).all(), key
    # the open-loop optimum alone cannot beat the one-UAV (closed-loop) exact optimum
    ref = single_uav_reference(plan.scenario, STARTS[2:], DESTS[2:], "optimal", "failures",
                               progress=False, **FAST)
    alone = ref.failures + 1e-3 * (ref.steps + ref.switches)
    assert plan.team_cost >= alone.sum() - 1e-9


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_the_pair_move_on_the_whole_lattice_is_the_exact_two_uav_optimum(coupling):
    from multiuav.optimum.joint_exact import joint_optimum_2uav, joint_scenario
    from multiuav.optimum.joint_pair import pair_response

    opt = joint_optimum_2uav(joint_scenario(coupling), "reward")
    t = opt.tables
    model = JointModel(t.scenario, "reward", use_disk=False)
    none = OtherPlans.of(model, np.zeros((0, t.max_moves + 1), int),
                         np.zeros((0, t.max_moves + 1), int), np.zeros(0, int))
    for i in (0, 100, 400):
        plan = selfish_plan(t.scenario, np.asarray(opt.pairs[i]), np.full(2, t.dest),
                            model=model, **FAST)
        pr = pair_response(model, none, plan.points, plan.bands, plan.destinations,
                           plan.expected["steps"].astype(int), 1, t.max_moves, radius=20,
                           slack=20)
        exact = evaluate_joint(model, JointPaths(pr.points, pr.bands, plan.destinations))
        assert exact["cost"].sum() == pytest.approx(opt.value[i], abs=1e-9)
        assert pr.value == pytest.approx(opt.value[i], abs=1e-9)


def test_plans_are_cached_on_disk_and_a_corrupt_file_is_recomputed(tmp_path):
    from multiuav.optimum.joint import JointCacheWarning

    scenario = tiny(False)
    kw = {"cache_dir": tmp_path, "n_rounds": 2}
    first = coordinated_plan(scenario, STARTS, DESTS, **kw)
    again = coordinated_plan(scenario, STARTS, DESTS, **kw)
    assert not first.info["cached"] and again.info["cached"]
    np.testing.assert_array_equal(first.points, again.points)
    assert again.team_cost == first.team_cost
    for path in tmp_path.glob("joint-plan-*.npz"):
        path.write_bytes(b"not a zip file")
    with pytest.warns(JointCacheWarning, match="unusable"):
        redone = coordinated_plan(scenario, STARTS, DESTS, **kw)
    assert not redone.info["cached"] and redone.team_cost == first.team_cost


def test_the_command_reports_the_three_yardsticks(capsys):
    import json

    from eval.joint import main

    code = main(["--scenario", "tiny", "--overrides", '{"episode": {"destination_m": null}}',
                 "--n-uavs", "2", "--flights", "3", "--coupling", "full_buffer", "--json",
                 "--no-disk", "--no-progress", "--n-boot", "50"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    methods = out["couplings"]["full_buffer"]["methods"]
    assert set(methods) == {"alone", "selfish", "coordinated"}
    assert methods["coordinated"]["team_cost"] <= methods["selfish"]["team_cost"] + 1e-12
    assert methods["alone"]["team_cost"] <= methods["coordinated"]["team_cost"] + 1e-12
    lo, hi = methods["coordinated"]["flown_failure_pct_ci"]
    assert lo <= methods["coordinated"]["flown_failure_pct"] <= hi
