"""Property-based test: random episodes over presets, N, policies, couplings and actions keep
the invariants of MODEL §7–§10 at every step."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import multiuav

ENVS: dict = {}


def _env(preset, n_uavs, policy, coupling, features):
    key = (preset, n_uavs, policy, coupling, features)
    if key not in ENVS:
        ENVS[key] = multiuav.parallel_env(preset, n_uavs=n_uavs, band_policy=policy,
                                          network={"coupling": coupling},
                                          obs_features=features)
    return ENVS[key]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    preset=st.sampled_from(["tiny", "paper-multi"]),
    n_uavs=st.integers(1, 5),
    policy=st.sampled_from(["smart", "blind", "optimal", "max_rate", "sub6", "mmwave"]),
    coupling=st.sampled_from(["network_band", "full_buffer"]),
    features=st.sampled_from([None, ("position", "band", "destination", "rate", "time",
                                     "neighbours")]),
    seed=st.integers(0, 2**31),
    max_steps=st.integers(1, 80),
)
def test_random_episodes_keep_the_invariants(preset, n_uavs, policy, coupling, features, seed,
                                             max_steps):
    env = _env(preset, n_uavs, policy, coupling, features)
    scenario = env.scenario
    area = scenario.area
    thresholds = dict(zip(("sub6", "mmwave"), scenario.threshold_bps, strict=True))
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    space = env.observation_space(env.possible_agents[0])
    n_act = env.action_space(env.possible_agents[0]).n
    bands = {a: infos[a]["band"] for a in env.agents}
    changes = dict.fromkeys(env.agents, 0)
    finished: set[str] = set()
    for _ in range(max_steps):
        if not env.agents:
            break
        live = list(env.agents)
        assert not finished & set(live)
        obs, rew, term, trunc, infos = env.step({a: int(rng.integers(n_act)) for a in live})
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(live)
        for a in live:
            info = infos[a]
            assert space.contains(obs[a]), (a, obs[a])
            x, y, h = info["position_m"]
            assert 0 <= x <= area.x_max_m and 0 <= y <= area.y_max_m
            assert area.h_min_m <= h <= area.h_max_m
            assert all(abs(v / area.step_m - round(v / area.step_m)) < 1e-9
                       for v in (x, y, h - area.h_min_m))
            assert info["rate_bps"] >= 0 and min(info["rates_bps"].values()) >= 0
            assert info["failure"] == (info["rate_bps"] < thresholds[info["band"]])
            changed = info["band"] != bands[a]
            changes[a] += changed
            bands[a] = info["band"]
            assert info["switched"] == changed
            assert info["n_switches"] == changes[a]
            if policy in ("sub6", "mmwave"):
                assert info["band"] == policy
            assert not (term[a] and trunc[a])
            assert term[a] == info["arrived"]
            if term[a] or trunc[a]:
                finished.add(a)
        assert set(env.agents) == set(live) - finished
