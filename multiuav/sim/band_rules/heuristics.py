"""Band rules without a planning view: the highest rate, first fit, and the one-band rules."""

from __future__ import annotations

import numpy as np

from multiuav.config import BAND_NAMES
from multiuav.sim.band_rules.base import BandRule, other_band


class MaxRate(BandRule):
    """Each step the band with the higher instantaneous rate (ties keep the band)."""

    name = "max_rate"

    def after_link(self, rates_bps, band, threshold_bps, acted):
        uav = np.arange(len(band))
        return acted & (rates_bps[uav, other_band(band)] > rates_bps[uav, band])


class Sub6(BandRule):
    """Sub-6 only, never switching."""

    name = "sub6"
    fixed_band = BAND_NAMES.index("sub6")


class MmWave(BandRule):
    """mmWave only, never switching."""

    name = "mmwave"
    fixed_band = BAND_NAMES.index("mmwave")


class FirstFit(BandRule):
    """Keep the band while it meets its threshold, else take the other band if that one does
    (else keep). With one UAV along a given path it fails exactly when both bands are below
    their thresholds, the fewest failures any band rule can reach there, with few switches
    (``eval.tasks.bound_eval`` flies it on the shortest path). With N > 1 it is a heuristic:
    the rates depend on the other UAVs' bands."""

    name = "first_fit"

    def after_link(self, rates_bps, band, threshold_bps, acted):
        uav = np.arange(len(band))
        other = other_band(band)
        return acted & (rates_bps[uav, band] < threshold_bps[band]) \
            & (rates_bps[uav, other] >= threshold_bps[other])
