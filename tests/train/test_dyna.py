"""The model-based learners: one-UAV flights, the learned radio map, Dyna DDQN, tabular
Double Q-learning, and the learning-curve helpers."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import multiuav
from multiuav.envs.parallel import RATE_INFO_KEYS
from multiuav.optimum import plan_smart, step_costs
from train.dyna import DynaConfig, _ModelExperience, plan_policy, train_dyna
from train.radio_model import Flights, RadioMapEstimate
from train.tabular import TabularDoubleQ, run_tabular


@pytest.fixture(scope="module")
def tiny():
    return multiuav.get_scenario("tiny")


def test_flight_rates_are_the_env_rates_without_fading():
    scenario = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
    env = multiuav.parallel_env(scenario, band_policy="smart")
    flights = Flights(scenario, n_flights=2, seed=0)
    env.reset(seed=5)
    strides = env.sim._lattice_strides
    for action in (0, 2, 8, 3):  # moves, one with a band switch
        _, _, _, _, infos = env.step({"uav_0": action})
        point = np.array([env.state.pos[0] @ strides])
        rates = [infos["uav_0"][key] for key in RATE_INFO_KEYS]  # sub-6, mmWave
        np.testing.assert_allclose(flights.rates(point)[0], rates, rtol=1e-12)


def test_flight_costs_average_to_the_exact_expected_costs(tiny):
    flights = Flights(tiny, n_flights=4000, seed=1)
    exact = step_costs(tiny)
    points = np.array([0, 777, 3000, 5000])
    for p in points:
        rates = flights.rates(np.full(4000, p))
        for b in range(2):
            cost, failure = flights.step_cost(rates[:, b], np.full(4000, b))
            se = cost.std() / np.sqrt(len(cost))
            assert abs(cost.mean() - exact.c_rate[b, p]) < 5 * se + 1e-3
            assert abs(failure.mean() - exact.p_fail[b, p]) < 0.03


def test_flight_step_moves_switches_and_restarts(tiny):
    flights = Flights(tiny, n_flights=3, seed=2)
    point, band = flights.point.copy(), flights.band.copy()
    out = flights.step(np.array([0, 6, 11]))
    np.testing.assert_array_equal(out["next_point"], flights.next_point[point, [0, 0, 5]])
    np.testing.assert_array_equal(out["next_band"], band ^ np.array([0, 1, 1]))
    np.testing.assert_array_equal(out["cost"] > 0, True)
    # a flight next to the destination arrives and restarts from a drawn start
    dest = flights.dest_point
    into = np.flatnonzero(flights.next_point[:, 1] == dest)[0]
    flights.point[0] = into
    out = flights.step(np.array([1, 0, 0]))
    assert out["arrived"][0] and flights.t[0] == 0 and flights.point[0] != dest
    with pytest.raises(ValueError, match="shape"):
        flights.step(np.zeros(2, dtype=int))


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


def _experience(tiny, rollout_steps, seed=0, **changes):
    config = DynaConfig(ddqn={"scenario": "tiny"}, rollout_steps=rollout_steps, **changes)
    env = multiuav.parallel_env(tiny, band_policy="smart", reward={"progress": 1.0,
                                                                   "arrival": 2.0})
    flights = Flights(env.scenario, n_flights=8, seed=seed)
    w = env.scenario.reward
    exp = _ModelExperience(flights, env.obs_codec,
                           np.array([w.time, w.rate, w.switch, w.progress, w.arrival]), 1.0,
                           config, np.random.default_rng(seed), "cpu")
    cost = np.random.default_rng(3).uniform(0.1, 5.0, size=(2, flights.n_points))
    sol = plan_smart(flights.next_point, flights.dest_point, w.rate * cost, w.time, w.switch)
    exp.cost, exp.plan, exp.value = cost, np.asarray(sol.action, dtype=np.int64), sol.value
    exp.plan_return = (-sol.value + w.progress * exp.distance
                       + w.arrival * (np.arange(flights.n_points) != flights.dest_point))
    for _ in range(5):
        step = flights.step(np.random.default_rng(4).integers(12, size=8))
        exp.add(step, exp.reward_of(step["point"], step["next_point"], step["switched"],
                                    step["cost"]))
    return exp


def test_dyna_targets_to_the_destination_equal_a_long_rollout(tiny):
    short, long = _experience(tiny, 0), _experience(tiny, 500)
    a, b = short.sample(64), long.sample(64)
    np.testing.assert_array_equal(a.observations.numpy(), b.observations.numpy())
    np.testing.assert_allclose(a.rewards.numpy(), b.rewards.numpy(), atol=1e-9)
    assert a.dones.numpy().all() and b.dones.numpy().all()
    one = _experience(tiny, 1).sample(64)  # one step: bootstrap unless it arrived
    assert not one.dones.numpy().all()
    np.testing.assert_allclose(one.discounts.numpy(), 1.0)


def test_dyna_config_validation():
    with pytest.raises(ValueError, match="rollout_steps = 0"):
        DynaConfig(ddqn={"gamma": 0.99})
    with pytest.raises(ValueError, match="flight_eps"):
        DynaConfig(flight_eps=1.5)
    with pytest.raises(ValueError, match="unknown train config field"):
        DynaConfig(ddqn={"nope": 1})
    with pytest.raises(ValueError, match="margin_weight must be >= 0 and margin in"):
        DynaConfig(margin=0.0)
    with pytest.raises(ValueError, match="visit_power"):
        DynaConfig(visit_power=2.0)
    with pytest.raises(ValueError, match="repair_every must divide onpolicy_every"):
        DynaConfig(onpolicy_every=1000, repair_every=300)
    with pytest.raises(ValueError, match="repair_every must be an integer >= 0"):
        DynaConfig(repair_every=-1)
    with pytest.raises(ValueError, match="onpolicy_fraction \\+ hard_fraction"):
        DynaConfig(onpolicy_fraction=0.7, hard_fraction=0.4)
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
    oracle = train_dyna(config.replace(name="oracle", measure_both=True, eval_plan=False),
                        runs_dir=tmp_path, progress=False)
    both = np.load(oracle / "radio_map_estimate.npz")["count"]
    assert both.sum() == 2 * QUICK_DYNA["measurements"]
    np.testing.assert_array_equal(both[0] > 0, both[1] > 0)
    assert {"arrival_rate", "failure_pct", "plan_failure_pct"} <= set(rows[0][0])
    from train.policy import TrainedPolicy

    policy = TrainedPolicy.load(tmp_path / "a")
    assert policy.config.scenario == "tiny"
    with pytest.raises(ValueError, match="already holds a run"):
        train_dyna(config.replace(name="a"), runs_dir=tmp_path, progress=False)


def test_plan_policy_flies_the_exact_optimum_like_eval(tiny):
    from multiuav.evaluation import evaluate_greedy
    from multiuav.optimum import solve

    opt = solve(tiny, "smart", use_disk=False)
    policy = plan_policy(tiny, opt.value, opt.action, opt.dest_point)

    def env_fn():
        return multiuav.parallel_env(tiny, band_policy="smart")

    result = evaluate_greedy(policy, env_fn, range(2_000_000, 2_000_010))
    assert result.arrival_rate == 1.0


def test_tabular_double_q_update():
    q = TabularDoubleQ(n_points=3, gamma=1.0, alpha_power=1.0, q_init=0.0, seed=0)
    q.q[:, 0, 1, :] = -2.0
    q.q[:, 0, 1, 4] = -1.0  # best action at the next state
    band, point, action = np.array([0]), np.array([0]), np.array([3])
    q.update(band, point, action, np.array([-0.5]), np.array([0]), np.array([1]),
             np.array([False]))
    updated = q.q[:, 0, 0, 3]
    # step 1 / (1 + 1) towards -0.5 + (-1.0) in exactly one of the two tables
    assert sorted(updated.tolist()) == [-0.75, 0.0]
    q.update(band, point, action, np.array([-0.5]), np.array([0]), np.array([1]),
             np.array([True]))
    assert q.n[:, 0, 0, 3].sum() == 2
    assert q.policy_table().shape == (2, 3)


def test_run_tabular_reports_rows(tmp_path):
    rows = run_tabular("tiny", "T3", samples=2048, n_flights=1024, eval_every=1024,
                       eval_episodes=2, out=tmp_path)
    assert len(rows) == 2 and (tmp_path / "eval.csv").is_file()
    assert 0 <= rows[-1]["arrival_rate"] <= 1


def test_arrival_holds_and_optimum_line(tmp_path):
    from train.plot import arrival_holds, plot_learning_curves

    assert arrival_holds({"arrival_rate": [0.2, 1.0, 1.0, 0.995]})
    assert not arrival_holds({"arrival_rate": [0.2, 1.0, 0.9, 1.0]})
    assert arrival_holds({"arrival_rate": [0.2, 0.5]})  # never reached: vacuous
    data = {"timesteps": [1, 2], "arrival_rate": [0.5, 1], "failure_pct": [20, 10],
            "wall_s": [3, 6]}
    fig = plot_learning_curves({"r": data}, optimum=4.0)
    assert len(fig.axes) == 3
    labels = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert any("exact optimum" in s for s in labels)


def test_train_config_learning_rate_schedule_and_soft_target():
    from train.bridge import make_vec_env
    from train.config import TrainConfig
    from train.envs import make_env_fn
    from train.model import build_model

    config = TrainConfig(scenario="tiny", learning_rate=1e-3, learning_rate_final=1e-5,
                         target_tau=0.01, target_update_interval=16)
    venv = make_vec_env(make_env_fn(config), n_copies=1, seed=0)
    model = build_model(config, venv)
    assert model.tau == 0.01
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.0) == pytest.approx(1e-5)
    venv.close()
    for bad, match in (({"target_tau": 0.0}, "target_tau"),
                       ({"learning_rate_final": -1.0}, "learning_rate_final")):
        with pytest.raises(ValueError, match=match):
            TrainConfig(**bad)


def test_all_action_targets_are_each_actions_first_step_plus_the_plan_return(tiny):
    exp = _experience(tiny, 0)
    point, band = exp.point[:16], exp.state[:16]
    targets = exp.all_action_targets(point, band)
    assert targets.shape == (16, 12)
    f = exp.flights
    for i in range(16):
        for a in (0, 3, 7, 11):  # moves with and without a switch
            p2, b2 = f.next_point[point[i], a % 6], band[i] ^ (a >= 6)
            r = exp.reward_of(point[i:i + 1], np.array([p2]), np.array([a >= 6]),
                              np.array([exp.cost[b2, p2]]))[0]
            assert targets[i, a] == pytest.approx(r + exp.plan_return[b2, p2])
    # the one-action path draws the same kind of target for its action
    one = exp.sample(8)
    obs, act, ret = one.observations.numpy(), one.actions.numpy()[:, 0], one.rewards.numpy()
    assert np.isfinite(ret).all() and obs.shape[0] == act.shape[0] == 8


def test_onpolicy_states_follow_the_greedy_policy_and_weight_loops(tiny):
    exp = _experience(tiny, 0)
    f = exp.flights
    exp.add_starts(f.point)
    plan = exp.plan
    exp.refresh_onpolicy(lambda p, b: plan[b, p])  # the plan itself: every rollout arrives
    point, band, cdf = exp.onpolicy
    assert exp.onpolicy_arrival == 1.0
    np.testing.assert_allclose(np.diff(cdf, prepend=0.0), 1.0 / len(point))  # all weight 1
    assert set(exp.starts) <= set(point[band == f.initial_band])
    exp.refresh_onpolicy(lambda p, b: np.zeros(len(p), dtype=np.int64))  # +x forever: loops
    assert exp.onpolicy_arrival < 1.0
    point, band, cdf = exp.onpolicy
    weight = np.diff(cdf, prepend=0.0) * (exp.config.cycle_weight * len(point))
    edge = f.next_point[point, 0] == point  # the +x edge: the cycle (a hover) of every rollout
    np.testing.assert_allclose(weight[edge].min(), weight.max())
    assert weight[~edge].max() < weight[edge].min()
    p2, b2 = exp.sample_states(100)
    assert len(p2) == len(b2) == 100


def test_cycle_states_are_remembered_once_the_network_has_arrived(tiny):
    exp = _experience(tiny, 0, hard_fraction=0.25)
    f = exp.flights
    exp.add_starts(f.point)
    hover = lambda p, b: np.zeros(len(p), dtype=np.int64)  # noqa: E731 - +x forever: loops
    exp.refresh_onpolicy(hover)  # loops before the network has ever arrived: not remembered
    assert not exp.arrived and len(exp.hard) == 0
    assert exp.last_refresh["cycle_states"] > 0  # it did find cycle states
    plan = exp.plan
    exp.refresh_onpolicy(lambda p, b: plan[b, p])
    assert exp.arrived and len(exp.hard) == 0
    exp.refresh_onpolicy(hover)
    hard = exp.hard
    assert len(hard) == exp.last_refresh["cycle_states"] == exp.last_refresh["hard_states"] > 0
    point = hard // exp.model.n_states
    assert (f.next_point[point, 0] == point).all()  # the +x hovers, the cycle of every rollout
    exp.refresh_onpolicy(lambda p, b: plan[b, p])  # arrives again: the memory stays
    np.testing.assert_array_equal(exp.hard, hard)
    p2, s2 = exp.sample_states(100)
    drawn = np.isin(p2 * exp.model.n_states + s2, hard)
    assert drawn.sum() >= 25  # hard_fraction 0.25 of 100 (the others may hit them too)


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
    with pytest.raises(ValueError, match="ema_tau"):
        DynaConfig(ema_tau=0.1, targets="one")


def test_train_dyna_logs_its_onpolicy_refreshes(tmp_path):
    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        **QUICK_DYNA, onpolicy_every=4, repair_every=2, eval_plan=False,
        ddqn={"n_eval_episodes": 2, "batch_size": 32})
    run = train_dyna(config, runs_dir=tmp_path, progress=False)
    with (run / "onpolicy.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows and set(rows[0]) == {"gradient_steps", "timesteps", "cycle_states",
                                     "model_arrival", "hard_states",
                                     "policy_model_arrival", "cycle_distance"}
    steps = [int(r["gradient_steps"]) for r in rows]
    assert steps == sorted(steps) and all(s % 2 == 0 for s in steps)
    # every 4 updates, every 2 while the network loops once it has arrived
    assert set(np.diff(steps)) <= {2, 4}


def test_train_dyna_all_action_targets_set_the_output_scale(tmp_path):
    import json

    from train.policy import TrainedPolicy

    config = DynaConfig.from_file("dyna/tiny_smart").replace(
        **QUICK_DYNA, ddqn={"n_eval_episodes": 2, "batch_size": 32, "net_arch": [32, 32]},
        eval_plan=False, onpolicy_every=2, onpolicy_starts=16)
    assert config.targets == "all" and config.normalise_q
    run = train_dyna(config.replace(name="s"), runs_dir=tmp_path, progress=False)
    saved = json.loads((run / "config.json").read_text())
    assert saved["q_scale"] != 1.0 and saved["q_offset"] < 0  # from the first plan's returns
    policy = TrainedPolicy.load(run)
    assert float(policy.model.q_net.q_scale) == pytest.approx(saved["q_scale"])
    with (run / "eval.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    # 20 flight steps of 64; updates start with the plan at 640 measurements: steps 10..20
    assert float(rows[-1]["gradient_steps"]) == 11
    assert 0.0 <= float(rows[-1]["model_arrival"]) <= 1.0


# ---------------------------------------------------------------- blind and optimal learners

def test_blind_flights_switch_after_a_failure_and_optimal_flights_follow_the_oracle(tiny):
    from multiuav.sim.band_rules import oracle_band

    blind = Flights(tiny, n_flights=256, seed=3, band_policy="blind")
    assert blind.n_actions == 6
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
    for _ in range(30):
        out = oracle.step(np.random.default_rng(1).integers(6, size=256))
        chosen = oracle_band(out["rates"], out["band"], oracle.threshold_bps,
                             np.ones(256, dtype=bool))
        np.testing.assert_array_equal(out["next_band"], chosen)
        np.testing.assert_array_equal(out["switched"], chosen != out["band"])
        assert not out["next_pending"].any()


def _policy_experience(tiny, policy):
    """An experience of ``policy`` whose map holds the *exact* expected costs."""
    from multiuav.optimum import solve
    from train.dyna import BAND_MODELS

    features = {"blind": ("position", "band", "pending")}.get(policy, ("position", "band"))
    env = multiuav.parallel_env(tiny, band_policy=policy, obs_features=features)
    config = DynaConfig(ddqn={"scenario": "tiny", "band_policy": policy,
                              "obs_features": list(features)})
    flights = Flights(env.scenario, n_flights=16, seed=0, band_policy=policy)
    w = env.scenario.reward
    model = BAND_MODELS[policy](flights, config, None)
    exp = _ModelExperience(flights, env.obs_codec,
                           np.array([w.time, w.rate, w.switch, w.progress, w.arrival]), 1.0,
                           config, np.random.default_rng(0), "cpu", model)
    exact = step_costs(env.scenario)
    costs = {"rate": exact.c_rate, "fail": exact.p_fail} if policy == "blind" else {
        "rate": exact.oracle_rate_cost, "switch": exact.oracle_switch()}
    value, action = model.plan(costs, w)
    exp.costs, exp.cost, exp.plan, exp.value = costs, costs["rate"], action, value
    exp.plan_return = (-value + w.progress * exp.distance
                       + w.arrival * (np.arange(flights.n_points) != flights.dest_point))
    return exp, solve(env.scenario, policy, use_disk=False), env


@pytest.mark.parametrize("policy", ["blind", "optimal"])
def test_blind_and_oracle_models_plan_the_exact_optimum_and_their_targets_are_bellman(
        tiny, policy):
    exp, best, _ = _policy_experience(tiny, policy)
    model, f = exp.model, exp.flights
    n_states = model.n_states
    assert exp.value.shape == exp.plan.shape == (n_states, f.n_points)
    # on the exact costs the model's plan is the exact optimum (the model state's layout)
    if policy == "blind":
        np.testing.assert_allclose(exp.value.reshape(2, 2, -1).transpose(1, 0, 2), best.value)
    else:
        np.testing.assert_allclose(exp.value, best.value)
    rng = np.random.default_rng(5)
    point = rng.integers(f.n_points, size=64)
    state = rng.integers(n_states, size=64)
    targets = exp.all_action_targets(point, state)
    assert targets.shape == (64, 6)
    finite = np.isfinite(exp.value[state, point]) & (point != f.dest_point)
    # the best target of a state is minus its optimal cost to go (Bellman's equation) ...
    np.testing.assert_allclose(targets[finite].max(axis=1), -exp.value[state, point][finite],
                               atol=1e-6)
    # ... and one target by hand
    i = int(np.flatnonzero(finite)[0])
    p, s, m = point[i], state[i], 2
    p2 = f.next_point[p, m]
    w = exp.weights  # time, rate, switch, progress, arrival
    shaping = w[3] * (exp.distance[p] - exp.distance[p2]) + w[4] * (p2 == f.dest_point)
    if policy == "blind":
        band, pend = s % 2, s // 2
        b = band ^ pend
        fail = exp.costs["fail"][b, p2]
        cont = (1 - fail) * exp.plan_return[b, p2] + fail * exp.plan_return[b + 2, p2]
        hand = -w[0] - w[1] * exp.cost[b, p2] - w[2] * pend + shaping + cont
    else:
        sw = exp.costs["switch"][s, p2]
        cont = (1 - sw) * exp.plan_return[s, p2] + sw * exp.plan_return[1 - s, p2]
        hand = -w[0] - w[1] * exp.cost[s, p2] - w[2] * sw + shaping + cont
    assert targets[i, m] == pytest.approx(hand)


@pytest.mark.parametrize("policy", ["blind", "optimal"])
def test_model_rollouts_of_the_plan_arrive_and_the_plan_flies_in_the_env(tiny, policy):
    from multiuav.evaluation import evaluate_greedy

    exp, _, env = _policy_experience(tiny, policy)
    exp.add_starts(exp.flights.point)
    exp.refresh_onpolicy(lambda p, s: exp.plan[s, p])
    assert exp.onpolicy_arrival == 1.0
    _, state, _ = exp.onpolicy
    assert state.max() < exp.model.n_states
    policy_obj = plan_policy(tiny, exp.value, exp.plan, exp.flights.dest_point, policy,
                             env.obs_codec.features)
    features = env.obs_codec.features

    def env_fn():
        return multiuav.parallel_env(tiny, band_policy=policy, obs_features=features)

    result = evaluate_greedy(policy_obj, env_fn, range(2_000_000, 2_000_020))
    assert result.arrival_rate == 1.0


@pytest.mark.parametrize("policy", ["smart", "blind"])
def test_model_rollouts_ask_the_policy_once_per_distinct_state(tiny, policy):
    # the rollouts memoise greedy(point, state): the same flights as asking it at every
    # visit (a reference loop below, on the same random numbers), with one question per
    # distinct (point, state) pair
    exp = _experience(tiny, 0) if policy == "smart" else _policy_experience(tiny, policy)[0]
    f, model = exp.flights, exp.model
    exp.add_starts(f.point)
    rng = np.random.default_rng(3)
    table = np.where(rng.random(f.n_points) < 0.05,  # a random action at 5 % of the points,
                     rng.integers(model.n_actions, size=(model.n_states, f.n_points)),
                     exp.plan)  # the plan elsewhere: some rollouts arrive, some loop
    asked = []

    def greedy(point, state):
        asked.append(len(point))
        return table[state, point]

    seen_p, seen_s, _, looped = exp._rollouts(greedy, np.random.default_rng(9), 256)
    rng = np.random.default_rng(9)  # the reference: greedy asked at every visit
    point = rng.choice(exp.starts, size=256)
    state = np.full(256, model.start_state, dtype=np.int64)
    live = np.arange(256)
    ref_p, ref_s = [], []
    for _ in range(f.max_moves):
        ref_p.append(point[live].copy()), ref_s.append(state[live].copy())
        point[live], state[live] = model.model_step(exp, point[live], state[live],
                                                    table[state[live], point[live]], rng)
        live = live[point[live] != f.dest_point]
        if live.size == 0:
            break
    assert len(seen_p) == len(ref_p)
    for a, b in zip(seen_p + seen_s, ref_p + ref_s, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(looped, np.isin(np.arange(256), live))
    assert 0 < looped.sum() < 256
    distinct = np.unique(np.concatenate(seen_s) * f.n_points + np.concatenate(seen_p))
    assert sum(asked) == len(distinct) < sum(len(p) for p in seen_p)


def test_oracle_map_averages_to_the_exact_oracle_costs(tiny):
    from train.dyna import BAND_MODELS

    config = DynaConfig(ddqn={"scenario": "tiny", "band_policy": "optimal"})
    flights = Flights(tiny, n_flights=4000, seed=6, band_policy="optimal")
    model = BAND_MODELS["optimal"](flights, config, None)
    radio = RadioMapEstimate(tiny.area.shape, tiny.reward.rate_cost_cap)
    exact = step_costs(tiny)
    points = np.array([0, 777, 3000, 5000])
    for p in points:
        rates = flights.rates(np.full(4000, p))
        model.measure(radio, {"rates": rates, "next_point": np.full(4000, p)})
    est_cost = radio.cost_sum[:, points] / radio.count[:, points]
    est_switch = radio.fail_sum[:, points] / radio.count[:, points]
    np.testing.assert_array_equal(radio.count[:, points], 4000)  # both bands, every visit
    np.testing.assert_allclose(est_switch, exact.oracle_switch()[:, points], atol=0.03)
    np.testing.assert_allclose(est_cost, exact.oracle_rate_cost[:, points], rtol=0.05,
                               atol=0.02)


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
