"""The exact joint optimum of two UAVs: brute force, the one-UAV optima, the env's costs."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

import multiuav
from multiuav.optimum.joint_exact import (
    alone_paths,
    best_response_2uav,
    brute_force_2uav,
    joint_optimum_2uav,
    joint_scenario,
    path_costs,
)
from multiuav.optimum.solve import solve
from multiuav.sim.problem import Lattice

COUPLINGS = ("network_band", "full_buffer")
OBJECTIVES = ("failures", "reward")
CASES = [(c, o) for c in COUPLINGS for o in OBJECTIVES]


@cache
def _optimum(coupling: str, objective: str, max_moves: int | None = None):
    extra = None if max_moves is None else {"episode": {"max_moves": max_moves}}
    return joint_optimum_2uav(joint_scenario(coupling, extra), objective)


@cache
def _solved(coupling: str, objective: str):
    """The one-UAV exact optimum of :func:`multiuav.optimum.solve.solve` on the lattice."""
    return solve(joint_scenario(coupling), "smart", objective, use_disk=False)


def _fly_solution(sol, lattice: Lattice, start: int, band: int, k_max: int):
    """Points and bands (K+1,) of the one-UAV optimum flown from ``start`` (its own action
    table, stationary (2, P) or time-indexed (K, 2, P) with action[k − 1] at k moves left)."""
    points, bands = [start], [band]
    p, b = start, band
    for step in range(k_max):
        if p != sol.dest_point:
            a = int(sol.action[k_max - step - 1, b, p] if sol.action.ndim == 3
                    else sol.action[b, p])
            b ^= int(a >= 6)
            p = int(lattice.next_point[p, a % 6])
        points.append(p)
        bands.append(b)
    return np.array(points), np.array(bands)


def _lattice_point(lattice: Lattice, dest: int, dx: int, dy: int) -> int:
    x, y, h = lattice.coords[dest]
    return int(lattice.flat(np.array([x + dx, y + dy, h])))


def test_lattice_and_start_pairs():
    opt = _optimum("network_band", "failures")
    t = opt.tables
    assert t.scenario.area.shape == (9, 9, 1)
    assert len(t.starts) == 37 and opt.pairs.shape == (666, 2)
    assert (opt.pairs[:, 0] < opt.pairs[:, 1]).all()
    assert t.max_moves == 20 and not t.scenario.channel.fading
    # every start pair arrives: no truncation penalty in the optimal values
    for coupling, objective in CASES:
        assert _optimum(coupling, objective).value.max() < 100.0


@pytest.mark.parametrize(("coupling", "objective"), CASES)
def test_dp_equals_brute_force(coupling, objective):
    """K = 3: the DP value equals the least cost over all 144^3 joint action sequences, from
    starts that arrive, that cannot arrive (penalty), that share a point, or at the
    destination, on both initial bands."""
    opt = _optimum(coupling, objective, 3)
    t = opt.tables
    lat = Lattice.of(t.scenario)
    near = [_lattice_point(lat, t.dest, dx, dy) for dx, dy in
            ((-1, -1), (-2, 0), (1, -2), (-4, 0), (0, 1))]
    cases = [((near[0], near[1]), (0, 0)), ((near[2], near[0]), (1, 0)),
             ((near[3], near[4]), (0, 1)), ((t.dest, near[1]), (0, 1)),
             ((near[1], near[1]), (0, 0))]
    for starts, bands in cases:
        want = brute_force_2uav(t.scenario, starts, 3, objective, bands=bands)
        got = opt.value_at(starts, bands)
        assert got == pytest.approx(want, rel=0, abs=1e-9), (starts, bands)
        path = opt.path(starts, bands)
        assert path.cost == pytest.approx(want, rel=0, abs=1e-9)


@pytest.mark.parametrize(("coupling", "objective"), CASES)
def test_one_uav_at_destination_is_the_one_uav_optimum(coupling, objective):
    """With UAV 0 already arrived, UAV 1 flies alone: the DP's value is solve()'s K-capped
    one-UAV value, from every start, on both bands, both ways round."""
    opt, sol = _optimum(coupling, objective), _solved(coupling, objective)
    t = opt.tables
    for s in t.starts:
        for b in (0, 1):
            want = sol.value[b, s]
            assert opt.value_at((t.dest, s), (0, b)) == pytest.approx(want, rel=0, abs=1e-9)
            assert opt.value_at((s, t.dest), (b, 0)) == pytest.approx(want, rel=0, abs=1e-9)
    # the alone paths of the DP cost what solve() says, flown alone
    pts, bds = alone_paths(opt, t.starts)
    lone = path_costs(t, np.stack([pts, np.full_like(pts, t.dest)], axis=1),
                      np.stack([bds, np.zeros_like(bds)], axis=1))[0]
    np.testing.assert_allclose(lone, sol.value[t.initial_band, t.starts], rtol=0, atol=1e-9)


def _alone_pairs(coupling, objective):
    """The pairs' one-UAV optimal paths (solve()'s action tables) flown together:
    points, bands (n, 2, K+1), and the sum of the two one-UAV optimal values (n,)."""
    opt, sol = _optimum(coupling, objective), _solved(coupling, objective)
    t = opt.tables
    lat = Lattice.of(t.scenario)
    flown = {int(s): _fly_solution(sol, lat, int(s), t.initial_band, t.max_moves)
             for s in t.starts}
    points = np.array([[flown[a][0], flown[b][0]] for a, b in opt.pairs])
    bands = np.array([[flown[a][1], flown[b][1]] for a, b in opt.pairs])
    alone = sol.value[t.initial_band, opt.pairs].sum(axis=1)
    return opt, points, bands, alone


@pytest.mark.parametrize(("coupling", "objective"), CASES)
def test_joint_at_most_alone_paths_flown_together(coupling, objective):
    opt, points, bands, _ = _alone_pairs(coupling, objective)
    together = path_costs(opt.tables, points, bands)[0]
    assert (opt.value <= together + 1e-12).all()
    assert (opt.value < together - 1e-9).any()  # coordination pays somewhere


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_full_buffer_time_sharing_only_hurts(objective):
    """full_buffer: joint ≥ sum of the alone optima; equal where the alone paths never share
    a serving cell in a step both fly (no coupling left)."""
    opt, points, bands, alone = _alone_pairs("full_buffer", objective)
    t = opt.tables
    assert (opt.value >= alone - 1e-9).all()
    cfg = t.config(points, bands)
    flying = ~np.logical_or.accumulate(points == t.dest, axis=-1)[..., :-1]
    cells = t.serving_cell[cfg[..., 1:]]
    shared = (flying[:, 0] & flying[:, 1] & (cells[:, 0] == cells[:, 1])).any(axis=1)
    assert (~shared).sum() > 10
    np.testing.assert_allclose(opt.value[~shared], alone[~shared], rtol=0, atol=1e-9)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_network_band_can_beat_flying_alone(objective):
    """network_band: an idle cell follows the network's band mix, a busy one its UAV's band,
    so two UAVs on different bands interfere less than one alone: the joint optimum is often
    below the sum of the alone optima (counted; at least one pair)."""
    opt, _, _, alone = _alone_pairs("network_band", objective)
    below = int((opt.value < alone - 1e-9).sum())
    print(f"network_band {objective}: joint < sum alone at {below} / {len(alone)} pairs")
    assert below > 0


def _fly_env(scenario, points, bands):
    """Fly a joint path in the PettingZoo env; (2, K) per-step costs of both objectives from
    its rewards and infos (0 once an agent has left), and the per-step failures."""
    env = multiuav.parallel_env(scenario, n_uavs=2, band_policy="smart")
    lat = Lattice.of(scenario)
    metres = lat.to_metres(lat.coords)
    env.reset(seed=0, options={
        "start": {f"uav_{u}": tuple(metres[points[u, 0]].tolist()) for u in range(2)},
        "band": {f"uav_{u}": ("sub6", "mmwave")[bands[u, 0]] for u in range(2)}})
    k_max = points.shape[1] - 1
    cost = {o: np.zeros((2, k_max)) for o in OBJECTIVES}
    fail = np.zeros((2, k_max), dtype=bool)
    for s in range(k_max):
        if not env.agents:
            break
        actions = {}
        for a in env.agents:
            u = int(a[4:])
            p0, p1 = points[u, s], points[u, s + 1]
            move = next(m for m in range(6) if lat.next_point[p0, m] == p1)
            actions[a] = move + 6 * int(bands[u, s + 1] != bands[u, s])
        _, rewards, _, _, infos = env.step(actions)
        for a in actions:
            u = int(a[4:])
            info = infos[a]
            cost["reward"][u, s] = -rewards[a]
            cost["failures"][u, s] = info["failure"] + 1e-3 + 1e-3 * info["switched"]
            fail[u, s] = info["failure"]
    return cost, fail


@pytest.mark.parametrize("coupling", COUPLINGS)
def test_step_costs_equal_the_env(coupling):
    """The DP's optimal joint paths flown in the env: every step's cost (both objectives) as
    the env's reward and failure flag give it."""
    opts = {o: _optimum(coupling, o) for o in OBJECTIVES}
    scenario = opts["failures"].tables.scenario
    for objective in OBJECTIVES:
        opt = opts[objective]
        for i in (0, 123, 400, 665):
            path = opt.path(i)
            env_cost, env_fail = _fly_env(scenario, path.points, path.bands)
            for other in OBJECTIVES:
                steps = path_costs(opts[other].tables, path.points, path.bands)[1]
                np.testing.assert_allclose(steps, env_cost[other], rtol=0, atol=1e-12)
            assert path.cost == pytest.approx(opt.value[i], rel=0, abs=1e-9)
            fails = path_costs(opts["failures"].tables, path.points, path.bands)[1] >= 1
            np.testing.assert_array_equal(fails, env_fail)


