"""The single-UAV exact optimum of each UAV (per-UAV destinations) and its command."""

from __future__ import annotations

import json

import numpy as np
import pytest

import multiuav
from eval.multi_reference import draw_episodes
from eval.multi_reference import main as reference_main
from multiuav.evaluation import rollout
from multiuav.optimum import (
    OPTIMUM_FEATURES,
    OptimumPolicy,
    evaluate_table,
    get_step_costs,
    single_uav_reference,
    solve,
)
from multiuav.sim.core import Simulator

TINY_DEST = (320.0, 320.0, 70.0)  # the tiny scenario's fixed destination


@pytest.fixture(scope="module")
def tiny():
    return multiuav.get_scenario("tiny")


@pytest.fixture(scope="module")
def region(tiny):
    """Every start of tiny's start region, in metres, and the matching destinations."""
    sim = Simulator(tiny, 1, "smart")
    starts = sim.to_metres(sim.lattice.coords[sim.problem.start_points()])
    return starts, np.repeat([TINY_DEST], len(starts), axis=0)


def test_smart_reference_equals_the_exact_evaluation_of_the_solved_optimum(tiny, region):
    ref = single_uav_reference(tiny, *region, use_disk=False, progress=False)
    exact = evaluate_table(tiny, solve(tiny, "smart", use_disk=False).action)
    assert ref.info["plans"] == 1 and ref.info["capped"] == 0
    assert ref.failure_pct == pytest.approx(exact["failure_pct"], rel=1e-12)
    assert ref.mission_steps == pytest.approx(exact["mission_steps"], rel=1e-12)
    assert ref.arrival.mean() == exact["arrival"] == 1.0
    assert ref.switches.mean() == pytest.approx(exact["switches"], rel=1e-12)
    assert ref.expected_return.mean() == pytest.approx(exact["return"], rel=1e-12)


@pytest.mark.parametrize("objective", ["reward", "failures"])
def test_oracle_reference_matches_the_planner_value(tiny, region, objective):
    """The planner's value is the expected cost of the plan: −return (reward) or failures
    + 0.001 (moves + switches) (failures), wherever the episode surely ends within K."""
    ref = single_uav_reference(tiny, *region, "optimal", objective, use_disk=False,
                               progress=False)
    value = solve(tiny, "optimal", objective, use_disk=False).value[
        0, Simulator(tiny, 1, "smart").problem.start_points()]
    if objective == "reward":
        assert ref.arrival.min() > 1 - 1e-12
        np.testing.assert_allclose(-ref.expected_return, value, rtol=0, atol=1e-9)
    else:
        sure = ref.arrival > 1 - 1e-12
        assert sure.mean() > 0.5
        cost = ref.failures + 1e-3 * (ref.steps + ref.switches)
        np.testing.assert_allclose(cost[sure], value[sure], rtol=0, atol=1e-9)


def test_oracle_reference_agrees_with_the_oracle_flown_in_the_env(tiny):
    optimum = solve(tiny, "optimal", use_disk=False)
    env = multiuav.parallel_env(tiny, band_policy="optimal",
                                obs_features=OPTIMUM_FEATURES["optimal"])
    records, _ = rollout(OptimumPolicy(optimum), lambda: env, range(5000, 5300),
                         policy_name="oracle optimum")
    starts = []
    for seed in range(5000, 5300):
        starts.append(env.sim.to_metres(env.sim.reset(seed).pos[0]))
    ref = single_uav_reference(tiny, starts, [TINY_DEST] * len(starts), "optimal",
                               use_disk=False, progress=False)
    flown = 100.0 * sum(r.failures for r in records) / sum(r.steps for r in records)
    assert flown == pytest.approx(ref.failure_pct, abs=1.0)
    assert sum(r.steps for r in records) / len(records) == pytest.approx(ref.steps.mean(),
                                                                        abs=0.5)


