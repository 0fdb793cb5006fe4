"""Metrics of per-episode records, with 95 % bootstrap confidence intervals.

% radio failures is failure steps / steps over all the records (the paper's definition); the
other metrics are per-episode means. Confidence intervals resample *training seeds* with
replacement and then *episodes* within each drawn seed (a two-level bootstrap), so both sources
of variation are in the interval; records without a training seed (scripted policies) form one
group and only episodes are resampled.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["METRICS", "Estimate", "bootstrap_ci", "summarise"]


def _failure_pct(r: dict[str, np.ndarray]) -> float:
    return 100.0 * r["failures"].sum() / max(r["steps"].sum(), 1)


def _mission(r: dict[str, np.ndarray]) -> float:
    arrived = r["arrived"].astype(bool)
    return float(r["steps"][arrived].mean()) if arrived.any() else float("nan")


METRICS: dict[str, Callable[[dict[str, np.ndarray]], float]] = {
    "failure_pct": _failure_pct,
    "switches": lambda r: float(r["switches"].mean()),
    "arrival_rate": lambda r: float(r["arrived"].mean()),
    "mission_steps": _mission,
    "mean_rate_bps": lambda r: float(r["mean_rate_bps"].mean()),
    "time_share_mmwave": lambda r: float(r["time_share_mmwave"].mean()),
}
_FIELDS = ("failures", "steps", "switches", "arrived", "mean_rate_bps", "time_share_mmwave")


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float
    high: float
    n_episodes: int

    def __str__(self) -> str:
        return f"{self.value:.3g} [{self.low:.3g}, {self.high:.3g}]"


def _columns(records: Sequence) -> dict[str, np.ndarray]:
    rows = [r if isinstance(r, dict) else r.as_dict() for r in records]
    return {f: np.array([row[f] for row in rows], dtype=float) for f in _FIELDS}


def bootstrap_ci(records: Sequence, metric: str | Callable, n_boot: int = 2000,
                 seed: int = 0, level: float = 0.95) -> Estimate:
    """Point estimate and two-level bootstrap percentile interval of ``metric``."""
    if not records:
        raise ValueError("no records to summarise")
    fn = METRICS[metric] if isinstance(metric, str) else metric
    rows = [r if isinstance(r, dict) else r.as_dict() for r in records]
    cols = _columns(rows)
    groups: dict = {}
    for i, row in enumerate(rows):
        groups.setdefault(row.get("training_seed"), []).append(i)
    index_groups = [np.array(g) for g in groups.values()]
    rng = np.random.default_rng(seed)
    values = np.empty(n_boot)
    for b in range(n_boot):
        picked = rng.integers(len(index_groups), size=len(index_groups))
        idx = np.concatenate([rng.choice(index_groups[g], size=len(index_groups[g]))
                              for g in picked])
        values[b] = fn({k: v[idx] for k, v in cols.items()})
    alpha = (1.0 - level) / 2.0
    low, high = np.nanquantile(values, [alpha, 1.0 - alpha])
    return Estimate(fn(cols), float(low), float(high), len(rows))


def summarise(records: Sequence, metrics: Sequence[str] = tuple(METRICS), **kwargs
              ) -> dict[str, Estimate]:
    return {m: bootstrap_ci(records, m, **kwargs) for m in metrics}
