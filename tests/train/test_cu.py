"""The CU learner (train/cu/): the cell-load feature it sees, the CU's share-resolved radio
map, its targets (for one UAV the one-UAV learner's), and whole runs."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import multiuav
from train.cu import CU_FEATURES, CUConfig, train_cu
from train.cu.maps import OracleShareMap, SharedRadioMap
from train.cu.model import CUModel
from train.dyna import DynaConfig
from train.dyna.model import LearnedModel
from train.dyna.radio_map import RadioMapEstimate

# ---------------------------------------------------------------- the load feature

def test_load_feature_counts_the_other_flying_uavs_per_band_and_cell():
    env = multiuav.parallel_env("tiny", n_uavs=3, obs_features=list(CU_FEATURES))
    obs, _ = env.reset(seed=4)
    s = env.state
    cells = env.sim.links.serving_cell[s.band, s.point]
    c = env.scenario.network.n_cells
    table = env.sim.links.serving_cell
    for u, agent in enumerate(env.possible_agents):
        load = obs[agent][4:] * 2  # N - 1 = 2 others
        expect = np.zeros((2, c))
        for v in range(3):
            if v != u:
                expect[s.band[v], cells[v]] += 1
        np.testing.assert_allclose(load[:2 * c].reshape(2, c), expect, atol=1e-6)
        here = [expect[:, table[b, s.point[u]]].sum() for b in (0, 1)]
        np.testing.assert_allclose(load[2 * c:], here, atol=1e-6)
    counts = env.obs_codec.load_counts(s.point, s.band, s.flying)
    stored = env.obs_codec.encode(s.pos, s.dest, s.band, None, 0, s.flying, load=counts)
    np.testing.assert_array_equal(stored, np.stack([obs[a] for a in env.possible_agents]))


def test_load_feature_is_zero_for_one_uav_and_leaves_out_arrived_uavs():
    env = multiuav.parallel_env("tiny", n_uavs=1, obs_features=list(CU_FEATURES))
    obs, _ = env.reset(seed=0)
    assert not obs["uav_0"][4:].any()
    codec = multiuav.parallel_env("tiny", n_uavs=2, obs_features=list(CU_FEATURES)).obs_codec
    point, band = np.array([5, 9]), np.array([0, 1])
    counts = codec.load_counts(point, band, np.array([True, False]))
    assert not counts[0].any() and counts[1].sum() == 1  # the arrived UAV is nobody's load


def test_load_feature_needs_the_serving_table():
    from multiuav.envs.codec import ObservationCodec

    codec = ObservationCodec(multiuav.get_scenario("tiny"), ("position", "load"), 0)
    with pytest.raises(ValueError, match="serving-cell table"):
        codec.encode(np.zeros((2, 3), dtype=int), np.zeros((2, 3), dtype=int), np.zeros(2, int),
                     None, 0, np.ones(2, bool))


# ---------------------------------------------------------------- the CU's map

def test_shared_map_takes_the_time_share_out():
    maps = SharedRadioMap((2, 2, 1), cost_cap=10.0, levels=3)
    th = np.array([1.0, 4.0])
    # a UAV sharing with one other (n = 2) measures 1.4: its full-time rate is 2.8
    maps.update(np.array([0]), np.array([1]), np.array([1.4]), np.array([2]), th)
    got = maps.fail_sum[:, 0, 1]
    np.testing.assert_array_equal(got, [0.0, 0.0, 1.0])  # 2.8 >= 1, 2.8 >= 2, 2.8 < 3
    np.testing.assert_allclose(maps.cost_sum[:, 0, 1], [1 / 2.8, 2 / 2.8, 3 / 2.8])
    # the experienced map keeps what was measured: 1.4 >= 1 on sub-6, cost 1 / 1.4
    assert maps.experienced.fail_sum[0, 1] == 0.0
    assert maps.experienced.cost_sum[0, 1] == pytest.approx(1 / 1.4)
    assert maps.level(1).cost(prior_weight=0.0)[0, 1] == pytest.approx(1 / 2.8)
    with pytest.raises(ValueError, match="share level"):
        maps.level(4)
    with pytest.raises(ValueError, match="levels"):
        SharedRadioMap((2, 2, 1), 10.0, 0)


def test_shared_map_levels_are_the_full_buffer_costs_at_every_share(tmp_path):
    # full_buffer, no fading: the rate of n sharers is the one-UAV rate / n exactly
    sc = multiuav.get_scenario("tiny", {"channel": {"fading": False},
                                        "network": {"coupling": "full_buffer"}})
    from multiuav.optimum import JointModel

    jm = JointModel(sc, cache_dir=tmp_path)
    p = np.arange(0, jm.lattice.n_points, 7)
    band = p % 2
    maps = SharedRadioMap(sc.area.shape, sc.reward.rate_cost_cap, 3)
    _, cr1 = jm.step_terms(band, p, np.full(p.size, 1))
    rate1 = jm.links.threshold_bps[band] / np.where(cr1 < jm.cap, cr1, np.nan)
    ok = np.isfinite(rate1)
    maps.update(band[ok], p[ok], rate1[ok] / 2, np.full(ok.sum(), 2), jm.links.threshold_bps)
    for m in (1, 2, 3):
        pf, cr = jm.step_terms(band[ok], p[ok], np.full(ok.sum(), m))
        np.testing.assert_allclose(maps.level_costs(0.0, 0.0, 5)[m - 1][band[ok], p[ok]], cr,
                                   rtol=1e-9)
        np.testing.assert_array_equal(
            maps.level_costs(0.0, 0.0, 5, failures=True)[m - 1][band[ok], p[ok]], pf)


def _oracle_by_hand(x, share, band, threshold, cap):
    """The oracle's (rate cost, switch, both fail) of each sample: full-time ratios ``x``
    (S, 2), ``share`` (2,) UAVs per band's cell, arriving on ``band``."""
    from multiuav.sim.band_rules.optimal import oracle_band

    rates = x * threshold / share
    arrived = np.full(len(x), band)
    chosen = oracle_band(rates, arrived, threshold, np.ones(len(x), dtype=bool))
    rows = np.arange(len(x))
    cost = np.minimum(threshold[chosen] / rates[rows, chosen], cap)
    return cost, chosen != band, (rates < threshold).all(axis=1)


