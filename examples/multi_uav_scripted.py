"""A multi-UAV rollout with a scripted policy: N UAVs sharing the DUs, each flying the shortest
lattice path to its own destination with the blind band rule.

Prints, per UAV, its failures, switches and mean rate, and how often it shared its serving cell
(time sharing, docs/MODEL.md §8).

    python examples/multi_uav_scripted.py --n-uavs 8 --scenario paper-multi
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

import multiuav
from multiuav.config import BAND_NAMES
from multiuav.policies import ShortestPathPolicy


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper-multi",
                        help="preset with a destination per UAV (paper-multi) or any preset")
    parser.add_argument("--n-uavs", type=int, default=4)
    parser.add_argument("--band-policy", default="blind",
                        choices=["blind", "optimal", "sub6", "mmwave"])
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    args = parser.parse_args(argv)
    env = multiuav.parallel_env(args.scenario, n_uavs=args.n_uavs, band_policy=args.band_policy)
    policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
    obs, infos = env.reset(seed=args.seed)
    rate_sum, shared, steps, last = Counter(), Counter(), Counter(), {}
    while env.agents:
        live = list(env.agents)
        actions, _ = policy.predict(np.stack([obs[a] for a in live]))
        obs, _, _, _, infos = env.step(dict(zip(live, actions.tolist(), strict=True)))
        load = Counter((infos[a]["serving_du"], infos[a]["serving_sector"]) for a in live)
        for a in live:
            info = infos[a]
            rate_sum[a] += info["rate_bps"]
            shared[a] += load[info["serving_du"], info["serving_sector"]] > 1
            steps[a] += 1
            last[a] = info
    for a in env.possible_agents:
        info = last[a]
        print(f"{a}: {steps[a]:3d} steps, {info['n_failures']:3d} failures, "
              f"{info['n_switches']:3d} switches, mean rate {rate_sum[a] / steps[a] / 1e6:6.2f} "
              f"Mbit/s, cell shared on {100 * shared[a] / steps[a]:3.0f} % of steps, ends on "
              f"{BAND_NAMES[info['band']]}, arrived: {info['arrived']}")


if __name__ == "__main__":
    main()
