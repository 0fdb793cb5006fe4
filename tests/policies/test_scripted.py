"""Scripted shortest-path policy: arrives in exactly the Manhattan distance, from obs alone."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.policies import ShortestPathPolicy


@pytest.mark.parametrize("scenario,n_uavs,features", [
    ("paper", 1, ("position",)), ("paper-multi", 3, ("position", "destination")),
    ("tiny", 2, ("position", "band", "rate")),
])
def test_shortest_path_arrives_in_the_manhattan_distance(scenario, n_uavs, features):
    env = multiuav.parallel_env(scenario, n_uavs=n_uavs, band_policy="blind",
                                obs_features=features)
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    for seed in range(5):
        obs, infos = env.reset(seed=seed)
        need = {a: int(np.abs(np.subtract(infos[a]["destination_m"], infos[a]["position_m"]))
                       .sum() / 10) for a in env.agents}
        steps = dict.fromkeys(env.agents, 0)
        while env.agents:
            live = list(env.agents)
            actions, _ = policy.predict(np.stack([obs[a] for a in live]))
            obs, _, _term, _, infos = env.step(dict(zip(live, actions.tolist(), strict=True)))
            for a in live:
                steps[a] += 1
                assert not infos[a]["blocked_move"]
        assert all(infos_a["arrived"] for infos_a in infos.values())
        assert steps == need


def test_needs_the_destination_when_it_varies():
    with pytest.raises(ValueError, match="destination"):
        ShortestPathPolicy(multiuav.get_scenario("paper-multi"), ("position",))
