"""Render a flight over the city: the exact smart optimum of one UAV, coloured by band.

    python examples/render_flight.py                     # docs/_static/flight.png (paper, T3)
    python examples/render_flight.py --scenario tiny --out flight.png

The picture is the env's own ``render_mode="rgb_array"`` frame at the end of the episode:
building heights, the DUs and their sector boresights, the path coloured by the band flown
(sub-6 blue, mmWave orange), radio failures marked, the destination.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import multiuav
from multiuav.optimum import OptimumPolicy, solve

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--threshold", default="T3")
    parser.add_argument("--seed", type=int, default=2_000_009,
                        help="the episode's seed (default: a long flight with band switches)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "_static" / "flight.png"))
    args = parser.parse_args(argv)

    scenario = multiuav.get_scenario(args.scenario, {"threshold": args.threshold})
    policy = OptimumPolicy(solve(scenario, "smart"))  # the exact optimum, cached on disk
    env = multiuav.parallel_env(scenario, band_policy="smart", render_mode="rgb_array",
                                obs_features=("position", "band"))
    obs, _ = env.reset(seed=args.seed)
    failures = steps = 0
    while env.agents:
        actions, _ = policy.predict([obs[a] for a in env.agents])
        obs, _, _, _, infos = env.step(dict(zip(env.agents, actions.tolist(), strict=True)))
        for info in infos.values():
            failures += int(info["failure"])
            steps += 1
    frame = env.render()

    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(out, frame)
    print(f"{out}: {steps} steps, {failures} radio failures ({args.scenario}, "
          f"{args.threshold}, episode seed {args.seed})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
