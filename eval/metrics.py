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

from multiuav.metrics import failure_pct

__all__ = ["METRICS", "Estimate", "add_gap_columns", "bootstrap_ci", "bootstrap_contrast",
           "bootstrap_diff", "cell_loads", "episode_table", "fmt_ci", "group_by", "jain_index",
           "optimality_gap", "summarise", "summary_table"]


def _mission(r: dict[str, np.ndarray]) -> float:  # mean steps of the arrived episodes
    arrived = r["arrived"].astype(bool)
    return float(r["steps"][arrived].mean()) if arrived.any() else float("nan")


METRICS: dict[str, Callable[[dict[str, np.ndarray]], float]] = {
    "failure_pct": lambda r: failure_pct(r["failures"], r["steps"]),
    "switches": lambda r: float(r["switches"].mean()),
    "arrival_rate": lambda r: float(r["arrived"].mean()),
    "mission_steps": _mission,
    "mean_rate_bps": lambda r: float(r["mean_rate_bps"].mean()),
    "time_share_mmwave": lambda r: float(r["time_share_mmwave"].mean()),
}


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float
    high: float
    n_episodes: int

    def __str__(self) -> str:
        return f"{self.value:.3g} [{self.low:.3g}, {self.high:.3g}]"


def _columns(records: Sequence) -> dict[str, np.ndarray]:
    """Every numeric field of the records as a float array (the metrics' inputs)."""
    rows = [r if isinstance(r, dict) else r.as_dict() for r in records]
    numeric = [k for k, v in rows[0].items()
               if isinstance(v, (bool, int, float, np.number)) and k != "training_seed"]
    return {f: np.array([row[f] for row in rows], dtype=float) for f in numeric}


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
    low, high = _quantiles(values, alpha)
    return Estimate(fn(cols), float(low), float(high), len(rows))


def _quantiles(values: np.ndarray, alpha: float) -> tuple[float, float]:
    """Percentile interval; NaN when every draw is undefined (e.g. mission length, no arrival)."""
    if np.isnan(values).all():
        return float("nan"), float("nan")
    low, high = np.nanquantile(values, [alpha, 1.0 - alpha])
    return float(low), float(high)


def summarise(records: Sequence, metrics: Sequence[str] = tuple(METRICS), **kwargs
              ) -> dict[str, Estimate]:
    return {m: bootstrap_ci(records, m, **kwargs) for m in metrics}


# --------------------------------------------------------------------------- differences


def _sums(rows: list[dict], seeds: list, episodes: list) -> np.ndarray:
    """(training seeds, episodes, 8) sums of the ratio metrics' numerators and denominators."""
    t_index = {t: i for i, t in enumerate(seeds)}
    e_index = {e: i for i, e in enumerate(episodes)}
    out = np.zeros((len(seeds), len(episodes), 8))
    for r in rows:
        cell = out[t_index[r.get("training_seed")], e_index[r["episode_seed"]]]
        arrived = float(r["arrived"])
        cell += (r["failures"], r["steps"], r["switches"], arrived, r["steps"] * arrived, 1.0,
                 r["mean_rate_bps"], r.get("paper_return", np.nan))
    return out


_RATIO = {  # metric -> (numerator column, denominator column, scale) of _sums
    "failure_pct": (0, 1, 100.0), "switches": (2, 5, 1.0), "arrival_rate": (3, 5, 1.0),
    "mission_steps": (4, 3, 1.0), "mean_rate_bps": (6, 5, 1.0), "return": (7, 5, 1.0),
}


