"""Shared fixtures: the published test vectors and an isolated radio-map cache."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest


def find_shared_dir() -> Path:
    """``shared/`` beside the repository (``$MULTIUAV_SHARED_DIR`` overrides)."""
    if os.environ.get("MULTIUAV_SHARED_DIR"):
        return Path(os.environ["MULTIUAV_SHARED_DIR"])
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "shared" / "test_vectors.json"
        if candidate.is_file():
            return candidate.parent
    raise FileNotFoundError(
        "shared/test_vectors.json not found beside the repository; set MULTIUAV_SHARED_DIR"
    )


@pytest.fixture(scope="session")
def vectors() -> dict:
    return json.loads((find_shared_dir() / "test_vectors.json").read_text())


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Every test session gets its own radio-map cache directory (never the user's)."""
    cache = tmp_path_factory.getbasetemp() / "multiuav-cache"
    monkeypatch.setenv("MULTIUAV_CACHE_DIR", str(cache))
    return cache