def test_best_response_team_cost():
    """Plain best response on the team cost from the alone paths: it converges, never
    raises the team cost and never beats the joint optimum."""
    opt, points, bands, _ = _alone_pairs("full_buffer", "failures")
    start = path_costs(opt.tables, points, bands)[0]
    p, b, info = best_response_2uav(opt.tables, points, bands, "team")
    end = path_costs(opt.tables, p, b)[0]
    assert info["converged"].all()
    assert (end <= start + 1e-12).all() and (end >= opt.value - 1e-9).all()
    assert (end < start - 1e-9).any()
    np.testing.assert_array_equal(p[:, :, 0], opt.pairs)


def test_module_example():
    import doctest

    import multiuav.optimum.joint_exact as module

    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize(("coupling", "objective"), CASES)
def test_best_response_step_is_a_best_response(coupling, objective):
    """One UAV's best response never does worse than its current path (own or team cost), and
    the joint optimum is a fixed point of team best response."""
    from multiuav.optimum.joint_exact import best_response_step

    opt, points, bands, _ = _alone_pairs(coupling, objective)
    t = opt.tables
    paths = [opt.path(i) for i in range(0, len(opt.pairs), 7)]
    joint_p = np.array([p.points for p in paths])
    joint_b = np.array([p.bands for p in paths])
    for p, b, fixed in ((points, bands, False), (joint_p, joint_b, True)):
        for u in (0, 1):
            for cost in ("own", "team"):
                new_p, new_b = best_response_step(t, p, b, u, cost)
                cand_p, cand_b = p.copy(), b.copy()
                cand_p[:, u], cand_b[:, u] = new_p, new_b
                old_c, new_c = path_costs(t, p, b), path_costs(t, cand_p, cand_b)
                if cost == "team":
                    old, new = old_c[0], new_c[0]
                else:
                    old = old_c[1][:, u].sum(axis=1) + t.penalty * ~old_c[2][:, u]
                    new = new_c[1][:, u].sum(axis=1) + t.penalty * ~new_c[2][:, u]
                assert (new <= old + 1e-12).all()
                if fixed and cost == "team":
                    np.testing.assert_allclose(new, old, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("coupling", "objective"), CASES)
