"""Fingerprint of the project's outputs, to prove a refactor changes no byte of them.

    python benchmarks/fingerprint.py OUT.json [--no-reproduce] [--compare BEFORE.json]

Two parts, each a sha256 per item:

* ``rollouts``: 200-step ``ParallelEnv`` rollouts on ``tiny`` for every band policy, N = 1 and
  4, both couplings (``network_band``, ``full_buffer``), episode seeds 0, 1, ... (auto-reset),
  actions from ``numpy.random.default_rng(7)``. Every observation (``tobytes``), reward,
  termination, truncation and info (``repr``: Python floats print exactly) is hashed, resets
  included.
* ``reproduce``: every CSV and markdown file written by
  ``python -m eval.reproduce --profile smoke --scenario tiny`` into a fresh temporary output
  and cache folder. Excluded, because they hold wall-clock times or paths: ``manifest.json``
  (not CSV / markdown anyway), the ``wall_s`` column of any CSV, and the output / cache paths
  (replaced by ``<out>`` / ``<cache>`` before hashing). Figures (PNG / PDF) carry matplotlib
  metadata and are not hashed.

``--compare`` lists the items that differ from an earlier fingerprint, are missing or are new
(e.g. a newly registered band rule), and exits 1 if any item differs or is missing.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import multiuav
from multiuav.sim.core import BAND_POLICIES

COUPLINGS = ("network_band", "full_buffer")


def rollout_digest(policy: str, n_uavs: int, coupling: str, steps: int = 200,
                   scenario: str = "tiny") -> str:
    """sha256 of ``steps`` ParallelEnv steps (resets included) of one configuration."""
    network = {"coupling": coupling}
    env = multiuav.parallel_env(scenario, n_uavs=n_uavs, band_policy=policy, network=network)
    n_act = env.action_space("uav_0").n
    rng = np.random.default_rng(7)
    h = hashlib.sha256()

    def put(obs, *rest):
        for a in sorted(obs):
            h.update(a.encode())
            h.update(np.asarray(obs[a]).tobytes())
        h.update(repr(rest).encode())

    episode = 0
    obs, infos = env.reset(seed=episode)
    put(obs, sorted(infos.items()))
    for _ in range(steps):
        if not env.agents:
            episode += 1
            obs, infos = env.reset(seed=episode)
            put(obs, sorted(infos.items()))
        draws = rng.integers(0, n_act, size=n_uavs).tolist()
        actions = {a: draws[int(a[4:])] for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        put(obs, sorted(rew.items()), sorted(term.items()), sorted(trunc.items()),
            sorted(infos.items()))
    return h.hexdigest()


def rollout_fingerprint(policies=BAND_POLICIES, ns=(1, 4), couplings=COUPLINGS) -> dict:
    return {f"{p}/N={n}/{c}": rollout_digest(p, n, c)
            for p in policies for n in ns for c in couplings}


def _normalised(path: Path, out: Path, cache: Path) -> bytes:
    text = path.read_text().replace(str(out), "<out>").replace(str(cache), "<cache>")
    if path.suffix == ".csv":
        rows = list(csv.reader(io.StringIO(text)))
        if rows and "wall_s" in rows[0]:
            drop = rows[0].index("wall_s")
            rows = [r[:drop] + r[drop + 1:] for r in rows]
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(rows)
        text = buf.getvalue()
    return text.encode()


def reproduce_fingerprint() -> dict:
    from eval.reproduce import main

    with tempfile.TemporaryDirectory() as tmp:
        out, cache = Path(tmp, "out"), Path(tmp, "cache")
        rc = main(["--profile", "smoke", "--scenario", "tiny", "--out", str(out),
                   "--cache", str(cache), "--no-progress", "--workers", "2"])
        if rc != 0:
            raise SystemExit(f"eval.reproduce failed with {rc}")
        files = sorted(p for p in out.rglob("*") if p.suffix in (".csv", ".md"))
        return {str(p.relative_to(out)): hashlib.sha256(_normalised(p, out, cache)).hexdigest()
                for p in files}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out", help="where to write the fingerprint (JSON)")
    parser.add_argument("--no-reproduce", action="store_true",
                        help="rollouts only (skip the smoke reproduction)")
    parser.add_argument("--compare", help="an earlier fingerprint to compare with")
    args = parser.parse_args(argv)
    fp = {"rollouts": rollout_fingerprint()}
    if not args.no_reproduce:
        fp["reproduce"] = reproduce_fingerprint()
    Path(args.out).write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
    if args.compare is None:
        return 0
    before = json.loads(Path(args.compare).read_text())
    old = {f"{part}/{k}": v for part, items in before.items() for k, v in items.items()
           if part in fp}
    new = {f"{part}/{k}": v for part, items in fp.items() for k, v in items.items()}
    same = [k for k in new if old.get(k) == new[k]]
    differ = [k for k in old if k in new and old[k] != new[k]]
    missing = [k for k in old if k not in new]
    added = [k for k in new if k not in old]
    print(f"{len(old)} earlier items: {len(same)} identical, {len(differ)} differ, "
          f"{len(missing)} missing; {len(added)} new (not in the earlier fingerprint)")
    for label, keys in (("differs", differ), ("missing", missing), ("new", added)):
        print("".join(f"  {label}: {k}\n" for k in sorted(keys)), end="")
    return 1 if differ or missing else 0


if __name__ == "__main__":
    sys.exit(main())
