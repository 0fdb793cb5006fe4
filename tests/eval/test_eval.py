"""Metrics on hand-built records, common random numbers, figure functions."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from eval.figures import (
    fig1a_rates_along_trajectory,
    fig1b_single_band_failures,
    fig2a_failures_by_method,
    fig2b_switch_cdf,
    fig_trajectories,
)
from eval.metrics import (
    Estimate,
    bootstrap_ci,
    bootstrap_diff,
    cell_loads,
    episode_table,
    jain_index,
    summarise,
)
from multiuav.evaluation import rollout
from multiuav.metrics import failure_pct
from multiuav.policies import ShortestPathPolicy


def _record(failures, steps, switches=0, arrived=True, seed=None, rate=1e6, mm=0.5):
    return {"failures": failures, "steps": steps, "switches": switches, "arrived": arrived,
            "training_seed": seed, "mean_rate_bps": rate, "time_share_mmwave": mm}


def test_metrics_on_hand_built_records():
    records = [_record(5, 50, 2), _record(15, 50, 4, arrived=False), _record(0, 100, 0)]
    s = summarise(records, n_boot=200)
    assert s["failure_pct"].value == pytest.approx(100 * 20 / 200)  # steps-weighted
    assert s["switches"].value == pytest.approx(2.0)
    assert s["arrival_rate"].value == pytest.approx(2 / 3)
    assert s["mission_steps"].value == pytest.approx(75.0)  # arrived episodes only
    for est in s.values():
        assert est.low <= est.value <= est.high or np.isnan(est.value)


def test_failure_pct_pools_failure_steps_over_all_steps():
    assert failure_pct(20, 200) == failure_pct([5, 15, 0], np.array([50, 50, 100])) == 10.0
    assert failure_pct(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 100.0 * 3.0 / 7.0
    assert failure_pct(0, 0) == failure_pct([], []) == 0.0  # no steps: no failures
    assert type(failure_pct(np.int64(1), np.int64(3))) is float


def test_bootstrap_ci_of_a_known_sample():
    # Mean arrival of 400 Bernoulli(0.3) draws: CI ~ 0.3 ± 1.96 sqrt(0.21/400) = ± 0.045.
    rng = np.random.default_rng(1)
    records = [_record(0, 1, arrived=bool(a)) for a in rng.random(400) < 0.3]
    est = bootstrap_ci(records, "arrival_rate", n_boot=2000)
    half = 1.96 * np.sqrt(est.value * (1 - est.value) / 400)
    assert est.high - est.low == pytest.approx(2 * half, rel=0.15)
    assert bootstrap_ci(records, "arrival_rate", n_boot=500, seed=3) == bootstrap_ci(
        records, "arrival_rate", n_boot=500, seed=3)


def test_two_level_bootstrap_widens_with_seed_variation():
    same = [_record(10, 100, seed=s) for s in range(4) for _ in range(25)]
    spread = [_record(10 * (s + 1) // 2, 100, seed=s) for s in range(4) for _ in range(25)]
    narrow = bootstrap_ci(same, "failure_pct", n_boot=300)
    wide = bootstrap_ci(spread, "failure_pct", n_boot=300)
    assert narrow.high - narrow.low == pytest.approx(0.0)
    assert wide.high - wide.low > 3.0


def test_no_records():
    with pytest.raises(ValueError, match="no records"):
        bootstrap_ci([], "failure_pct")


def test_common_random_numbers_across_policies():
    def env_fn(policy):
        return lambda: multiuav.parallel_env("tiny", n_uavs=2, band_policy=policy)

    starts, fading = {}, {}
    for band_policy in ("blind", "optimal"):
        env = env_fn(band_policy)()
        for seed in (3, 4):
            _, infos = env.reset(seed=seed)
            starts[band_policy, seed] = [infos[a]["position_m"] for a in env.agents]
            fading[band_policy, seed] = env.state.fading.copy()
    for seed in (3, 4):
        assert starts["blind", seed] == starts["optimal", seed]
        np.testing.assert_array_equal(fading["blind", seed], fading["optimal", seed])
    assert starts["blind", 3] != starts["blind", 4]


def test_rollout_records():
    env_fn = lambda: multiuav.parallel_env("tiny", n_uavs=2, band_policy="blind")  # noqa: E731
    env = env_fn()
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    episodes, steps = rollout(policy, env_fn, [1, 2], "shortest-blind", trace=True)
    assert len(episodes) == 4 and {e.agent for e in episodes} == {"uav_0", "uav_1"}
    assert all(e.arrived for e in episodes)
    assert sum(e.steps for e in episodes) == len(steps)
    for e in episodes:
        mine = [s for s in steps if s.episode_seed == e.episode_seed and s.agent == e.agent]
        assert e.failures == sum(s.failure for s in mine)
        assert e.switches == sum(s.switched for s in mine)
        assert e.time_share_mmwave == pytest.approx(np.mean([s.band == "mmwave" for s in mine]))


def _check_figure(fig):
    fig.canvas.draw()
    for ax in fig.axes:
        assert ax.get_title(), "untitled axes"
        assert ax.get_xlabel() and ax.get_ylabel(), "unlabelled axes"
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]
    assert legends, "no legend"
    renderer = fig.canvas.get_renderer()
    for legend in legends:  # outside the data: a legend covers no axes
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), "legend covers an axes"


def test_figures_render_with_titles_labels_legends():
    env_fn = lambda: multiuav.parallel_env("tiny", band_policy="blind")  # noqa: E731
    env = env_fn()
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    episodes, steps = rollout(policy, env_fn, [1, 2, 3], "shortest-blind", trace=True)
    one = [s for s in steps if s.episode_seed == 1]
    _check_figure(fig1a_rates_along_trajectory(one, {"sub6": 4e5, "mmwave": 4e6}))
    est = Estimate(10.0, 8.0, 12.0, 30)
    table = {"sub6": {"T1": est, "T3": est}, "mmwave": {"T1": est, "T3": est}}
    _check_figure(fig1b_single_band_failures(table))
    _check_figure(fig2a_failures_by_method({"blind": {"T1": est}, "smart": {"T1": est}}))
    _check_figure(fig2b_switch_cdf(episodes))
    _check_figure(fig_trajectories(steps))


# --------------------------------------------------------------------------- paired differences


def _paired(failures, seed=None, episode=0, steps=100):
    return {**_record(failures, steps, seed=seed), "episode_seed": episode}


def test_bootstrap_diff_pairs_episodes():
    # b's failures vary a lot between episodes; a = b + 5 on every episode (same seeds).
    rng = np.random.default_rng(0)
    base = rng.integers(0, 60, size=200)
    a = [_paired(int(f) + 5, episode=e) for e, f in enumerate(base)]
    b = [_paired(int(f), episode=e) for e, f in enumerate(base)]
    est = bootstrap_diff(a, b, "failure_pct", n_boot=500)
    assert est.value == pytest.approx(5.0)
    assert est.high - est.low == pytest.approx(0.0, abs=1e-9)  # pairing removes the spread
    unpaired = bootstrap_ci(a, "failure_pct", n_boot=500)
    assert unpaired.high - unpaired.low > 3.0
    with pytest.raises(ValueError, match="share no episode seed"):
        bootstrap_diff(a, [_paired(1, episode=10_000)], "failure_pct")
    with pytest.raises(ValueError, match="supports"):
        bootstrap_diff(a, b, "time_share_mmwave")


def test_bootstrap_diff_resamples_training_seeds_per_side():
    a = [_paired(10 * (s + 1), seed=s, episode=e) for s in range(3) for e in range(30)]
    b = [_paired(20, seed=s, episode=e) for s in range(3) for e in range(30)]
    est = bootstrap_diff(a, b, "failure_pct", n_boot=1000)
    assert est.value == pytest.approx(0.0)
    assert est.low < -3 and est.high > 3  # seed-to-seed spread of a is in the interval


# --------------------------------------------------------------------------- many UAVs


def test_jain_index():
    assert jain_index([3.0, 3.0, 3.0]) == pytest.approx(1.0)
    assert jain_index([1.0, 0.0, 0.0, 0.0]) == pytest.approx(0.25)  # 1/n: one gets everything
    assert jain_index([1.0, 2.0, 3.0]) == pytest.approx(36 / 42)
    assert jain_index([0.0, 0.0]) == 1.0
    assert jain_index([5.0]) == 1.0
    with pytest.raises(ValueError, match="non-negative"):
        jain_index([1.0, -1.0])
    with pytest.raises(ValueError, match="no values"):
        jain_index([])


def test_episode_table_groups_agents_of_an_episode():
    pairs = [(1e6, 1e6), (1e6, 0.0)]
    rows = [{**_record(2, 10, rate=r), "episode_seed": e, "eval": "n2", "agent": a}
            for e, pair in enumerate(pairs) for a, r in zip("xy", pair, strict=True)]
    table = episode_table(rows)
    assert [t["jain"] for t in table] == pytest.approx([1.0, 0.5])
    assert [t["n_uavs"] for t in table] == [2, 2]
    assert table[0]["failures"] == 4 and table[0]["steps"] == 20


def test_cell_loads_on_hand_built_steps():
    def step(t, agent, du, sector):
        return {"policy": "p", "episode_seed": 1, "t": t, "agent": agent, "serving_du": du,
                "serving_sector": sector}

    steps = [step(1, "a", 0, 0), step(1, "b", 0, 0), step(1, "c", 1, 2),
             step(2, "a", 0, 0), step(2, "b", 1, 2), step(2, "c", 1, 2),
             step(3, "a", 0, 0)]
    loads = {(r["du"], r["sector"]): r for r in cell_loads(steps)}
    assert loads[(0, 0)]["busy_share"] == pytest.approx(1.0)
    assert loads[(0, 0)]["mean_load"] == pytest.approx((2 + 1 + 1) / 3)
    assert loads[(1, 2)]["busy_share"] == pytest.approx(2 / 3)
    assert loads[(1, 2)]["mean_load"] == pytest.approx(1.5)
    assert loads[(1, 2)]["max_load"] == 2
    with pytest.raises(ValueError, match="no step records"):
        cell_loads([])


def test_rollout_cell_load_is_the_simulators_time_share():
    """R = (1 / n_k) B log2(1 + SINR): the load the rollout counts is the simulator's τ."""
    def env_fn():
        return multiuav.parallel_env("paper-multi", n_uavs=12, band_policy="blind")

    env = env_fn()
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    bandwidth = (env.scenario.bands.sub6.bandwidth_hz, env.scenario.bands.mmwave.bandwidth_hz)
    obs, _ = env.reset(seed=11)
    expected, checked = [], 0
    while env.agents:
        live = list(env.agents)
        actions, _ = policy.predict(np.stack([obs[a] for a in live]))
        obs, _, _, _, infos = env.step(dict(zip(live, actions.tolist(), strict=True)))
        cells = [(infos[a]["serving_du"], infos[a]["serving_sector"]) for a in live]
        for a, cell in zip(live, cells, strict=True):
            load = cells.count(cell)
            info = infos[a]
            full = bandwidth[info["band"]] * np.log2(1 + 10 ** (info["sinr_db"] / 10))
            assert info["rate_bps"] == pytest.approx(full / load, rel=1e-6)
            checked += load > 1
            expected.append(load)
    assert checked > 0  # shared cells did occur
    episodes, steps = rollout(policy, env_fn, [11], "sp", trace=True)
    assert [s.cell_load for s in steps] == expected
    for r in episodes:
        assert r.n_uavs == 12
        mine = [s.cell_load for s in steps if s.agent == r.agent]
        assert r.mean_cell_load == pytest.approx(np.mean(mine))