def test_evaluate_joint_equals_the_dp_step_costs(coupling, objective):
    """multiuav.optimum.joint_model.evaluate_joint costs every step of the DP's optimal paths
    as the DP does (to one rounding: the terms are added in another order)."""
    from multiuav.optimum.joint_model import JointModel, evaluate_joint

    opt = _optimum(coupling, objective)
    t = opt.tables
    model = JointModel(t.scenario, objective, use_disk=False)
    for i in range(0, len(opt.pairs), 37):
        path = opt.path(i)
        out = evaluate_joint(model, (path.points, path.bands, np.full(2, t.dest)),
                             per_step=True)
        np.testing.assert_allclose(out["step_cost"], path.step_costs, rtol=0, atol=1e-15)
        assert out["cost"].sum() == pytest.approx(path.cost, rel=0, abs=1e-12)
        np.testing.assert_array_equal(out["step_p_fail"] > 0,
                                      path_costs(_optimum(coupling, "failures").tables,
                                                 path.points, path.bands)[1] >= 1)


def test_gap_report_runs_on_a_few_pairs(capsys):
    """eval.joint_gap with coordinated_plan / selfish_plan on a handful of pairs: their plans
    cost what the DP says, never below the optimum; selfish = the alone paths together."""
    from eval.joint_gap import have_planners, joint_gap, main

    assert have_planners()
    for coupling in COUPLINGS:
        report = joint_gap(coupling, "failures", every=111)
        assert report["pairs"] == 6
        methods, agreement = report["methods"], report["agreement"]
        for name in ("coordinated", "selfish", "best_response_team", "alone_together"):
            assert methods[name]["min_gap"] >= -1e-9
            assert 0.0 <= methods[name]["share_optimal"] <= 1.0
        assert methods["selfish"]["mean_abs_gap"] == pytest.approx(
            methods["alone_together"]["mean_abs_gap"], abs=1e-9)
        for name in ("optimal", "coordinated", "selfish"):
            assert agreement[name]["disagreeing_pairs"] == 0
        assert report["env_check"] == []
    assert main(["--coupling", "full_buffer", "--objective", "reward", "--pairs", "3",
                 "--no-planners"]) == 0
    assert "best_response_team" in capsys.readouterr().out