def test_oracle_map_gives_the_oracle_at_every_pair_of_shares():
    from multiuav.sim.band_rules import band_rule

    rng = np.random.default_rng(0)
    th, cap, points, draws = np.array([2e6, 8e6]), 5.0, 3, 40_000
    maps = OracleShareMap((points, 1, 1), cap, levels=6)
    point = np.repeat(np.arange(points), draws)
    scale = np.array([[1.0, 0.5], [3.0, 2.0], [0.3, 6.0]])  # mean full-time R / R_TH
    x = rng.exponential(scale[point]) * rng.lognormal(0.0, 0.5, size=(point.size, 2))
    # measured by UAVs sharing with 1 (sub-6) and 2 (mmWave) others: the map takes it out
    share = np.tile([1 / 2, 1 / 3], (point.size, 1))
    maps.update(point, x * th * share, share, th, band_rule("optimal"))
    with pytest.raises(RuntimeError, match="prepare"):
        maps.oracle(np.zeros(1, int), np.zeros(1, int), [1], [1])
    maps.prepare(prior_weight=0.0, optimism=0.0, block=5)
    for n_b, n_o in ((1, 1), (2, 1), (1, 4), (3, 6), (6, 6)):
        for band in (0, 1):
            got = maps.oracle(np.full(points, band), np.arange(points), np.full(points, n_b),
                              np.full(points, n_o))
            share_pair = np.array([n_b, n_o] if band == 0 else [n_o, n_b], dtype=float)
            want = _oracle_by_hand(x, share_pair, band, th, cap)
            for name, g, w in zip(("rate cost", "switch", "fail"), got, want, strict=True):
                mean = np.bincount(point, weights=w.astype(float)) / draws
                # keep / fail parts exact, the both-fail term on the cost grid; the two
                # bands' samples at a point are independent here, as the map takes them
                tol = 0.01 + 3 * np.sqrt(mean * (1 - np.minimum(mean, 1)) / draws)
                assert np.all(np.abs(g - mean) <= tol), (name, n_b, n_o, band, g, mean)
    # shares above the fleet are the fleet's
    np.testing.assert_array_equal(
        maps.oracle([0], [1], [9], [1])[0], maps.oracle([0], [1], [6], [1])[0])
    # an unseen point takes the block prior; with full optimism it looks free
    empty = OracleShareMap((2, 1, 1), cap, levels=2)
    empty.update(np.zeros(10, dtype=np.intp), np.full((10, 2), 1e9), np.ones((10, 2)), th,
                 band_rule("optimal"))
    empty.prepare(prior_weight=1.0, optimism=1.0, block=5)
    cost, _, fail = empty.oracle([0], [1], [1], [1])
    assert cost[0] == pytest.approx(0.0) and fail[0] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="levels"):
        OracleShareMap((2, 1, 1), cap, levels=0)


