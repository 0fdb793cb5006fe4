"""Rollouts of the env are byte-identical to the recorded ones (refactors must not change them).

``tests/data/rollout_fingerprint.json`` holds the sha256 of 200-step ParallelEnv rollouts on
``tiny`` (observations, rewards, terminations, truncations and infos, resets included; see
``benchmarks/fingerprint.py``), recorded before the refactor that made every view step one
simulator core. A change of the physics, the step order, a band rule, the observation or the
infos changes a digest: if it is meant, regenerate the file with
``python benchmarks/fingerprint.py`` and say why.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STORED = json.loads((ROOT / "tests" / "data" / "rollout_fingerprint.json").read_text())


def _fingerprint_module():
    spec = importlib.util.spec_from_file_location("fingerprint",
                                                  ROOT / "benchmarks" / "fingerprint.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("key", sorted(STORED))
def test_rollout_digest_matches_the_recorded_one(key):
    policy, n, coupling = key.split("/")
    digest = _fingerprint_module().rollout_digest(policy, int(n[2:]), coupling)
    assert digest == STORED[key]
