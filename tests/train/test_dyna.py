"""The model-based learner (train/dyna/): flights through the simulator, the learned radio
map, the learned model's plan and targets read from the band rule, the state store, and whole
runs."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import multiuav
from multiuav.envs.parallel import RATE_INFO_KEYS
from multiuav.optimum import step_costs
from multiuav.sim.band_rules import oracle_band
from train.dyna import DynaConfig, plan_policy, train_dyna
from train.dyna.experience import StateStore
from train.dyna.flights import Flights
from train.dyna.model import LearnedModel
from train.dyna.radio_map import RadioMapEstimate


@pytest.fixture(scope="module")
def tiny():
    return multiuav.get_scenario("tiny")


# ---------------------------------------------------------------- flights and the map

def test_flight_rates_are_the_env_rates_without_fading():
    scenario = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
    env = multiuav.parallel_env(scenario, band_policy="smart")
    flights = Flights(scenario, n_flights=1, seed=0)
    env.reset(seed=5)
    flights.state.point[:] = env.state.point  # the env's start, on both
    flights.state.pos[:] = env.state.pos
    for action in (0, 2, 8, 3):  # moves, one with a band switch
        _, _, _, _, infos = env.step({"uav_0": action})
        out = flights.step(np.array([action]))
        rates = [infos["uav_0"][key] for key in RATE_INFO_KEYS]  # sub-6, mmWave
        np.testing.assert_allclose(out["rates"][0], rates, rtol=1e-12)
        assert out["next_point"][0] == env.state.point[0]
        assert out["next_band"][0] == env.state.band[0]


def test_flight_costs_average_to_the_exact_expected_costs(tiny):
    flights = Flights(tiny, n_flights=4000, seed=1)
    exact = step_costs(tiny)
    seen = {}
    for _ in range(40):  # random moves: many visits of every point near the starts
        out = flights.step(np.random.default_rng(len(seen)).integers(6, size=4000))
        for b, p, c, f in [(out["next_band"], out["next_point"], out["cost"],
                            out["failure"])]:
            for key in zip(b.tolist(), p.tolist(), c.tolist(), f.tolist(), strict=True):
                seen.setdefault(key[:2], []).append(key[2:])
    busy = sorted(seen, key=lambda k: -len(seen[k]))[:6]
    for b, p in busy:
        cost, failure = np.array(seen[(b, p)]).T
        se = cost.std() / np.sqrt(len(cost))
        assert abs(cost.mean() - exact.c_rate[b, p]) < 5 * se + 1e-3
        assert abs(failure.mean() - exact.p_fail[b, p]) < 5 * np.sqrt(
            exact.p_fail[b, p] * (1 - exact.p_fail[b, p]) / len(cost)) + 0.01


def test_flight_step_moves_switches_and_restarts(tiny):
    flights = Flights(tiny, n_flights=3, seed=2)
    nxt = flights.problem.lattice.next_point
    point, band = flights.point.copy(), flights.band.copy()
    out = flights.step(np.array([0, 6, 11]))
    np.testing.assert_array_equal(out["next_point"], nxt[point, [0, 0, 5]])
    np.testing.assert_array_equal(out["next_band"], band ^ np.array([0, 1, 1]))
    np.testing.assert_array_equal(out["cost"] > 0, True)
    # a flight next to the destination arrives and restarts from a drawn start
    dest = flights.problem.dest_point
    into = np.flatnonzero(nxt[:, 1] == dest)[0]
    flights.state.point[0] = into
    flights.state.pos[0] = flights.problem.lattice.coords[into]
    out = flights.step(np.array([1, 0, 0]))
    assert out["arrived"][0] and flights.t[0] == 0 and flights.point[0] != dest
    with pytest.raises(ValueError, match="shape"):
        flights.step(np.zeros(2, dtype=int))
    with pytest.raises(ValueError, match=r"\[0, 12\)"):
        flights.step(np.full(3, 12))


def test_flights_are_deterministic_and_draw_fresh_fading(tiny):
    a, b = Flights(tiny, n_flights=64, seed=7), Flights(tiny, n_flights=64, seed=7)
    actions = np.random.default_rng(0).integers(12, size=(20, 64))
    rates = []
    for row in actions:
        out_a, out_b = a.step(row), b.step(row)
        np.testing.assert_array_equal(out_a["rates"], out_b["rates"])
        np.testing.assert_array_equal(out_a["next_point"], out_b["next_point"])
        rates.append(out_a["rates"])
    assert a.state.fading is None  # nothing stored: each step's gains drawn when needed
    assert len({r.tobytes() for r in rates}) == len(rates)


def test_blind_flights_switch_after_a_failure_and_optimal_flights_follow_the_oracle(tiny):
    blind = Flights(tiny, n_flights=256, seed=3, band_policy="blind")
    assert blind.problem.actions.n == 6
    with pytest.raises(ValueError, match=r"\[0, 6\)"):
        blind.step(np.full(256, 6))
    seen_failure = False
    for _ in range(30):
        out = blind.step(np.random.default_rng(0).integers(6, size=256))
        # the switch before this move is the pending one; it flips the band flown
        np.testing.assert_array_equal(out["switched"], out["pending"])
        np.testing.assert_array_equal(out["next_band"], out["band"] ^ out["pending"])
        np.testing.assert_array_equal(out["next_pending"], out["failure"])
        seen_failure |= bool(out["failure"].any())
        live = ~(out["arrived"] | out["truncated"])
        np.testing.assert_array_equal(blind.pending[live], out["failure"][live])
    assert seen_failure
    oracle = Flights(tiny, n_flights=256, seed=4, band_policy="optimal")
    threshold = np.array(tiny.threshold_bps)
    for _ in range(30):
        out = oracle.step(np.random.default_rng(1).integers(6, size=256))
        chosen = oracle_band(out["rates"], out["band"], threshold, np.ones(256, dtype=bool))
        np.testing.assert_array_equal(out["next_band"], chosen)
        np.testing.assert_array_equal(out["switched"], chosen != out["band"])
        assert not out["next_pending"].any()


def test_radio_map_estimate_means_and_prior():
    est = RadioMapEstimate((4, 4, 1), cost_cap=5.0)
    est.update(np.array([0, 0, 1]), np.array([3, 3, 3]), np.array([1.0, 2.0, 4.0]),
               np.array([True, False, True]))
    cost = est.cost(prior_weight=0.0)
    assert cost[0, 3] == pytest.approx(1.5) and cost[1, 3] == pytest.approx(4.0)
    assert est.cost(prior_weight=0.0, failures=True)[0, 3] == pytest.approx(0.5)
    # an unvisited point in the same 2 x 2 block gets the block mean, shrunk by optimism
    block = est.cost(prior_weight=1.0, optimism=0.5, block=2)
    assert block[0, 2] == pytest.approx(0.5 * 1.5)
    # outside any measured block: the band's overall mean
    assert est.cost(prior_weight=1.0, block=2)[0, 15] == pytest.approx(1.5)
    with pytest.raises(ValueError, match="optimism"):
        est.cost(optimism=2.0)


def test_oracle_map_averages_to_the_exact_oracle_costs(tiny):
    config = DynaConfig(ddqn={"scenario": "tiny", "band_policy": "optimal"})
    flights = Flights(tiny, n_flights=4000, seed=6, band_policy="optimal")
    model = LearnedModel(flights.problem, config, tiny.reward)
    radio = RadioMapEstimate(tiny.area.shape, tiny.reward.rate_cost_cap)
    exact = step_costs(tiny)
    for _ in range(40):
        out = flights.step(np.random.default_rng(0).integers(6, size=4000))
        model.measure(radio, out)
    np.testing.assert_array_equal(radio.count[0], radio.count[1])  # both bands, every visit
    busy = np.argsort(-radio.count[0])[:6]
    est_cost = radio.cost_sum[:, busy] / radio.count[:, busy]
    est_switch = radio.fail_sum[:, busy] / radio.count[:, busy]
    np.testing.assert_allclose(est_switch, exact.oracle_switch()[:, busy], atol=0.05)
    np.testing.assert_allclose(est_cost, exact.oracle_rate_cost[:, busy], rtol=0.1,
                               atol=0.05)


# ---------------------------------------------------------------- the learned model

def _model(tiny, policy="smart", exact=False, seed=0):
    """A learned model and state store of ``policy`` on tiny (progress and arrival terms on),
    whose map holds random costs, or the *exact* expected costs with ``exact``."""
    features = ("position", "band", "pending") if policy == "blind" else ("position", "band")
    env = multiuav.parallel_env(tiny, band_policy=policy, obs_features=features,
                                reward={"progress": 1.0, "arrival": 2.0})
    config = DynaConfig(ddqn={"scenario": "tiny", "band_policy": policy,
                              "obs_features": list(features)}, prior_weight=0.0)
    flights = Flights(env.scenario, n_flights=16, seed=seed, band_policy=policy)
    model = LearnedModel(flights.problem, config, env.scenario.reward)
    n_points = flights.problem.lattice.n_points
    radio = RadioMapEstimate(tiny.area.shape, tiny.reward.rate_cost_cap)
    rng = np.random.default_rng(3)
    radio.count[:] = 1.0
    if exact:
        costs = model.rule.expected_costs(step_costs(env.scenario))
        radio.cost_sum[:] = costs.rate
        radio.fail_sum[:] = costs.switch if model.rule.statistic == "switch" else costs.fail
    else:
        radio.cost_sum[:] = rng.uniform(0.1, 5.0, size=(2, n_points))
        radio.fail_sum[:] = rng.uniform(0.0, 0.5, size=(2, n_points))
    model.replan(radio)
    store = StateStore(model, env.obs_codec, config, np.random.default_rng(seed))
    for _ in range(5):
        state = model.rule.model_state(flights.band, flights.pending)
        store.add(flights.point, state)
        flights.step(np.random.default_rng(4).integers(model.n_actions, size=16))
    store.add_starts(flights.point)
    return model, store, env


def test_all_action_targets_are_each_actions_first_step_plus_the_plan_return(tiny):
    model, store, _ = _model(tiny)
    point, state = store.point[:16], store.state[:16]
    targets = model.targets(point, state)
    assert targets.shape == (16, 12)
    nxt = model.problem.lattice.next_point
    for i in range(16):
        for a in (0, 3, 7, 11):  # moves with and without a switch
            p2, b2 = nxt[point[i], a % 6], state[i] ^ (a >= 6)
            r = model.reward_of(point[i:i + 1], np.array([p2]), np.array([a >= 6]),
                                np.array([model.costs.rate[b2, p2]]))[0]
            assert targets[i, a] == pytest.approx(r + model.plan_return[b2, p2])


@pytest.mark.parametrize("policy", ["smart", "blind", "optimal"])
def test_on_the_exact_costs_the_model_plans_the_exact_optimum_and_its_targets_are_bellman(
        tiny, policy):
    from multiuav.optimum import solve

    model, _, env = _model(tiny, policy, exact=True)
    best = solve(env.scenario, policy, use_disk=False)
    n_points = model.problem.lattice.n_points
    assert model.value.shape == model.plan.shape == (model.n_states, n_points)
    np.testing.assert_allclose(model.value, best.value, rtol=1e-9)
    rng = np.random.default_rng(5)
    point = rng.integers(n_points, size=64)
    state = rng.integers(model.n_states, size=64)
    targets = model.targets(point, state)
    assert targets.shape == (64, model.n_actions)
    finite = np.isfinite(model.value[state, point]) & (point != model.problem.dest_point)
    # the best target of a state is minus its optimal cost to go (Bellman's equation), up to
    # the shaping potential the targets carry
    potential = env.scenario.reward.progress * model.distance[point] + \
        env.scenario.reward.arrival
    np.testing.assert_allclose(targets[finite].max(axis=1),
                               (-model.value[state, point] + potential)[finite], atol=1e-6)
    if policy == "smart":
        return
    # one target by hand
    i = int(np.flatnonzero(finite)[0])
    p, s, m = point[i], state[i], 2
    p2 = model.problem.lattice.next_point[p, m]
    w = env.scenario.reward
    shaping = w.progress * (model.distance[p] - model.distance[p2]) + w.arrival * (
        p2 == model.problem.dest_point)
    ret = model.plan_return
    if policy == "blind":
        band, pend = s % 2, s // 2
        b = band ^ pend
        fail = model.costs.fail[b, p2]
        cont = (1 - fail) * ret[b, p2] + fail * ret[b + 2, p2]
        hand = -w.time - w.rate * model.costs.rate[b, p2] - w.switch * pend + shaping + cont
    else:
        sw = model.costs.switch[s, p2]
        cont = (1 - sw) * ret[s, p2] + sw * ret[1 - s, p2]
        hand = -w.time - w.rate * model.costs.rate[s, p2] - w.switch * sw + shaping + cont
    assert targets[i, m] == pytest.approx(hand)


@pytest.mark.parametrize("policy", ["blind", "optimal"])
def test_model_rollouts_of_the_plan_arrive_and_the_plan_flies_in_the_env(tiny, policy):
    from multiuav.evaluation import evaluate_greedy

    model, store, env = _model(tiny, policy, exact=True)
    store.refresh_onpolicy(lambda p, s: model.plan[s, p])
    assert store.onpolicy_arrival == 1.0
    _, state, _ = store.onpolicy
    assert state.max() < model.n_states
    features = env.obs_codec.features
    policy_obj = plan_policy(tiny, model.value, model.plan, model.problem.dest_point, policy,
                             features)

    def env_fn():
        return multiuav.parallel_env(tiny, band_policy=policy, obs_features=features)

    result = evaluate_greedy(policy_obj, env_fn, range(2_000_000, 2_000_020))
    assert result.arrival_rate == 1.0


def test_plan_policy_flies_the_exact_optimum_like_eval(tiny):
    from multiuav.evaluation import evaluate_greedy
    from multiuav.optimum import solve

    opt = solve(tiny, "smart", use_disk=False)
    policy = plan_policy(tiny, opt.value, opt.action, opt.dest_point)

    def env_fn():
        return multiuav.parallel_env(tiny, band_policy="smart")

    result = evaluate_greedy(policy, env_fn, range(2_000_000, 2_000_010))
    assert result.arrival_rate == 1.0


# ---------------------------------------------------------------- the state store

def test_onpolicy_states_follow_the_greedy_policy_and_weight_loops(tiny):
    model, store, _ = _model(tiny)
    nxt = model.problem.lattice.next_point
    plan = model.plan
    store.refresh_onpolicy(lambda p, b: plan[b, p])  # the plan itself: every rollout arrives
    point, band, cdf = store.onpolicy
    assert store.onpolicy_arrival == 1.0
    np.testing.assert_allclose(np.diff(cdf, prepend=0.0), 1.0 / len(point))  # all weight 1
    assert set(store.starts) <= set(point[band == model.start_state])
    store.refresh_onpolicy(lambda p, b: np.zeros(len(p), dtype=np.int64))  # +x forever: loops
    assert store.onpolicy_arrival < 1.0
    point, band, cdf = store.onpolicy
    weight = np.diff(cdf, prepend=0.0) * (store.config.cycle_weight * len(point))
    edge = nxt[point, 0] == point  # the +x edge: the cycle (a hover) of every rollout
    np.testing.assert_allclose(weight[edge].min(), weight.max())
    assert weight[~edge].max() < weight[edge].min()
    p2, b2 = store.sample_states(100)
    assert len(p2) == len(b2) == 100


@pytest.mark.parametrize("policy", ["smart", "blind"])
def test_model_rollouts_ask_the_policy_once_per_distinct_state(tiny, policy):
    # the rollouts memoise greedy(point, state): the same flights as asking it at every
    # visit (a reference loop below, on the same random numbers), with one question per
    # distinct (point, state) pair
    model, store, _ = _model(tiny, policy, exact=policy != "smart")
    n_points, dest = model.problem.lattice.n_points, model.problem.dest_point
    rng = np.random.default_rng(3)
    table = np.where(rng.random(n_points) < 0.05,  # a random action at 5 % of the points,
                     rng.integers(model.n_actions, size=(model.n_states, n_points)),
                     model.plan)  # the plan elsewhere: some rollouts arrive, some loop
    asked = []

    def greedy(point, state):
        asked.append(len(point))
        return table[state, point]

    seen_p, seen_s, _, looped = store._rollouts(greedy, np.random.default_rng(9), 256)
    rng = np.random.default_rng(9)  # the reference: greedy asked at every visit
    point = rng.choice(store.starts, size=256)
    state = np.full(256, model.start_state, dtype=np.int64)
    live = np.arange(256)
    ref_p, ref_s = [], []
    for _ in range(model.problem.max_moves):
        ref_p.append(point[live].copy()), ref_s.append(state[live].copy())
        point[live], state[live] = model.step(point[live], state[live],
                                              table[state[live], point[live]], rng)
        live = live[point[live] != dest]
        if live.size == 0:
            break
    assert len(seen_p) == len(ref_p)
    for a, b in zip(seen_p + seen_s, ref_p + ref_s, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(looped, np.isin(np.arange(256), live))
    assert 0 < looped.sum() < 256
    distinct = np.unique(np.concatenate(seen_s) * n_points + np.concatenate(seen_p))
    assert sum(asked) == len(distinct) < sum(len(p) for p in seen_p)


# ---------------------------------------------------------------- whole runs

def test_dyna_config_validation():
    with pytest.raises(ValueError, match="gamma = 1"):
        DynaConfig(ddqn={"gamma": 0.99})
    with pytest.raises(ValueError, match="flight_eps"):
        DynaConfig(flight_eps=1.5)
    with pytest.raises(ValueError, match="unknown train config field"):
        DynaConfig(ddqn={"nope": 1})
    with pytest.raises(ValueError, match="margin_weight must be >= 0 and margin in"):
        DynaConfig(margin=0.0)
    with pytest.raises(ValueError, match="visit_power"):
        DynaConfig(visit_power=2.0)
    with pytest.raises(ValueError, match="ema_tau"):
        DynaConfig(ema_tau=1.5)
    assert DynaConfig.from_file("dyna/tiny_smart").train_config().scenario == "tiny"


def _two_runs(config, tmp_path) -> list[list[dict]]:
    """Train ``config`` as runs "a" and "b"; their eval.csv rows without the timings."""
    rows = []
    for name in ("a", "b"):
        run = train_dyna(config.replace(name=name), runs_dir=tmp_path, progress=False)
        with (run / "eval.csv").open() as fh:
            rows.append([{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")}
                         for r in csv.DictReader(fh)])
        assert (run / "model.zip").is_file() and (run / "radio_map_estimate.npz").is_file()
    return rows


QUICK_DYNA = {"measurements": 1280, "n_flights": 64, "eval_every": 640, "replan_every": 640,
              "updates_per_step": 1}


def test_train_dyna_runs_and_is_deterministic(tmp_path):
    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        **QUICK_DYNA, ddqn={"n_eval_episodes": 3, "batch_size": 32})
    rows = _two_runs(config, tmp_path)
    assert rows[0] == rows[1] and len(rows[0]) == 2
    counts = np.load(tmp_path / "a" / "radio_map_estimate.npz")["count"]
    assert counts.sum() == QUICK_DYNA["measurements"]  # the flown band only
    assert {"arrival_rate", "failure_pct", "plan_failure_pct"} <= set(rows[0][0])
    from train.policy import TrainedPolicy

    policy = TrainedPolicy.load(tmp_path / "a")
    assert policy.config.scenario == "tiny"
    with pytest.raises(ValueError, match="already holds a finished run"):
        train_dyna(config.replace(name="a"), runs_dir=tmp_path, progress=False)


def test_polyak_averaged_policy_leaves_training_alone(tmp_path):
    import torch as th

    from train.policy import TrainedPolicy

    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        **QUICK_DYNA, eval_plan=False, ddqn={"n_eval_episodes": 3, "batch_size": 32})
    rows = {}
    for name, tau in (("plain", 0.0), ("copy", 1.0), ("slow", 1e-9)):
        run = train_dyna(config.replace(name=name, ema_tau=tau), runs_dir=tmp_path,
                         progress=False)
        with (run / "eval.csv").open() as fh:
            rows[name] = [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")}
                          for r in csv.DictReader(fh)]
    for row in rows["copy"]:
        row.pop("policy_model_arrival")
    assert rows["copy"] == rows["plain"]  # tau 1: the average is the trained network
    # the average does not feed back into training: the same losses
    assert [r["loss"] for r in rows["slow"]] == [r["loss"] for r in rows["plain"]]
    assert "policy_model_arrival" in rows["slow"][0] and "policy_model_arrival" not in rows[
        "plain"][0]
    saved = {n: TrainedPolicy.load(tmp_path / n).model.q_net for n in ("plain", "slow")}
    differ = [not th.equal(a, b) for a, b in zip(saved["plain"].parameters(),
                                                 saved["slow"].parameters(), strict=True)]
    assert any(differ)  # model.zip holds the averaged network


def test_train_dyna_logs_its_onpolicy_refreshes_and_sets_the_output_scale(tmp_path):
    import json

    from train.policy import TrainedPolicy

    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        **QUICK_DYNA, ddqn={"n_eval_episodes": 2, "batch_size": 32, "net_arch": [32, 32]},
        eval_plan=False, onpolicy_every=4, onpolicy_starts=16)
    assert config.normalise_q
    run = train_dyna(config.replace(name="s"), runs_dir=tmp_path, progress=False)
    with (run / "onpolicy.csv").open() as fh:
        refreshes = list(csv.DictReader(fh))
    assert refreshes and set(refreshes[0]) == {"gradient_steps", "timesteps", "cycle_states",
                                               "model_arrival", "policy_model_arrival",
                                               "cycle_distance"}
    steps = [int(r["gradient_steps"]) for r in refreshes]
    assert steps == sorted(steps) and set(np.diff(steps)) == {4}  # every 4 updates
    saved = json.loads((run / "config.json").read_text())
    assert saved["q_scale"] != 1.0 and saved["q_offset"] < 0  # from the first plan's returns
    policy = TrainedPolicy.load(run)
    assert float(policy.model.q_net.q_scale) == pytest.approx(saved["q_scale"])
    with (run / "eval.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    # 20 flight steps of 64; updates start with the plan at 640 measurements: steps 10..20
    assert float(rows[-1]["gradient_steps"]) == 11
    assert 0.0 <= float(rows[-1]["model_arrival"]) <= 1.0


@pytest.mark.parametrize("policy", ["blind", "optimal"])
def test_train_dyna_blind_and_optimal_run_deterministically(tmp_path, policy):
    from train.policy import TrainedPolicy

    features = ["position", "band", "pending"] if policy == "blind" else ["position", "band"]
    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        **QUICK_DYNA, onpolicy_every=2, onpolicy_starts=16,
        ddqn={"n_eval_episodes": 3, "batch_size": 32, "net_arch": [32, 32],
              "band_policy": policy, "obs_features": features, "mask_blocked_moves": True})
    rows = _two_runs(config, tmp_path)
    assert rows[0] == rows[1] and float(rows[0][-1]["gradient_steps"]) == 11
    assert "plan_failure_pct" in rows[0][0]
    policy_obj = TrainedPolicy.load(tmp_path / "a")
    assert policy_obj.config.band_policy == policy
    saved = np.load(tmp_path / "a" / "radio_map_estimate.npz")
    assert ("switch_sum" if policy == "optimal" else "fail_sum") in saved.files
    if policy == "blind":  # the network must see the pending switch
        bad = config.replace(name="c", ddqn={"obs_features": ["position", "band"]})
        with pytest.raises(ValueError, match="pending"):
            train_dyna(bad, runs_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="cannot be encoded"):
        train_dyna(config.replace(name="d", ddqn={"obs_features": [*features, "time"]}),
                   runs_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="planning view"):
        train_dyna(config.replace(name="e", ddqn={"band_policy": "max_rate",
                                                  "obs_features": ["position"]}),
                   runs_dir=tmp_path, progress=False)