def test_oracle_map_is_the_exact_oracle_under_full_buffer(tmp_path):
    # full_buffer, no fading: x is the one-UAV ratio exactly, so the map's oracle at any shares
    # is the exact one (multiuav.optimum's), up to the both-fail cost grid
    from multiuav.optimum import JointModel
    from multiuav.optimum.joint_oracle import oracle_terms
    from multiuav.sim.band_rules import band_rule

    sc = multiuav.get_scenario("tiny", {"channel": {"fading": False},
                                        "network": {"coupling": "full_buffer"}})
    jm = JointModel(sc, cache_dir=tmp_path)
    p = np.arange(0, jm.lattice.n_points, 5)
    th = np.asarray(jm.links.threshold_bps)
    cost = np.stack([jm.step_terms(np.full(p.size, b), p, np.ones(p.size, dtype=int))[1]
                     for b in (0, 1)], axis=1)
    ok = (cost < jm.cap).all(axis=1)  # the rate is readable from its cost below the cap
    p, rates = p[ok], th / cost[ok]
    maps = OracleShareMap(sc.area.shape, sc.reward.rate_cost_cap, 4)
    maps.update(p, rates, np.ones_like(rates), th, band_rule("optimal"))
    maps.prepare(0.0, 0.0, 5)
    for n0, n1 in ((1, 1), (2, 1), (1, 3), (4, 2)):
        fail, keep, rate = oracle_terms(jm, p, np.full(p.size, n0), np.full(p.size, n1))
        for b in (0, 1):
            n_b, n_o = (n0, n1) if b == 0 else (n1, n0)
            got_rate, got_switch, got_fail = maps.oracle(np.full(p.size, b), p,
                                                         np.full(p.size, n_b),
                                                         np.full(p.size, n_o))
            np.testing.assert_allclose(got_fail, fail[0] * fail[1], atol=1e-9)  # both fail
            single = fail[0] * fail[1] == 0  # not both failing: exact
            np.testing.assert_allclose(got_rate[single], rate[b][single], rtol=1e-5)
            np.testing.assert_allclose(got_switch[single], 1 - keep[b][single], atol=1e-9)
            # both failing: min(c_b, c_o) from the histograms interpolated within a bin,
            # which spreads a rate without fading over its bin (2^(1/4) wide): here within
            # 10 %; with fading the distributions are smooth (the test above)
            both = ~single
            err = np.abs(got_rate[both] / rate[b][both] - 1)
            assert both.any() and err.max() < 0.1, err.max()


def test_oracle_targets_of_one_uav_are_the_one_uav_learners():
    """For one UAV (shares 1) the CU's optimal targets are the one-UAV learner's, up to the
    both-fail grid and the independence of the two bands' draws that the map assumes."""
    sc = multiuav.get_scenario("tiny")
    sim = multiuav.sim.core.Simulator(sc, 1, "optimal")
    problem = sim.problem
    config = CUConfig.from_file("cu/tiny_optimal_n3")
    assert config.continuation == "experienced"
    rng = np.random.default_rng(1)
    th = np.asarray(sim.threshold_bps)
    q = rng.integers(problem.lattice.n_points, size=30)
    # measured at the asked points and every point a move takes them to (elsewhere the two
    # maps' priors differ: a block mean of costs, a block mean of rate distributions)
    p = np.repeat(np.unique(problem.lattice.next_point[q]), 3000)
    rates = rng.exponential(1.0, size=(p.size, 2)) * th * rng.uniform(0.3, 3, size=(p.size, 2))
    maps = OracleShareMap(sc.area.shape, sc.reward.rate_cost_cap, 1)
    maps.update(p, rates, np.ones_like(rates), th, problem.rule)
    cu = CUModel(problem, config, sc.reward, sim.links.serving_cell)
    with pytest.raises(TypeError, match="OracleShareMap"):
        cu.replan(SharedRadioMap(sc.area.shape, sc.reward.rate_cost_cap, 1))
    cu.replan(maps)
    dyna = LearnedModel(problem, DynaConfig.from_file("dyna/tiny_smart").replace(
        prior_weight=config.prior_weight, optimism=config.optimism,
        prior_block=config.prior_block), sc.reward)
    radio = RadioMapEstimate(sc.area.shape, sc.reward.rate_cost_cap)
    for band, pt, cost, stat in problem.rule.measurements(rates, p, None, th,
                                                           sc.reward.rate_cost_cap):
        radio.update(band, pt, cost, stat)
    dyna.replan(radio)
    band = rng.integers(2, size=q.size)
    load = np.zeros((q.size, 2, sc.network.n_cells), dtype=np.int64)
    got, want = cu.targets(q, band, load), dyna.targets(q, band)
    assert got.shape == want.shape == (q.size, 6)
    # the same plan on the same experienced map; the first step's terms within sampling
    np.testing.assert_allclose(got, want, atol=0.05)
    assert np.abs(got - want).max() > 0  # the step terms are the map's own


# ---------------------------------------------------------------- targets

