"""The paper's claims (MODEL §12), one function per claim, judged on the evaluation records.

Each claim function takes the :class:`ClaimData` of a run and returns its :class:`Claim` (a list:
empty when the records it needs are missing; ``investigations`` gives one per variant).
:data:`CLAIMS` lists them in the order of ``claims.md``; adding a claim = one function + its
entry. The verdict rule is :data:`RULE`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from eval.metrics import Estimate, bootstrap_ci, bootstrap_contrast, bootstrap_diff, group_by
from multiuav.config import PAPER_THRESHOLDS
from multiuav.sim.band_rules import BLIND, OPTIMAL, SMART

__all__ = ["CLAIMS", "RULE", "Claim", "ClaimData", "claims"]


@dataclass(frozen=True)
class Claim:
    figure: str
    text: str
    verdict: str  # "holds", "does not hold", "mixed"
    evidence: str


@dataclass(frozen=True)
class ClaimData:
    """What the claims are measured on: the episode and step records (dicts of
    :mod:`eval.tasks`' CSVs, with ``method`` and ``threshold``), the thresholds in increasing
    order, the bootstrap size, and the names of the reference methods (``scripted_name(policy)``:
    the shortest path flown with a band rule; ``bound_method``; ``reference_methods``: every
    method that is not an investigated variant)."""

    episodes: list[dict]
    steps: list[dict]
    thresholds: Sequence[str]
    n_boot: int
    scripted_name: Callable[[str], str]
    bound_method: str
    reference_methods: frozenset[str]
    _grouped: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_grouped", group_by(self.episodes, ("method", "threshold")))

    def recs(self, method: str, threshold: str) -> list[dict]:
        """The episode records of one method at one threshold ([] when there are none)."""
        return self._grouped.get((method, threshold), [])


def _verdict_less(est: Estimate) -> str:
    """Verdict for 'a < b' from the CI of a − b."""
    if est.high < 0:
        return "holds"
    if est.low > 0:
        return "does not hold"
    return "mixed"


def _d(est: Estimate, unit: str = " points") -> str:
    return f"{est.value:+.1f}{unit} [{est.low:+.1f}, {est.high:+.1f}]"


def fig1a_rates(data: ClaimData) -> list[Claim]:
    """Fig. 1a: along every traced trajectory both rates drop suddenly; mmWave swings far above
    and below sub-6."""
    out: list[Claim] = []
    steps = data.steps
    # Fig. 1a: rates along every traced trajectory (each path on its own).
    paths: dict[tuple, list[dict]] = {}
    for s in steps:
        paths.setdefault((s["method"], s["threshold"], s.get("training_seed"),
                          s["episode_seed"], s["agent"]), []).append(s)
    if paths:
        def db(rows, band):
            return 10 * np.log10(np.maximum([r[f"rate_{band}_bps"] for r in rows], 1.0))

        change = {b: np.concatenate([np.diff(db(p, b)) for p in paths.values()])
                  for b in ("sub6", "mmwave")}
        ratio = np.concatenate([db(p, "mmwave") - db(p, "sub6") for p in paths.values()])
        drop = {b: float(np.percentile(change[b], 1)) for b in change}
        hi, lo = float(np.percentile(ratio, 99)), float(np.percentile(ratio, 1))
        parts = ["holds" if ok else "does not hold"
                 for ok in (drop["sub6"] <= -10, drop["mmwave"] <= -10, hi >= 10, lo <= -10)]
        verdict = _combine(parts)
        named = ", ".join(f"{name} {p}" for name, p in zip(
            ("sub-6 drops", "mmWave drops", "mmWave far higher", "mmWave far lower"), parts,
            strict=True))
        out.append(Claim(
            "Fig. 1a", "along one trajectory both rates drop suddenly; mmWave swings between far "
            "higher and far lower values than sub-6", verdict,
            f"{len(paths)} traced trajectories, {len(ratio)} steps. Sudden drops (1st percentile "
            f"of the step-to-step rate change; rule ≤ −10 dB): sub-6 {drop['sub6']:.1f} dB, "
            f"mmWave {drop['mmwave']:.1f} dB. mmWave / sub-6 rate (rule: 99th percentile ≥ "
            f"+10 dB and 1st ≤ −10 dB): 99th {hi:+.1f} dB, 1st {lo:+.1f} dB; mmWave below "
            f"sub-6 on {100 * float((ratio < 0).mean()):.0f} % of steps. Parts: {named}"))
    return out


def fig1b_single_band(data: ClaimData) -> list[Claim]:
    """Fig. 1b: with one band only, the % of failure steps grows with the threshold."""
    out: list[Claim] = []
    recs = data.recs
    thresholds = data.thresholds
    n_boot = data.n_boot
    # Fig. 1b: one band only, failures grow with the threshold.
    parts, evidence = [], []
    for band in ("sub6", "mmwave"):
        method = data.scripted_name(band)
        for a, b in itertools.pairwise(thresholds):
            ra, rb = recs(method, a), recs(method, b)
            if not ra or not rb:
                continue
            growth = bootstrap_diff(rb, ra, "failure_pct", n_boot=n_boot)
            if _thresholds_equal(band, a, b):
                evidence.append(f"{band} {a}→{b}: same threshold, {_d(growth)} (expected 0, "
                                "not a part)")
                continue
            parts.append(_verdict_less(_negate(growth)))
            evidence.append(f"{band} {a}→{b}: {_d(growth)} → {parts[-1]}")
    if parts:
        out.append(Claim("Fig. 1b", "with one band only and no switching, the % of steps in radio "
                         "failure grows with the threshold, at both bands", _combine(parts),
                         "change in % failures on the shortest path: " + "; ".join(evidence)))
    return out


def fig2a_smart_equals_blind_at_low(data: ClaimData) -> list[Claim]:
    """Fig. 2a: at the lowest threshold smart ≈ blind."""
    out: list[Claim] = []
    recs = data.recs
    t_lo = data.thresholds[0]
    n_boot = data.n_boot
    # Fig. 2a.
    if recs(SMART, t_lo) and recs(BLIND, t_lo):
        est = bootstrap_diff(recs(SMART, t_lo), recs(BLIND, t_lo), "failure_pct",
                             n_boot=n_boot)
        verdict = ("holds" if est.low >= -3 and est.high <= 3 else
                   "does not hold" if est.low > 3 or est.high < -3 else "mixed")
        out.append(Claim("Fig. 2a", f"at {t_lo} smart ≈ blind", verdict,
                         f"smart − blind at {t_lo}: {_d(est)} (≈: CI within ±3 points)"))
    return out


def fig2a_blind_grows_more(data: ClaimData) -> list[Claim]:
    """Fig. 2a: from the lowest to the highest threshold, blind's failures grow more than
    smart's."""
    out: list[Claim] = []
    recs = data.recs
    t_lo, t_hi = data.thresholds[0], data.thresholds[-1]
    n_boot = data.n_boot
    if all(recs(m, t) for m in (SMART, BLIND) for t in (t_lo, t_hi)):
        growth = {m: bootstrap_diff(recs(m, t_hi), recs(m, t_lo), "failure_pct", n_boot=n_boot)
                  for m in (SMART, BLIND)}
        # (smart_hi − smart_lo) − (blind_hi − blind_lo), the common episodes resampled jointly
        joint = bootstrap_contrast([recs(m, t) for m in (SMART, BLIND) for t in (t_hi, t_lo)],
                                   [1.0, -1.0, -1.0, 1.0], "failure_pct", n_boot=n_boot, seed=1)
        out.append(Claim(
            "Fig. 2a", f"as the threshold grows, blind's failures grow more than smart's "
            f"({t_lo}→{t_hi})", _verdict_less(joint),
            f"growth of % failures {t_lo}→{t_hi}: smart {_d(growth['smart'])}, blind "
            f"{_d(growth['blind'])}; smart's growth − blind's: {_d(joint)} (claimed < 0)"))
    return out


def fig2a_optimal_is_lowest(data: ClaimData) -> list[Claim]:
    """Fig. 2a: optimal fails least at every threshold (the bound for reference)."""
    out: list[Claim] = []
    recs = data.recs
    thresholds = data.thresholds
    n_boot = data.n_boot
    lower = []
    evidence = []
    for t in thresholds:
        for other in (SMART, BLIND):
            if recs(OPTIMAL, t) and recs(other, t):
                est = bootstrap_diff(recs(OPTIMAL, t), recs(other, t), "failure_pct",
                                     n_boot=n_boot)
                lower.append(_verdict_less(est))
                evidence.append(f"optimal − {other} at {t}: {_d(est)} → {lower[-1]}")
    bound = [f"{t} {bootstrap_ci(recs(data.bound_method, t), 'failure_pct', n_boot=n_boot)} %"
             for t in thresholds if recs(data.bound_method, t)]
    if lower and bound:
        evidence.append("for reference, the per-step best band on the shortest path fails in "
                        + ", ".join(bound))
    if lower:
        out.append(Claim("Fig. 2a", "optimal is the lower bound (fewest failures at every "
                         "threshold)", _combine(lower), "; ".join(evidence)))
    return out


def investigations(data: ClaimData) -> list[Claim]:
    """Investigations: each variant of smart completes its missions and fails less than blind."""
    out: list[Claim] = []
    recs = data.recs
    thresholds = data.thresholds
    n_boot = data.n_boot
    episodes = data.episodes
    # Investigations: variants of smart against blind (and against smart) at every threshold.
    variants = sorted({r["method"] for r in episodes} - set(data.reference_methods))
    for variant in variants:
        parts, evidence = [], []
        for t in thresholds:
            if recs(variant, t) and recs(BLIND, t) and recs(SMART, t):
                vs_blind = bootstrap_diff(recs(variant, t), recs(BLIND, t), "failure_pct",
                                          n_boot=n_boot)
                vs_smart = bootstrap_diff(recs(variant, t), recs(SMART, t), "failure_pct",
                                          n_boot=n_boot)
                arrival = bootstrap_ci(recs(variant, t), "arrival_rate", n_boot=n_boot)
                # Failing less by not flying to the destination is not a better band policy.
                parts.append(_verdict_less(vs_blind) if arrival.value >= 0.95
                             else "does not hold")
                evidence.append(f"{t}: arrival {arrival}, − blind {_d(vs_blind)}, − smart "
                                f"{_d(vs_smart)} → {parts[-1]}")
        if parts:
            out.append(Claim("investigation", f"{variant} completes its missions (≥ 95 % "
                             "arrival) and fails less than blind", _combine(parts),
                             "; ".join(evidence)))
    return out


def fig2b_smart_switches_less(data: ClaimData) -> list[Claim]:
    """Fig. 2b: at the highest threshold smart switches markedly less than blind."""
    out: list[Claim] = []
    recs = data.recs
    t_hi = data.thresholds[-1]
    n_boot = data.n_boot
    # Fig. 2b.
    if recs(SMART, t_hi) and recs(BLIND, t_hi):
        est = bootstrap_diff(recs(SMART, t_hi), recs(BLIND, t_hi), "switches", n_boot=n_boot)
        blind = bootstrap_ci(recs(BLIND, t_hi), "switches", n_boot=n_boot)
        smart = bootstrap_ci(recs(SMART, t_hi), "switches", n_boot=n_boot)
        out.append(Claim("Fig. 2b", f"at {t_hi} smart switches markedly less than blind",
                         _verdict_less(est),
                         f"switches per episode at {t_hi}: smart {smart}, blind {blind}; "
                         f"smart − blind {_d(est, '')}"))
    return out


#: Every claim, in the order of claims.md.
CLAIMS: tuple[Callable[[ClaimData], list[Claim]], ...] = (
    fig1a_rates, fig1b_single_band, fig2a_smart_equals_blind_at_low, fig2a_blind_grows_more,
    fig2a_optimal_is_lowest, investigations, fig2b_smart_switches_less,
)


def claims(data: ClaimData) -> list[Claim]:
    """Each claim of MODEL §12 measured on ``data``, with a verdict (rule: :data:`RULE`)."""
    return [claim for fn in CLAIMS for claim in fn(data)]


def _thresholds_equal(band: str, a: str, b: str) -> bool:
    table = {t.name: t for t in PAPER_THRESHOLDS}
    if a not in table or b not in table:
        return False
    attr = "sub6_bps" if band == "sub6" else "mmwave_bps"
    return getattr(table[a], attr) == getattr(table[b], attr)


def _negate(est: Estimate) -> Estimate:
    return Estimate(-est.value, -est.high, -est.low, est.n_episodes)


def _combine(parts: list[str]) -> str:
    """A composite claim's verdict from its parts' (see :data:`RULE`)."""
    if all(p == "holds" for p in parts):
        return "holds"
    if "holds" not in parts and "does not hold" in parts:
        return "does not hold"  # every resolved part goes the other way
    return "mixed"


#: How claims are judged (printed at the top of every claims.md).
RULE = (
    "A claimed order 'a < b' is tested on the paired difference a − b (the common evaluation "
    "episodes resampled jointly, each method's training seeds independently; 95 % bootstrap CI): "
    "a part **holds** when the CI lies on the claimed side of 0, **does not hold** when it lies on "
    "the other side, and is unresolved when it straddles 0. 'a ≈ b' holds when the CI lies "
    "within ±3 points of % failures and does not hold when it lies entirely outside that band. "
    "Fig. 1a is judged by the rules stated in its evidence (percentiles of rate changes in dB). "
    "A claim with several parts (thresholds, bands, opponents) **holds** when every part holds, "
    "**does not hold** when no part holds and at least one goes the other way, and is "
    "**mixed** otherwise: its parts disagree, or some are unresolved. Each part is listed in the "
    "evidence as 'numbers → verdict'."
)
