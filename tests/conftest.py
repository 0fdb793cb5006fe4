"""Shared fixtures: the published test vectors and an isolated radio-map cache; the ``slow``
tests run first."""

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


def pytest_collection_modifyitems(config, items):
    """The ``slow`` tests first, the longest first, each followed by a quick one. ``make test``
    runs ``pytest -n 2 --maxschedchunk 1``: each worker then holds the test it runs and one
    more, so the slow tests start at once on both workers instead of being left to one of them
    at the end."""
    def minutes(item) -> float:  # @pytest.mark.slow(minutes=M): the longest first
        return float(item.get_closest_marker("slow").kwargs.get("minutes", 1.0))

    slow = sorted((item for item in items if item.get_closest_marker("slow") is not None),
                  key=minutes, reverse=True)
    quick = [item for item in items if item.get_closest_marker("slow") is None]
    paired = [item for pair in zip(slow, quick, strict=False) for item in pair]
    items[:] = paired + slow[len(quick):] + quick[len(slow):]