def test_targets_of_one_uav_are_the_one_uav_learners():
    sc = multiuav.get_scenario("tiny")
    sim = multiuav.sim.core.Simulator(sc, 1, "smart")
    problem = sim.problem
    config = CUConfig.from_file("cu/tiny_smart_n3")
    rng = np.random.default_rng(0)
    maps = SharedRadioMap(sc.area.shape, sc.reward.rate_cost_cap, 1)
    p = rng.integers(problem.lattice.n_points, size=4000)
    b = rng.integers(2, size=4000)
    rate = rng.exponential(2e6, size=4000)
    maps.update(b, p, rate, np.ones(4000, dtype=int), np.asarray(sim.threshold_bps))
    cu = CUModel(problem, config, sc.reward, sim.links.serving_cell)
    cu.replan(maps)
    dyna = LearnedModel(problem, DynaConfig.from_file("dyna/tiny_smart").replace(
        prior_weight=config.prior_weight, optimism=config.optimism,
        prior_block=config.prior_block), sc.reward)
    radio = RadioMapEstimate(sc.area.shape, sc.reward.rate_cost_cap)
    th = np.asarray(sim.threshold_bps)[b]
    radio.update(b, p, np.minimum(th / rate, sc.reward.rate_cost_cap), rate < th)
    dyna.replan(radio)
    q = rng.integers(problem.lattice.n_points, size=50)
    band = rng.integers(2, size=50)
    load = np.zeros((50, 2, sc.network.n_cells), dtype=np.int64)
    np.testing.assert_allclose(cu.targets(q, band, load),
                               dyna.targets(q, band), rtol=1e-12)


def test_targets_charge_a_crowded_cell_its_share_level():
    sc = multiuav.get_scenario("tiny")
    sim = multiuav.sim.core.Simulator(sc, 3, "smart")
    maps = SharedRadioMap(sc.area.shape, sc.reward.rate_cost_cap, 3)
    p = np.arange(sim.lattice.n_points)
    th = np.asarray(sim.threshold_bps)
    for band in (0, 1):  # full-time rate 2.5 R_TH everywhere: level 3 fails, cost 1.2
        maps.update(np.full(p.size, band), p, np.full(p.size, 2.5 * th[band]),
                    np.ones(p.size, dtype=int), th)
    cu = CUModel(sim.problem, CUConfig.from_file("cu/tiny_smart_n3").replace(prior_weight=0.0),
                 sc.reward, sim.links.serving_cell)
    cu.replan(maps)
    serving = np.asarray(sim.links.serving_cell)
    point, band = np.array([40]), np.array([0])
    free = cu.targets(point, band, np.zeros((1, 2, sc.network.n_cells), dtype=int))
    crowded = np.zeros((1, 2, sc.network.n_cells), dtype=int)
    nxt = sim.lattice.next_point[40, 0]  # action 0: +x, keep sub-6
    crowded[0, 1, serving[0, nxt]] = 2  # two others there, on mmWave: a share of 3
    got = cu.targets(point, band, crowded)
    w = sc.reward.rate
    assert got[0, 0] == pytest.approx(free[0, 0] - w * (1.2 - 0.4))
    assert cu.share_of(np.array([0]), np.array([nxt]), crowded)[0] == 3


def _varying_destinations(seed: int):
    """tiny with a destination per UAV, 2 UAVs: (scenario, simulator, the tiny CU config, an
    rng, an empty CU map, measure(n): n random measurements into it)."""
    sc = multiuav.get_scenario("tiny", {"episode": {"destination_m": None}})
    sim = multiuav.sim.core.Simulator(sc, 2, "smart")
    config = CUConfig.from_file("cu/tiny_smart_n3")
    rng = np.random.default_rng(seed)
    maps = SharedRadioMap(sc.area.shape, sc.reward.rate_cost_cap, 2)
    n_pts = sim.lattice.n_points

    def measure(n: int) -> None:
        p, b = rng.integers(n_pts, size=n), rng.integers(2, size=n)
        maps.update(b, p, rng.exponential(2e6, size=n), rng.integers(1, 3, size=n),
                    np.asarray(sim.threshold_bps))

    return sc, sim, config, rng, maps, measure


