"""Reward terms (MODEL §10): unweighted, named, each ≤ 0; weights are RewardConfig fields.

r = time·F1 + rate·F2 + switch·F3 with the paper's λ = (0.1, 0.8, 0.1):

* ``time``   F1 = −1 per move, plus ``progress`` × (lattice steps of Manhattan progress towards
  the destination) when progress shaping is on (``RewardConfig.progress`` > 0; off by default);
* ``rate``   F2 = −min(R_TH^b / R, c_max): the normalised-rate cost (c_max = ``rate_cost_cap``;
  R = 0 costs c_max);
* ``switch`` F3 = −1 in a step with a band switch, so an episode's F3 sum is −N_s.

Changing a term here never touches the physics (and never invalidates a radio map).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from multiuav.config import RewardConfig

__all__ = ["REWARD_TERMS", "reward_terms", "weighted_reward"]

REWARD_TERMS: tuple[str, ...] = ("time", "rate", "switch")


def reward_terms(
    cfg: RewardConfig,
    acted: NDArray,
    progress_steps: NDArray,
    rate_bps: NDArray,
    threshold_bps: NDArray,
    switched: NDArray,
) -> NDArray:
    """(N, 3) terms F1, F2, F3 in the order of :data:`REWARD_TERMS` (0 for UAVs that did not act).

    Args:
        acted: (N,) UAVs that moved this step.  progress_steps: (N,) decrease of the Manhattan
        lattice distance to the destination.  rate_bps, threshold_bps: (N,) on the UAV's band.
        switched: (N,) band switch this step.
    """
    terms = np.empty((len(acted), 3))
    terms[:, 0] = -1.0 + cfg.progress * progress_steps if cfg.progress else -1.0
    # −R_TH / R capped at −c_max; R = 0 (or tiny) gives the cap without a division by zero.
    np.divide(np.minimum(threshold_bps, cfg.rate_cost_cap * rate_bps),
              -np.maximum(rate_bps, 1e-300), out=terms[:, 1])
    terms[:, 2] = switched
    terms[:, 2] *= -1.0
    terms *= acted[:, None]
    return terms


def weighted_reward(cfg: RewardConfig, terms: NDArray) -> NDArray:
    """(N,) reward from (N, 3) terms."""
    return terms @ np.array([cfg.time, cfg.rate, cfg.switch])
