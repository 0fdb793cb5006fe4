"""Reward terms (MODEL §10): unweighted and named; weights are RewardConfig fields.

r = time·F1 + rate·F2 + switch·F3 + progress·F4 + arrival·F5, with the paper's
λ = (0.1, 0.8, 0.1) and progress = arrival = 0 (off) by default:

* ``time``     F1 = −1 per move (≤ 0);
* ``rate``     F2 = −min(R_TH^b / R, c_max), the normalised-rate cost (c_max =
  ``rate_cost_cap``; R = 0 costs c_max) (≤ 0);
* ``switch``   F3 = −1 in a step with a band switch, so an episode's F3 sum is −N_s (≤ 0);
* ``progress`` F4 = decrease of the Manhattan lattice distance to the destination this step
  (+1 towards, −1 away, 0 blocked or vertical mismatch). Potential-based shaping (Ng et al.,
  ICML 1999) with Φ = −distance: over an episode it sums to d(start) − d(end), the same constant
  for every trajectory that arrives from a given start, so with γ = 1 it leaves the paper's
  objective over arriving trajectories unchanged while making arrival learnable (MODEL §10
  "optionally with progress shaping"; used by the training configs, see ``train/``);
* ``arrival``  F5 = +1 in the step that reaches the destination. The paper's problem has the
  hard constraint q_K = q_F; F5 is its penalty method: every arriving trajectory gets the same
  constant, so the ranking of feasible (arriving) trajectories is the paper's, while stopping
  short is made worse (used by the training configs, see ``train/``).

Changing a term here never touches the physics (and never invalidates a radio map).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import RewardConfig

__all__ = ["PAPER_TERMS", "REWARD_TERMS", "paper_weights", "rate_cost", "reward_terms",
           "reward_weights"]

#: The reward terms by name, in the order of the terms' axis (``StepResult.terms``, the info
#: keys ``reward_<term>``); each is also the name of its weight's field of RewardConfig.
REWARD_TERMS: tuple[str, ...] = ("time", "rate", "switch", "progress", "arrival")
_COLUMN = {term: j for j, term in enumerate(REWARD_TERMS)}  # name -> column of the terms
#: The terms of the paper's objective (MODEL §10); ``progress`` and ``arrival`` are training aids.
PAPER_TERMS: tuple[str, ...] = ("time", "rate", "switch")


def rate_cost(rate_bps: NDArray, threshold_bps: NDArray, cap: float, out: NDArray | None = None
              ) -> NDArray:
    """The normalised-rate cost min(R_TH / R, c_max) ≥ 0 of a step (F2 = −this; c_max =
    ``rate_cost_cap``); R = 0 (or tiny) costs c_max without a division by zero."""
    return np.divide(np.minimum(threshold_bps, cap * rate_bps), np.maximum(rate_bps, 1e-300),
                     out=out)


def reward_weights(cfg: RewardConfig) -> NDArray:
    """(len(REWARD_TERMS),) weights in the order of :data:`REWARD_TERMS`."""
    return np.array([getattr(cfg, term) for term in REWARD_TERMS])


def paper_weights(cfg: RewardConfig) -> dict[str, float]:
    """The weights of :data:`PAPER_TERMS` (λ1, λ2, λ3): the paper's return of an episode is
    Σ_t Σ_term weight · F_term, comparable across methods whatever shaping they trained with."""
    return {term: float(getattr(cfg, term)) for term in PAPER_TERMS}


def reward_terms(
    cfg: RewardConfig,
    acted: NDArray,
    progress_steps: NDArray | float,
    rate_bps: NDArray,
    threshold_bps: NDArray,
    switched: NDArray,
    arrived: NDArray,
) -> NDArray:
    """(N, len(REWARD_TERMS)) terms F1..F5 in the order of :data:`REWARD_TERMS` (0 for UAVs
    that did not act).

    Args:
        acted: (N,) UAVs that moved this step.  progress_steps: (N,) decrease of the Manhattan
        lattice distance to the destination (or 0.0 when shaping is off).  rate_bps,
        threshold_bps: (N,) on the UAV's band.  switched: (N,) band switch this step.
        arrived: (N,) reached the destination this step.
    """
    col = _COLUMN
    terms = np.empty((len(acted), len(REWARD_TERMS)))
    terms[:, col["time"]] = -1.0
    rate = rate_cost(rate_bps, threshold_bps, cfg.rate_cost_cap, out=terms[:, col["rate"]])
    np.negative(rate, out=rate)
    np.multiply(switched, -1.0, out=terms[:, col["switch"]])
    terms[:, col["progress"]] = progress_steps
    terms[:, col["arrival"]] = arrived
    np.multiply(terms, acted[:, None], out=terms)
    return terms