def test_targets_for_several_destinations_are_each_destinations_own():
    # a scenario that draws a destination per UAV: the CU plans for a set of them, and a
    # state's targets are those of a CU model planned for its destination alone
    sc, sim, config, rng, maps, measure = _varying_destinations(3)
    n_pts = sim.lattice.n_points
    measure(3000)
    dests = np.array([17, 2500, 4000])
    cu = CUModel(sim.problem, config, sc.reward, sim.links.serving_cell, dests)
    cu.replan(maps)
    q, band = rng.integers(n_pts, size=60), rng.integers(2, size=60)
    load = rng.integers(0, 2, size=(60, 2, sc.network.n_cells))
    which = rng.integers(3, size=60)
    got = cu.targets(q, band, load, which)
    for d in range(3):
        one = CUModel(multiuav.sim.problem.DecisionProblem(sc, "smart", int(dests[d])), config,
                      sc.reward, sim.links.serving_cell)
        one.replan(maps)
        rows = which == d
        np.testing.assert_allclose(got[rows], one.targets(q[rows], band[rows], load[rows]),
                                   rtol=1e-12)
        np.testing.assert_array_equal(cu.plan_actions(band[rows], q[rows], which[rows]),
                                      one.plan[band[rows], q[rows]])
    with pytest.raises(ValueError, match="destination's index"):
        cu.targets(q, band, load)
    with pytest.raises(ValueError, match="draws a destination per UAV"):
        CUModel(sim.problem, config, sc.reward, sim.links.serving_cell)
    with pytest.raises(ValueError, match="flat lattice points"):
        CUModel(sim.problem, config, sc.reward, sim.links.serving_cell, [n_pts])
    fixed = multiuav.sim.core.Simulator(multiuav.get_scenario("tiny"), 2, "smart")
    with pytest.raises(ValueError, match="fixed destination"):
        CUModel(fixed.problem, config, sc.reward, fixed.links.serving_cell, dests)


def test_plans_made_ahead_in_the_worker_are_the_plans_made_here():
    from train.cu.planning import PlanAhead

    sc, sim, config, rng, maps, measure = _varying_destinations(5)
    n_pts = sim.lattice.n_points
    measure(2000)
    here = CUModel(sim.problem, config, sc.reward, sim.links.serving_cell, [])
    ahead_cu = CUModel(sim.problem, config, sc.reward, sim.links.serving_cell, [])
    with PlanAhead() as ahead:
        ahead_cu.use_plan_ahead(ahead)
        for cu in (here, ahead_cu):
            cu.replan(maps)
        ahead_cu.plan_ahead([17, 2500, 17])  # a destination drawn twice is planned twice
        assert ahead.pending() == 3
        slots = [(here.add_destination(d), ahead_cu.add_destination(d)) for d in (17, 2500, 17)]
        assert ahead.pending() == 0  # all three came from the worker
        ahead_cu.plan_ahead([4000])
        measure(2000)
        for cu in (here, ahead_cu):
            cu.replan(maps, plans=False)  # a new map: the plan asked on the old one is void
        assert ahead.pending() == 0
        slots.append((here.add_destination(4000), ahead_cu.add_destination(4000)))
        q, band = rng.integers(n_pts, size=80), rng.integers(2, size=80)
        load = rng.integers(0, 2, size=(80, 2, sc.network.n_cells))
        for a, b in slots:
            np.testing.assert_array_equal(ahead_cu.targets(q, band, load, np.full(80, b)),
                                          here.targets(q, band, load, np.full(80, a)))
            np.testing.assert_array_equal(ahead_cu.plan_actions(band, q, np.full(80, b)),
                                          here.plan_actions(band, q, np.full(80, a)))
        with pytest.raises(ValueError, match="flat lattice points"):
            ahead_cu.plan_ahead([n_pts])
        ahead_cu.plan_ahead([90])
        ahead._proc.kill()  # a worker that dies: the plan is made here
        ahead._proc.wait()
        a, b = here.add_destination(90), ahead_cu.add_destination(90)
        np.testing.assert_array_equal(ahead_cu.targets(q, band, load, np.full(80, b)),
                                      here.targets(q, band, load, np.full(80, a)))
    fixed = multiuav.sim.core.Simulator(multiuav.get_scenario("tiny"), 2, "smart")
    with PlanAhead() as spare, pytest.raises(ValueError, match="nothing to plan ahead"):
        CUModel(fixed.problem, config, sc.reward, fixed.links.serving_cell).use_plan_ahead(spare)


# ---------------------------------------------------------------- configs and runs

def test_cu_config_checks_its_fields():
    config = CUConfig.from_file("cu/tiny_smart_n3")
    for change, match in ((dict(continuation="both"), "continuation"),
                          (dict(flight_eps=1.5), "flight_eps"),
                          (dict(n_flights=0), "n_flights"),
                          (dict(polish_updates=-1), "polish_updates"),
                          (dict(ddqn={"gamma": 0.9}), "gamma")):
        with pytest.raises(ValueError, match=match):
            config.replace(**change)
    with pytest.raises(ValueError, match="unknown cu config field"):
        CUConfig.from_dict({"measurements": 10, "bogus": 1})
    with pytest.raises(ValueError, match="no cu config"):
        CUConfig.from_file("cu/nope")