def test_smart_failures_are_the_sum_of_p_fail_along_the_followed_path(tiny):
    dest, start = (100.0, 300.0, 60.0), (300.0, 200.0, 80.0)  # not tiny's destination
    ref = single_uav_reference(tiny, [start], [dest], use_disk=False, progress=False)
    sim = Simulator(tiny, 1, "smart")
    costs, _ = get_step_costs(tiny, use_disk=False)
    # plan by hand on a copy of tiny whose fixed destination is ``dest``
    moved = multiuav.get_scenario("tiny", {"episode": {"destination_m": dest}})
    action = solve(moved, "smart", use_disk=False).action
    point = int(sim.to_lattice(np.array([start]))[0] @ sim.lattice.strides)
    goal = int(sim.to_lattice(np.array([dest]))[0] @ sim.lattice.strides)
    band, fails, steps = 0, 0.0, 0
    while point != goal and steps < sim.max_moves:
        a = int(action[band, point])
        band ^= a >= 6
        point = int(sim.lattice.next_point[point, a % 6])
        fails += costs.p_fail[band, point]
        steps += 1
    assert point == goal and fails > 0
    assert ref.failures[0] == pytest.approx(fails, rel=1e-12)
    assert ref.steps[0] == steps and ref.arrival[0] == 1.0 and ref.arrived_steps[0] == steps
    assert ref.failure_pct == pytest.approx(100.0 * fails / steps, rel=1e-12)


def test_bad_input_is_refused_naming_it(tiny):
    kw = {"use_disk": False, "progress": False}
    with pytest.raises(ValueError, match="same number of UAVs"):
        single_uav_reference(tiny, [(0.0, 0.0, 60.0)] * 2, [TINY_DEST], **kw)
    with pytest.raises(ValueError, match=r"starts must be a \(U, 3\)"):
        single_uav_reference(tiny, [(0.0, 0.0)], [TINY_DEST], **kw)
    with pytest.raises(ValueError, match="destinations: positions are not lattice points"):
        single_uav_reference(tiny, [(0.0, 0.0, 60.0)], [(900.0, 0.0, 60.0)], **kw)
    with pytest.raises(ValueError, match="starts: positions are not lattice points"):
        single_uav_reference(tiny, [(5.0, 0.0, 60.0)], [TINY_DEST], **kw)
    with pytest.raises(ValueError, match="policy must be one of"):
        single_uav_reference(tiny, [(0.0, 0.0, 60.0)], [TINY_DEST], "max_rate", **kw)
    with pytest.raises(ValueError, match="objective must be one of"):
        single_uav_reference(tiny, [(0.0, 0.0, 60.0)], [TINY_DEST], objective="x", **kw)
    with pytest.raises(ValueError, match="UAV 0: start equals destination"):
        single_uav_reference(tiny, [TINY_DEST], [TINY_DEST], **kw)


RANDOM_DEST = '{"episode": {"destination_m": null}}'


def test_the_command_draws_the_study_episodes_and_writes_its_json(tmp_path, capsys):
    out = tmp_path / "ref.json"
    code = reference_main(["--scenario", "tiny", "--overrides", RANDOM_DEST, "--n-uavs", "2",
                           "--episodes", "3", "--n-boot", "50", "--json", "--no-progress",
                           "--out", str(out)])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert {k: v for k, v in written.items() if k != "per_uav"} == printed
    assert printed["n_uavs"] == 2 and printed["threshold"] == "T3"
    assert set(printed["policies"]) == {"smart", "blind", "optimal"}
    for policy in ("smart", "blind", "optimal"):
        s = printed["policies"][policy]
        for key in ("failure_pct", "mission_steps", "arrival", "switches", "return"):
            low, high = s[f"{key}_ci"]
            assert low <= s[key] + 1e-9 and s[key] <= high + 1e-9
        assert s["uavs"] == 6 and 0 < s["failure_pct"] < 100
        assert set(s["solve"]) == {"plans", "plan_seconds", "capped", "costs_seconds",
                                   "costs_cached"}
    # the per-UAV rows are the env's own draws of those seeds, UAV by UAV
    _, rows = draw_episodes("tiny", 2, range(2_000_000, 2_000_003), "optimal", "T3",
                            json.loads(RANDOM_DEST))
    env = multiuav.parallel_env("tiny", n_uavs=2, episode={"destination_m": None})
    state = env.sim.reset(2_000_001)  # what the study's rollout draws for that seed
    assert rows[3]["agent"] == "uav_1" and rows[3]["episode_seed"] == 2_000_001
    assert rows[3]["start_m"] == env.sim.to_metres(state.pos[1]).tolist()
    assert rows[3]["destination_m"] == env.sim.to_metres(state.dest[1]).tolist()
    optimal = [r for r in written["per_uav"] if r["policy"] == "optimal"]
    assert [{k: r[k] for k in rows[0]} for r in optimal] == rows