def bootstrap_contrast(groups: Sequence[Sequence], weights: Sequence[float], metric: str,
                       n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> Estimate:
    """Σ_i weights[i] · metric(groups[i]) with a paired bootstrap interval.

    The evaluation episodes are common random numbers (same seeds, same starts and fading for
    every group), so they are resampled *jointly*; each group's training seeds are independent
    trainings and are resampled separately. Only the episode seeds every group has count.
    """
    if metric not in _RATIO:
        raise ValueError(f"bootstrap_diff supports {sorted(_RATIO)}, got {metric!r}")
    sides = [[r if isinstance(r, dict) else r.as_dict() for r in g] for g in groups]
    episodes = sorted(set.intersection(*[{r["episode_seed"] for r in rows} for rows in sides]))
    if not episodes:
        raise ValueError("the two record sets share no episode seed")
    keep = set(episodes)
    sides = [[r for r in rows if r["episode_seed"] in keep] for rows in sides]
    num, den, scale = _RATIO[metric]
    tensors = [_sums(rows, sorted({r.get("training_seed") for r in rows}, key=repr), episodes)
               for rows in sides]
    rng = np.random.default_rng(seed)
    n_e = len(episodes)

    def value(w_ts, w_e) -> float:
        out = 0.0
        for weight, tensor, w_t in zip(weights, tensors, w_ts, strict=True):
            total = np.einsum("t,tek,e->k", w_t, tensor, w_e)
            out += weight * (scale * total[num] / total[den] if total[den] > 0 else np.nan)
        return out

    point = value([np.ones(t.shape[0]) for t in tensors], np.ones(n_e))
    draws = np.empty(n_boot)
    for b in range(n_boot):
        w_e = np.bincount(rng.integers(n_e, size=n_e), minlength=n_e).astype(float)
        w_ts = [np.bincount(rng.integers(t.shape[0], size=t.shape[0]),
                            minlength=t.shape[0]).astype(float) for t in tensors]
        draws[b] = value(w_ts, w_e)
    low, high = _quantiles(draws, (1.0 - level) / 2.0)
    return Estimate(float(point), low, high, sum(len(rows) for rows in sides))


def bootstrap_diff(records_a: Sequence, records_b: Sequence, metric: str, n_boot: int = 2000,
                   seed: int = 0, level: float = 0.95) -> Estimate:
    """metric(a) − metric(b) with the paired bootstrap of :func:`bootstrap_contrast`."""
    return bootstrap_contrast([records_a, records_b], [1.0, -1.0], metric, n_boot, seed, level)


def optimality_gap(learned: Sequence, optimum: Sequence, metric: str = "failure_pct",
                   n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> Estimate:
    """Learned minus exact optimum (MODEL §14) of ``metric`` (``failure_pct``, ``return`` =
    mean episode return, or any metric of :func:`bootstrap_contrast`), paired over the
    evaluation episodes both have (common random numbers), with the paired bootstrap interval
    (training seeds of the learned records resampled too). A failure gap > 0 and a return
    gap < 0 are the learner's distance from the optimum."""
    return bootstrap_diff(learned, optimum, metric, n_boot, seed, level)


def add_gap_columns(table: Sequence[dict], records: Sequence[dict], reference: dict[str, str],
                    by: Sequence[str] = ("method", "threshold"),
                    metrics: Sequence[str] = ("failure_pct", "return"),
                    n_boot: int = 2000) -> list[dict]:
    """The rows of a :func:`summary_table` with ``gap_<metric>``, ``gap_<metric>_low`` and
    ``gap_<metric>_high`` added: :func:`optimality_gap` of the row's records against those of
    ``reference[row method]`` with the same other ``by`` values (e.g. ``{"smart": "smart
    optimum"}``); NaN for methods without a reference or without common episodes."""
    if "method" not in by:
        raise ValueError(f"by must include 'method', got {by!r}")
    groups = group_by([r if isinstance(r, dict) else r.as_dict() for r in records], by)
    out = []
    for row in table:
        row = dict(row)
        key = tuple(row[k] for k in by)
        ref = reference.get(row["method"])
        ref_key = tuple(ref if k == "method" else row[k] for k in by)
        for metric in metrics:
            est = None
            if ref is not None and key in groups and ref_key in groups:
                common = ({r["episode_seed"] for r in groups[key]}
                          & {r["episode_seed"] for r in groups[ref_key]})
                if common:
                    est = optimality_gap(groups[key], groups[ref_key], metric, n_boot)
            row.update({f"gap_{metric}": est.value if est else np.nan,
                        f"gap_{metric}_low": est.low if est else np.nan,
                        f"gap_{metric}_high": est.high if est else np.nan})
        out.append(row)
    return out


# --------------------------------------------------------------------------- tables


def group_by(rows: Sequence[dict], by: Sequence[str]) -> dict[tuple, list[dict]]:
    """Rows grouped by the values of the ``by`` columns, in one pass, sorted by key: column by
    column, numbers by value before text, text alphabetically (so "blind" comes before "blind
    optimum")."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in by), []).append(r)

    def order(key: tuple) -> tuple:
        return tuple((0, float(v), "") if isinstance(v, int | float | np.number)
                     and not isinstance(v, bool) else (1, 0.0, str(v)) for v in key)

    return dict(sorted(groups.items(), key=lambda item: order(item[0])))


def summary_table(records: Sequence[dict], n_boot: int,
                  by: Sequence[str] = ("method", "threshold"),
                  extra: dict[str, Callable] | None = None) -> list[dict]:
    """Every metric of :data:`METRICS` (and of ``extra``) with its 95 % CI per group of ``by``:
    ``{metric, metric_low, metric_high}`` plus the group's training seeds and episodes."""
    metrics = {**METRICS, **(extra or {})}
    out = []
    for values, rows in group_by(records, by).items():
        row = {**dict(zip(by, values, strict=True)),
               "training_seeds": len({r["training_seed"] for r in rows}),
               "episodes": len({r["episode_seed"] for r in rows})}
        for name, fn in metrics.items():
            est = bootstrap_ci(rows, fn, n_boot=n_boot)
            row.update({name: est.value, f"{name}_low": est.low, f"{name}_high": est.high})
        out.append(row)
    return out


def fmt_ci(row: dict, metric: str, digits: int = 1, scale: float = 1.0) -> str:
    """``value [low, high]`` of a :func:`summary_table` row (``n/a`` when undefined)."""
    value, low, high = (row[metric] * scale, row[f"{metric}_low"] * scale,
                        row[f"{metric}_high"] * scale)
    if np.isnan(value):
        return "n/a"
    return f"{value:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


# --------------------------------------------------------------------------- many UAVs


def jain_index(values) -> float:
    """Jain's fairness index (Σx)² / (n Σx²) ∈ [1/n, 1]; 1 when all equal (all zero: 1)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("Jain's index of no values")
    if (x < 0).any():
        raise ValueError("Jain's index needs non-negative values")
    squares = float((x * x).sum())
    return 1.0 if squares == 0 else float(x.sum() ** 2 / (x.size * squares))


def episode_table(records: Sequence) -> list[dict]:
    """One row per episode (training seed, episode seed, eval): Jain's index of the agents'
    mean rates (``jain``), the agents' totals and the mean share of UAVs on mmWave."""
    rows = [r if isinstance(r, dict) else r.as_dict() for r in records]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r.get("training_seed"), r["episode_seed"], r.get("eval")), []
                          ).append(r)
    out = []
    for (tseed, eseed, ev), members in groups.items():
        out.append({"training_seed": tseed, "episode_seed": eseed, "eval": ev,
                    "n_uavs": len(members),
                    "jain": jain_index([m["mean_rate_bps"] for m in members]),
                    "failures": sum(m["failures"] for m in members),
                    "steps": sum(m["steps"] for m in members),
                    "switches": float(np.mean([m["switches"] for m in members])),
                    "arrived": float(np.mean([m["arrived"] for m in members])),
                    "mean_rate_bps": float(np.mean([m["mean_rate_bps"] for m in members])),
                    "time_share_mmwave": float(np.mean([m["time_share_mmwave"]
                                                        for m in members]))})
    return out


def cell_loads(steps: Sequence) -> list[dict]:
    """Time-sharing load per cell from step records: for each (DU, sector), the share of steps
    it serves anyone (``busy_share``) and the mean number of UAVs it time-shares among when busy
    (``mean_load``). Steps are (policy, episode seed, t) instants of the traced episodes."""
    rows = [r if isinstance(r, dict) else r.as_dict() for r in steps]
    if not rows:
        raise ValueError("no step records")
    instants: dict[tuple, dict[tuple, int]] = {}
    for r in rows:
        at = instants.setdefault((r["policy"], r.get("training_seed"), r["episode_seed"], r["t"]),
                                 {})
        cell = (int(r["serving_du"]), int(r["serving_sector"]))
        at[cell] = at.get(cell, 0) + 1
    cells = sorted({c for at in instants.values() for c in at})
    out = []
    for cell in cells:
        loads = [at[cell] for at in instants.values() if cell in at]
        out.append({"du": cell[0], "sector": cell[1],
                    "busy_share": len(loads) / len(instants),
                    "mean_load": float(np.mean(loads)), "max_load": int(max(loads))})
    return out
