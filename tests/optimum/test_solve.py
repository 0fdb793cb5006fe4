"""Solving scenarios exactly, flying the solutions in the env, the disk cache, the command."""

from __future__ import annotations

import itertools
import json
import warnings

import numpy as np
import pytest

import multiuav
from eval.optimum import main as optimum_main
from multiuav.optimum import OPTIMUM_FEATURES, OptimumPolicy, get_step_costs, solve
from multiuav.optimum.solve import OptimumCacheWarning, clear_memory_cache
from multiuav.policies import ShortestPathPolicy
from multiuav.sim.core import Simulator

# 3 x 2 x 2 lattice points (x 0..20, y 0..10, h 60..70), two DUs at its corners, no fading
MICRO = {"area": {"x_max_m": 20.0, "y_max_m": 10.0, "h_min_m": 60.0, "h_max_m": 70.0},
         "episode": {"destination_m": (20.0, 10.0, 70.0), "start_min_manhattan_m": 10.0,
                     "start_max_manhattan_m": 30.0, "max_moves": 20},
         "network": {"du_xy_m": ((0.0, 0.0), (20.0, 10.0)), "du_height_m": (25.0, 25.0)},
         "channel": {"fading": False}, "threshold": "T2"}


def _micro(**extra):
    return multiuav.get_scenario("tiny", {**MICRO, **extra})


def _brute_force(sim, costs, weights, start, band, max_len):
    """Least cost over every action sequence of ≤ max_len moves from (start, band) to the
    destination (depth-first, bounded by the best found)."""
    dest = int(sim.fixed_dest @ sim.lattice.strides)
    time_w, rate_w, switch_w = weights
    best = [np.inf]

    def visit(p, b, total, depth):
        if total >= best[0]:
            return
        if p == dest:
            best[0] = total
            return
        if depth == max_len:
            return
        for a in range(12):
            b2 = b ^ (a >= 6)
            q = int(sim.lattice.next_point[p, a % 6])
            visit(q, b2, total + time_w + rate_w * costs.c_rate[b2, q] + switch_w * (a >= 6),
                  depth + 1)

    visit(start, band, 0.0, 0)
    return best[0]


def test_smart_optimum_equals_brute_force_and_its_env_return(tmp_path):
    scenario = _micro()
    optimum = solve(scenario, "smart", cache_dir=tmp_path)
    costs, _ = get_step_costs(scenario, cache_dir=tmp_path)
    sim = Simulator(scenario, 1, "smart", cache_dir=tmp_path)
    r = scenario.reward
    assert 0 < costs.p_fail.mean() < 1  # some points fail: the band choice matters
    assert optimum.info["max_planned_moves"] <= 6
    for p, b in itertools.product(range(sim.lattice.next_point.shape[0]), range(2)):
        if p == optimum.dest_point:
            continue
        brute = _brute_force(sim, costs, (r.time, r.rate, r.switch), p, b, 6)
        assert optimum.value[b, p] == pytest.approx(brute, rel=1e-12)
    # flown in the env from every start: the return is exactly −V
    env = multiuav.parallel_env(scenario, band_policy="smart", cache_dir=tmp_path,
                                obs_features=OPTIMUM_FEATURES["smart"])
    policy = OptimumPolicy(optimum)
    for p in range(sim.lattice.next_point.shape[0]):
        if p == optimum.dest_point:
            continue
        x, y, h = sim.to_metres(sim.lattice.coords[p])
        obs, _ = env.reset(seed=0, options={"start": {"uav_0": (x, y, h)}})
        total = 0.0
        while env.agents:
            action, _ = policy.predict(obs["uav_0"])
            obs, rew, _, _, _ = env.step({"uav_0": int(action[0])})
            total += rew["uav_0"]
        assert total == pytest.approx(-optimum.value[0, p], abs=1e-9)