def test_train_cu_refuses_what_it_cannot_learn(tmp_path):
    config = CUConfig.from_file("cu/tiny_smart_n3")
    with pytest.raises(ValueError, match=r"band rules .'smart', 'optimal'.*got 'blind'"):
        train_cu(config.replace(ddqn={"band_policy": "blind"}), tmp_path, progress=False)
    with pytest.raises(ValueError, match="network sees"):
        train_cu(config.replace(ddqn={"obs_features": ["position", "band"]}), tmp_path,
                 progress=False)
    # destinations vary: the network must see its own
    with pytest.raises(ValueError, match="its destination"):
        train_cu(config.replace(ddqn={"scenario": "paper-multi"}, name="pm"), tmp_path,
                 progress=False)
    with pytest.raises(ValueError, match="network sees"):  # a fixed destination: no such feature
        train_cu(config.replace(ddqn={"obs_features": [*CU_FEATURES, "offset"]}, name="o"),
                 tmp_path, progress=False)
    with pytest.raises(ValueError, match="destinations must be an integer >= 1"):
        config.replace(destinations=0)
    with pytest.raises(ValueError, match="destination_every must be an integer >= 1"):
        config.replace(destination_every=0)


QUICK_CU = {"measurements": 3000, "n_flights": 32, "eval_every": 1500, "replan_every": 1000,
            "updates_per_step": 1, "polish_updates": 4}


def _rows(path):
    with open(path) as fh:
        return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")}
                for r in csv.DictReader(fh)]


def test_train_cu_runs_is_deterministic_and_logs_arrival(tmp_path):
    config = CUConfig.from_file("cu/tiny_smart_n3").replace(
        **QUICK_CU, ddqn={"n_eval_episodes": 3, "batch_size": 32})
    runs = [train_cu(config.replace(name=n), runs_dir=tmp_path, progress=False)
            for n in ("a", "b")]
    rows = [_rows(r / "eval.csv") for r in runs]
    assert rows[0] == rows[1] and len(rows[0]) == 3  # two evaluations + the polished one
    assert all(0.0 <= float(r["arrival_rate"]) <= 1.0 for r in rows[0])
    assert [float(r["polished"]) for r in rows[0]] == [0.0, 0.0, 1.0]
    agreement = [float(r["fit_agreement"]) for r in rows[0]]  # the network's fit, logged
    assert all(0.0 <= a <= 1.0 for a in agreement[1:])
    data = np.load(runs[0] / "radio_map_estimate.npz")
    assert data["count"].sum() >= QUICK_CU["measurements"]  # every UAV's measurements
    assert data["cost_sum"].shape[0] == 3  # a share level per UAV of the fleet
    from train.policy import TrainedPolicy

    policy = TrainedPolicy.load(runs[0])
    assert policy.config.n_uavs == 3
    with pytest.raises(ValueError, match="already holds a finished run"):
        train_cu(config.replace(name="a"), runs_dir=tmp_path, progress=False)


def test_train_cu_learns_the_oracle_rule_and_is_deterministic(tmp_path):
    from multiuav.optimum import JointModel
    from train.cu.diagnostic import load_rule, rule_plan

    config = CUConfig.from_file("cu/tiny_optimal_n3").replace(
        **QUICK_CU, ddqn={"n_eval_episodes": 3, "batch_size": 32})
    runs = [train_cu(config.replace(name=n), runs_dir=tmp_path, progress=False)
            for n in ("a", "b")]
    rows = [_rows(r / "eval.csv") for r in runs]
    assert rows[0] == rows[1] and len(rows[0]) == 3
    assert all(0.0 <= float(r["arrival_rate"]) <= 1.0 for r in rows[0])
    data = np.load(runs[0] / "radio_map_estimate.npz")
    # both bands' full-time ratios of every measured step
    assert data["count"].sum() >= 2 * QUICK_CU["measurements"]
    assert data["histogram"].shape[:2] == (2, 41 * 41 * 3)  # per band and point
    from train.policy import TrainedPolicy

    policy = TrainedPolicy.load(runs[0])
    assert policy.config.band_policy == "optimal" and policy.config.n_uavs == 3
    model = JointModel(multiuav.get_scenario("tiny"), use_disk=False)
    cu = load_rule(runs[0], model)  # the saved map loads back
    assert not cu.smart
    with pytest.raises(ValueError, match="smart only"):
        rule_plan(model, cu, np.zeros(3, dtype=np.intp))


