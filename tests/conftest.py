"""Shared fixtures: the published test vectors and an isolated radio-map cache."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import pytest

#: The published test vectors of docs/MODEL.md §13, kept in the repository.
TEST_VECTORS = Path(__file__).resolve().parent / "data" / "test_vectors.json"


@cache
def load_vectors() -> dict:
    """``tests/data/test_vectors.json`` as a dict (keys: docs/MODEL.md §13)."""
    return json.loads(TEST_VECTORS.read_text())


@pytest.fixture(scope="session")
def vectors() -> dict:
    return load_vectors()


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Every test session gets its own radio-map cache directory (never the user's)."""
    cache = tmp_path_factory.getbasetemp() / "multiuav-cache"
    monkeypatch.setenv("MULTIUAV_CACHE_DIR", str(cache))
    return cache
