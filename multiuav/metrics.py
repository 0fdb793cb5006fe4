"""Metrics defined once for every part of the project (no dependencies beyond numpy)."""

from __future__ import annotations

import numpy as np

__all__ = ["failure_pct"]


def failure_pct(failures, steps) -> float:
    """The radio-failure percentage 100 · Σ failures / max(Σ steps, 1): failure steps over all
    steps flown, pooled (numbers or arrays of per-episode / per-UAV counts or expectations)."""
    return float(100.0 * np.sum(failures) / max(float(np.sum(steps)), 1.0))