def test_the_runs_rule_without_its_network_is_flown_exactly(tmp_path):
    from multiuav.optimum import JointModel
    from train.cu.diagnostic import load_rule, rule_plan

    config = CUConfig.from_file("cu/tiny_smart_n3").replace(
        **QUICK_CU, ddqn={"n_eval_episodes": 2, "batch_size": 32})
    run = train_cu(config.replace(name="r"), runs_dir=tmp_path, progress=False)
    sc = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
    model = JointModel(sc, use_disk=False)
    cu = load_rule(run, model)
    env = multiuav.parallel_env(sc, n_uavs=3, obs_features=list(CU_FEATURES))
    env.reset(seed=5)
    start = env.state.point.copy()
    plan = rule_plan(model, cu, start)
    # flown in the env without fading, the rule's actions give the exact numbers
    from tests.optimum.test_joint import _fly

    flown = _fly(plan, [1])
    np.testing.assert_array_equal(flown["failures"][:, 0], plan.expected["failures"])
    (run / "radio_map_estimate.npz").write_bytes(b"not a map")
    with pytest.raises(ValueError, match="not a CU map"):
        load_rule(run, model)


def test_every_shipped_cu_config_loads_and_builds_its_env():
    from train.cu import CU_CONFIG_DIR
    from train.envs import make_env_fn

    names = sorted(p.stem for p in CU_CONFIG_DIR.glob("*.json"))
    assert {f"{s}_{rule}_n{n}" for n in (1, 2, 4, 8, 16) for s in ("paper", "paper-multi")
            for rule in ("smart", "optimal")} <= set(names)
    for name in names:
        config = CUConfig.from_file(f"cu/{name}")
        tc = config.train_config()
        own = {"offset"} if tc.scenario == "paper-multi" else set()
        assert set(tc.obs_features) == set(CU_FEATURES) | own
        assert tc.band_policy in ("smart", "optimal")
        env = make_env_fn(tc)()
        assert env.n_uavs == tc.n_uavs
        if name.endswith("_full_buffer"):
            assert env.scenario.network.coupling == "full_buffer"


TINY_MULTI = {"scenario_overrides": {"episode": {"destination_m": None}},
              "obs_features": ["position", "band", "offset", "load"]}


