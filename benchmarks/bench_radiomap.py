"""Radio-map build and load times and peak memory (targets: cold ≤ 30 s, warm ≤ 1 s, ≤ 1 GB).

    python benchmarks/bench_radiomap.py [--scenario paper] [--repeats 3]

Each measurement runs in a fresh subprocess (so peak RSS is that of the build alone):
cold = build from nothing (city + LoS + RSRP) and write the cache file; warm = load the cache
file in a new process. Prints medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile

_CHILD = r"""
import json, resource, sys, time
from multiuav.physics import radiomap as rm
from multiuav.scenarios import get_scenario
scenario = get_scenario(sys.argv[1])
t0 = time.perf_counter()
m = rm.get_radio_map(scenario, cache_dir=sys.argv[2])
seconds = time.perf_counter() - t0
peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"seconds": seconds, "peak_rss_mb": peak_mb,
                  "file_mb": rm.cache_path(scenario, sys.argv[2]).stat().st_size / 2**20,
                  "shape": list(m.rsrp_dbm.shape)}))
"""

_BASELINE = r"""
import json, resource
import multiuav.physics.radiomap, multiuav.scenarios
print(json.dumps({"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _run(code: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], check=True, capture_output=True,
                         text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cold, warm = [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(_run(_CHILD, args.scenario, cache))
            warm.append(_run(_CHILD, args.scenario, cache))
    base = _run(_BASELINE)["peak_rss_mb"]
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    print(f"scenario {args.scenario}: rsrp array {cold[0]['shape']}, "
          f"cache file {cold[0]['file_mb']:.1f} MiB; median of {args.repeats}")
    print(f"  cold build (city + LoS + RSRP + write): {med(cold, 'seconds'):.2f} s, "
          f"peak RSS {med(cold, 'peak_rss_mb'):.0f} MiB "
          f"({med(cold, 'peak_rss_mb') - base:.0f} MiB above the {base:.0f} MiB of the imports)")
    print(f"  warm load (new process, from disk):     {med(warm, 'seconds'):.3f} s, "
          f"peak RSS {med(warm, 'peak_rss_mb'):.0f} MiB")


if __name__ == "__main__":
    main()