def _path_value(scenario, costs, sim, policy, start):
    """Exact expected cost of the shortest lattice path from ``start`` (sub-6) with the band
    rule ``policy``: the band / pending distribution propagated along the fixed path."""
    r = scenario.reward
    path_policy = ShortestPathPolicy(scenario, ("position",))
    pos, total = sim.lattice.coords[start].copy(), 0.0
    dist = np.array([[1.0, 0.0], [0.0, 0.0]])  # [band, pending]
    dest = int(sim.fixed_dest @ sim.lattice.strides)
    p = start
    while p != dest:
        obs = (pos / np.maximum(np.array(scenario.area.shape) - 1, 1))[None]
        move = int(path_policy.predict(obs)[0][0])
        p = int(sim.lattice.next_point[p, move])
        pos = sim.lattice.coords[p]
        if policy == "blind":
            total += r.switch * dist[:, 1].sum()
            band = dist.sum(axis=1)[::-1] * 0 + np.array([dist[0, 0] + dist[1, 1],
                                                          dist[1, 0] + dist[0, 1]])
            total += r.time + r.rate * (band * costs.c_rate[:, p]).sum()
            dist = np.stack([band * (1 - costs.p_fail[:, p]), band * costs.p_fail[:, p]], 1)
        elif policy == "optimal":
            band = dist[:, 0]
            keep = costs.oracle_keep[:, p]
            total += r.time + (band * (r.rate * costs.oracle_rate_cost[:, p]
                                       + r.switch * (1 - keep))).sum()
            new = band * keep + band[::-1] * (1 - keep[::-1])
            dist = np.stack([new, np.zeros(2)], 1)
        else:  # smart that never switches, on sub-6
            total += r.time + r.rate * costs.c_rate[0, p]
    return total


@pytest.mark.parametrize("policy", ["smart", "blind", "optimal"])
def test_with_fading_the_optimum_beats_the_scripted_paths(policy, tmp_path):
    scenario = multiuav.get_scenario("tiny")
    optimum = solve(scenario, policy, cache_dir=tmp_path)
    costs, _ = get_step_costs(scenario, cache_dir=tmp_path)
    sim = Simulator(scenario, 1, policy, cache_dir=tmp_path)
    starts = [int(sim.reset(seed).point[0]) for seed in range(20)]
    value = optimum.value[0]  # band 0, nothing pending (the model state 0)
    for p in starts:
        assert value[p] <= _path_value(scenario, costs, sim, policy, p) + 1e-9
    # and by Monte Carlo in the env, on common random numbers from one fixed start
    start = tuple(sim.to_metres(sim.lattice.coords[starts[0]]))
    returns = {}
    for name in ("optimum", "scripted"):
        env = multiuav.parallel_env(scenario, band_policy=policy, cache_dir=tmp_path,
                                    obs_features=OPTIMUM_FEATURES[policy])
        agent = OptimumPolicy(optimum) if name == "optimum" else ShortestPathPolicy(
            scenario, env.obs_codec.features)
        out = []
        for seed in range(150):
            obs, _ = env.reset(seed=seed, options={"start": {"uav_0": start}})
            total = 0.0
            while env.agents:
                obs, rew, _, _, _ = env.step({"uav_0": int(agent.predict(obs["uav_0"])[0][0])})
                total += rew["uav_0"]
            out.append(total)
        returns[name] = np.array(out)
    diff = returns["optimum"] - returns["scripted"]
    assert diff.mean() > -3 * diff.std() / np.sqrt(len(diff))
    # the planner's value predicts the mean return
    se = returns["optimum"].std() / np.sqrt(150)
    assert returns["optimum"].mean() == pytest.approx(-value[starts[0]], abs=4 * se + 1e-9)