def test_train_cu_with_a_destination_per_uav_flies_to_its_training_destinations(tmp_path):
    # 3 live destinations, a new one every 500 slot-steps: 3 + 6 in 3000 slot-steps; a tiny
    # episode lasts at most 60 moves, so the first retired ones are dropped after 120 steps
    config = CUConfig.from_file("cu/tiny_smart_n3").replace(
        **QUICK_CU, destinations=3, destination_every=500,
        ddqn={"n_eval_episodes": 3, "batch_size": 32, **TINY_MULTI})
    # planned ahead in a worker process or here: bitwise the same run
    runs = [train_cu(config.replace(name=n), runs_dir=tmp_path, progress=False,
                     plan_ahead=ahead) for n, ahead in (("a", True), ("b", False))]
    assert _rows(runs[0] / "eval.csv") == _rows(runs[1] / "eval.csv")  # same seed, same run
    assert (runs[0] / "model.zip").read_bytes() == (runs[1] / "model.zip").read_bytes()
    pool = np.load(runs[0] / "radio_map_estimate.npz")["training_destinations"]
    assert pool.shape == (3 + 3000 // 500,)
    # the map was measured by flights to those destinations: their starts lie around them
    data = np.load(runs[0] / "radio_map_estimate.npz")
    assert data["count"].sum() >= QUICK_CU["measurements"]
    from train.policy import TrainedPolicy

    policy = TrainedPolicy.load(runs[0])
    assert "offset" in policy.config.obs_features


def test_restart_episodes_takes_given_destinations():
    sc = multiuav.get_scenario("tiny", {"episode": {"destination_m": None}})
    sim = multiuav.sim.core.Simulator(sc, 2, "smart")
    state = sim.batch_state(3, fading_rng=np.random.default_rng(0))
    dest = np.array([[1, 2, 0], [30, 30, 1], [5, 6, 2], [7, 8, 0], [9, 9, 1], [39, 0, 2]])
    sim.restart_episodes(state, np.arange(3), np.random.default_rng(1), destinations=dest)
    np.testing.assert_array_equal(state.dest, dest)
    np.testing.assert_array_equal(state.dest_point, sim.lattice.flat(dest))
    manhattan = np.abs(state.pos - state.dest)[:, :2].sum(1) * sc.area.step_m
    assert (manhattan >= sc.episode.start_min_manhattan_m - 1e-9).all()
    with pytest.raises(ValueError, match="one per slot"):
        sim.restart_episodes(state, np.arange(3), np.random.default_rng(1),
                             destinations=dest[:2])
    with pytest.raises(ValueError, match="lattice indices inside"):
        sim.restart_episodes(state, np.arange(3), np.random.default_rng(1),
                             destinations=dest + 100)
    fixed = multiuav.sim.core.Simulator(multiuav.get_scenario("tiny"), 2, "smart")
    st = fixed.batch_state(3, fading_rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="fixed destination"):
        fixed.restart_episodes(st, np.arange(3), np.random.default_rng(1), destinations=dest)


def test_the_runs_rule_plans_for_each_episodes_destinations(tmp_path):
    from multiuav.optimum import JointModel
    from train.cu.diagnostic import load_rule, rule_plan

    config = CUConfig.from_file("cu/tiny_smart_n3").replace(
        **QUICK_CU, destinations=2, ddqn={"n_eval_episodes": 2, "batch_size": 32, **TINY_MULTI})
    run = train_cu(config.replace(name="m"), runs_dir=tmp_path, progress=False)
    sc = multiuav.get_scenario("tiny", {"channel": {"fading": False},
                                        "episode": {"destination_m": None}})
    model = JointModel(sc, use_disk=False)
    env = multiuav.parallel_env(sc, n_uavs=3, obs_features=TINY_MULTI["obs_features"])
    env.reset(seed=8)
    start, dest = env.state.point.copy(), env.state.dest_point.copy()
    cu = load_rule(run, model, dest)
    plan = rule_plan(model, cu, start, dest)
    np.testing.assert_array_equal(plan.paths.destinations, dest)
    assert (plan.expected["arrival"] >= 0).all()
    from tests.optimum.test_joint import _fly

    flown = _fly(plan, [1])
    np.testing.assert_array_equal(flown["failures"][:, 0], plan.expected["failures"])
    with pytest.raises(ValueError, match="one destination per start"):
        rule_plan(model, cu, start, np.roll(dest, 1) + 1)
    from train.cu.diagnostic import fly_rule

    env = multiuav.parallel_env(sc, n_uavs=3, threshold="T3")  # the rule flown: the same
    (failures, steps, arrived), = fly_rule(cu, env, [8])
    assert failures == plan.expected["failures"].sum()
    assert steps == plan.expected["steps"].sum() and arrived == plan.expected["arrival"].sum()
    with pytest.raises(ValueError, match="no plan for destinations"):
        fly_rule(load_rule(run, model, dest[:1]), env, [8])


def test_loop_period_finds_the_cycle_a_path_ends_in():
    from train.cu.diagnostic import loop_period

    assert loop_period([1, 2, 3, 4, 3, 4, 3, 4]) == 2
    assert loop_period([5, 6, 7, 5, 6, 7]) == 3
    assert loop_period([1, 1]) == 1
    assert loop_period([1, 2, 3, 4, 5]) == 0
    assert loop_period([9, 1, 2, 1, 2, 1, 2], max_period=1) == 0


def test_greedy_loops_reports_every_uav_the_network_leaves_short(tmp_path):
    from multiuav.evaluation import evaluate_greedy_batched
    from train.cu.diagnostic import greedy_loops
    from train.envs import env_kwargs
    from train.policy import TrainedPolicy

    config = CUConfig.from_file("cu/tiny_smart_n3").replace(
        **QUICK_CU, destinations=3, destination_every=500,
        ddqn={"n_eval_episodes": 3, "batch_size": 32, **TINY_MULTI})
    run = train_cu(config.replace(name="loops"), runs_dir=tmp_path, progress=False)
    seeds = range(2_000_000, 2_000_006)
    records = greedy_loops(run, seeds)
    policy = TrainedPolicy.load(run)
    result = evaluate_greedy_batched(policy, env_kwargs(policy.config), seeds)
    assert len(records) == round((1 - result.arrival_rate) * 3 * len(seeds))
    for r in records:
        assert r["episode_seed"] in seeds and r["agent"].startswith("uav_")
        assert r["steps_to_dest"] >= 1 and 1 <= r["points"] <= 20
        assert 0.0 <= r["best_share"] <= 1.0 and r["gap"] >= 0.0
        assert 0 <= r["period"] <= 8


def test_loop_summary_and_its_command_line(tmp_path, capsys):
    from train.cu.diagnostic import main, summarise_loops

    assert summarise_loops([]) == "every UAV arrived"
    records = [{"period": 2, "steps_to_dest": 1, "gap": 0.5, "best_share": 0.5},
               {"period": 2, "steps_to_dest": 40, "gap": 1.5, "best_share": 0.0},
               {"period": 0, "steps_to_dest": 2, "gap": 0.1, "best_share": 1.0}]
    text = summarise_loops(records)
    assert text.startswith("3 UAVs did not arrive; cycle periods (0: none) 0: 1, 2: 2")
    assert "within 3 steps of the destination: 2, gap of the network's action median 0.30" \
        in text and "farther than 3 steps: 1" in text
    assert main([str(tmp_path / "nope")]) == 2
    assert "error:" in capsys.readouterr().out
