"""Fly one UAV over a city of your own, read from a CSV of buildings.

The CSV has one building per row, columns ``x,y,width,depth,height`` in metres (x, y: the
south-west corner). This script writes a small example CSV (a street canyon on the ``tiny``
400 m scenario), builds the scenario with ``city={"kind": "boxes", "path": ...}`` and flies the
shortest lattice path on sub-6 and on mmWave, printing the share of steps in line of sight and in
radio failure.

    python examples/custom_city.py                 # writes an example CSV to a temporary folder
    python examples/custom_city.py --write my_city.csv  # ... to my_city.csv, and keeps it
    python examples/custom_city.py --csv city.csv  # your own file
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import multiuav
from multiuav.metrics import failure_pct
from multiuav.policies import ShortestPathPolicy

EXAMPLE_CITY = """x,y,width,depth,height
110,60,30,80,50
60,110,40,30,50
150,150,40,40,40
230,260,50,30,50
260,210,30,40,50
200,330,40,40,45
"""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--csv", type=Path, default=None,
                        help="your buildings CSV (default: the example city)")
    parser.add_argument("--write", type=Path, default=None,
                        help="where to write the example city (default: a temporary folder)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    args = parser.parse_args(argv)
    path = args.csv
    if path is None:
        path = args.write or Path(tempfile.mkdtemp(prefix="multiuav-city-")) / "my_city.csv"
        path.write_text(EXAMPLE_CITY)
        print(f"wrote an example city to {path}")
    for band in ("sub6", "mmwave"):
        env = multiuav.parallel_env("tiny", band_policy=band,
                                    city={"kind": "boxes", "path": str(path)})
        policy = ShortestPathPolicy(env.scenario, env.obs_codec.features)
        obs, infos = env.reset(seed=args.seed)
        steps = los = failures = 0
        while env.agents:
            actions, _ = policy.predict(obs["uav_0"][None])
            obs, _, _, _, infos = env.step({"uav_0": int(actions[0])})
            info = infos["uav_0"]
            steps, los, failures = steps + 1, los + info["los"], failures + info["failure"]
        print(f"{band:>6}: {steps} steps, LoS to the serving DU on {100 * los / steps:.0f} %, "
              f"radio failures on {failure_pct(failures, steps):.0f} %, arrived: {info['arrived']}")


if __name__ == "__main__":
    main()