def test_failures_objective_fails_no_more_than_the_reward_one(tmp_path):
    scenario = multiuav.get_scenario("tiny")
    costs, _ = get_step_costs(scenario, cache_dir=tmp_path)
    reward = solve(scenario, "smart", cache_dir=tmp_path)
    failures = solve(scenario, "smart", "failures", cache_dir=tmp_path)
    sim = Simulator(scenario, 1, "smart", cache_dir=tmp_path)

    def expected_failures(optimum, p):
        """Expected failure steps along the (deterministic) plan, and its moves + switches."""
        b, total, t = 0, 0.0, 0
        timed = optimum.action.ndim == 3
        while p != optimum.dest_point:
            a = int(optimum.action[sim.max_moves - t - 1, b, p] if timed else optimum.action[b, p])
            b ^= a >= 6
            p = int(sim.lattice.next_point[p, a % 6])
            total += costs.p_fail[b, p]
            t += 1 + (a >= 6)
            assert t <= 2 * sim.max_moves
        return total, t

    assert failures.action.ndim == 3  # its cheap detours exceed K on tiny: time-indexed
    assert 0 < failures.info["max_planned_moves"] <= sim.max_moves
    for seed in range(10):
        p = int(sim.reset(seed).point[0])
        reward_failures, reward_actions = expected_failures(reward, p)
        assert expected_failures(failures, p)[0] <= reward_failures + 1e-3 * reward_actions
    env = multiuav.parallel_env(scenario, band_policy="smart", cache_dir=tmp_path,
                                obs_features=OPTIMUM_FEATURES["smart"])
    policy = OptimumPolicy(failures)
    for seed in range(5):  # the time-indexed policy arrives within K
        obs, _ = env.reset(seed=seed)
        while env.agents:
            obs, _, _, _, infos = env.step({"uav_0": int(policy.predict(obs["uav_0"])[0][0])})
        assert infos["uav_0"]["arrived"]


def test_the_cache_is_reused_keyed_and_recovers_from_corruption(tmp_path):
    scenario = _micro()
    first = solve(scenario, "blind", cache_dir=tmp_path)
    assert not first.info["plan_cached"]
    clear_memory_cache()
    again = solve(scenario, "blind", cache_dir=tmp_path)
    assert again.info["plan_cached"]
    np.testing.assert_array_equal(again.action, first.action)
    files = sorted(tmp_path.glob("optimum-*"))
    assert len(files) == 2  # the costs and the solution
    other = solve(_micro(threshold="T3"), "blind", cache_dir=tmp_path)
    assert not other.info["plan_cached"] and len(list(tmp_path.glob("optimum-*"))) == 4
    clear_memory_cache()
    for f in files:
        f.write_bytes(b"not a zip file")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fresh = solve(scenario, "blind", cache_dir=tmp_path)
    assert any(issubclass(w.category, OptimumCacheWarning) for w in caught)
    np.testing.assert_array_equal(fresh.action, first.action)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="policy"):
        solve(_micro(), "sub6", use_disk=False)
    with pytest.raises(ValueError, match="objective"):
        solve(_micro(), "smart", "speed", use_disk=False)
    with pytest.raises(ValueError, match="fixed destination"):
        solve(multiuav.get_scenario("paper-multi"), "smart", use_disk=False)
    with pytest.raises(ValueError, match="needs the observation features"):
        OptimumPolicy(solve(_micro(), "blind", use_disk=False), ("position", "band"))


def test_command_prints_one_json_object(capsys, tmp_path):
    assert optimum_main(["--scenario", "tiny", "--policy", "blind", "--episodes", "4", "--json",
                         "--no-progress", "--cache-dir", str(tmp_path), "--n-boot", "50"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("failure_pct", "switches", "arrival", "mission_steps", "return",
                "expected_return", "planned_value", "failure_pct_ci", "episodes", "solve",
                "threshold"):
        assert key in out
    assert out["episodes"] == 4 and out["arrival"] == 1.0
    assert set(out["solve"]) >= {"plan_seconds", "costs_seconds", "iterations", "seconds"}
    assert optimum_main(["--scenario", "tiny", "--episodes", "2", "--no-progress",
                         "--cache-dir", str(tmp_path), "--n-boot", "20"]) == 0
    assert "smart optimum on tiny" in capsys.readouterr().out
