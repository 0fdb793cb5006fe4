"""Band rules: how each band policy picks the band a UAV transmits on (MODEL §10, A14).

A band rule is one small class; the simulator, the action codec, the env's default observation
and its reset options ask the rule instead of branching on policy names. A rule acts at two
points of the step (MODEL §10 order):

1. :meth:`BandRule.before_move`: the switch applied before the move (``smart``: the agent's
   switch request; ``blind``: the switch pending since last step's failure);
2. :meth:`BandRule.after_link`: once the links at the new positions are known, the UAVs that
   change band for this step (``optimal``: the failure-aware oracle; ``max_rate``: the band
   with the higher rate; ``first_fit``: the other band when only it meets its threshold);

and, after the failure is known, :meth:`BandRule.pending_after` sets the switch pending for the
next step. Class attributes say what the agent sees and does: ``switch_actions`` (1: the
action is the move only; 2: move × keep / switch), ``observes_band`` (the paper's state holds
the band) and ``fixed_band`` (a one-band rule: the initial band, never left).

Adding a rule = one subclass decorated with :func:`register` (see
``tests/sim/test_band_rules.py`` for a toy rule flown end to end).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from multiuav.config import BAND_NAMES, N_BANDS, Scenario

__all__ = ["BAND_RULES", "BandRule", "band_rule", "oracle_band", "other_band", "register",
           "switch_band"]


# The only band arithmetic of the simulator: with two bands (indices 0, 1) a switch toggles.
if N_BANDS != 2:
    raise RuntimeError(f"band switches are defined for two bands, not {N_BANDS}")


def other_band(band: NDArray) -> NDArray:
    """The band a switch leads to (the model has two bands: sub-6 <-> mmWave)."""
    return 1 - band


def switch_band(band: NDArray, switched: NDArray) -> NDArray:
    """(S,) the band after switching the UAVs where ``switched`` (S,) bool is set (a toggle of
    the band index, the hot path's one XOR)."""
    return band ^ switched


def oracle_band(rates_bps: NDArray, band: NDArray, threshold_bps: NDArray,
                acted: NDArray) -> NDArray:
    """The ``optimal`` policy's band (MODEL §10, A14): the failure-aware oracle.

    Keep the current band if its rate meets its threshold, else take the other band if that one
    meets its threshold, else the band with the higher R / R_TH (a tie keeps the current band).

    Args:
        rates_bps: (N, 2) each UAV's instantaneous rate on each band at its new position, the
            other UAVs' bands held fixed (``LinkEvaluation.rate_bps``).
        band: (N,) current band (0 sub-6, 1 mmWave).  threshold_bps: (2,) R_TH per band.
        acted: (N,) bool, UAVs that moved this step (the others keep their band).
    Returns:
        (N,) int, the band each UAV transmits on this step.
    """
    uav = np.arange(len(band))
    other = other_band(band)
    r_cur, r_oth = rates_bps[uav, band], rates_bps[uav, other]
    t_cur, t_oth = threshold_bps[band], threshold_bps[other]
    # R_o / T_o > R_b / T_b, cross-multiplied (thresholds are > 0) so R = 0 needs no division.
    switch = acted & (r_cur < t_cur) & ((r_oth >= t_oth) | (r_oth * t_cur > r_cur * t_oth))
    return np.where(switch, other, band)


class BandRule:
    """A band policy (the base rule never switches). Arrays are indexed by UAV slot (S,)."""

    name: ClassVar[str]
    #: 2: the agent's action also says keep / switch (Discrete(12)); 1: the move only.
    switch_actions: ClassVar[int] = 1
    #: the paper's state of this policy holds the band (the default observation adds it).
    observes_band: ClassVar[bool] = False
    #: a one-band rule: the band index it starts on and never leaves (None: any band).
    fixed_band: ClassVar[int | None] = None

    def initial_band(self, scenario: Scenario) -> int:
        """The band index every UAV starts on (reset options may override it)."""
        if self.fixed_band is not None:
            return self.fixed_band
        return BAND_NAMES.index(scenario.episode.initial_band)

    def before_move(self, acted: NDArray, switch: NDArray | None,
                    pending: NDArray) -> NDArray | None:
        """(S,) bool, the UAVs that switch band before moving, or None (nobody).

        ``acted``: flying UAVs; ``switch``: the agents' switch requests (or None);
        ``pending``: the switches pending from the last step (:meth:`pending_after`)."""
        return None

    def after_link(self, rates_bps: NDArray, band: NDArray, threshold_bps: NDArray,
                   acted: NDArray) -> NDArray | None:
        """(S,) bool, the UAVs that change band once the links at the new positions are known
        (``rates_bps`` (S, 2), the others' bands held fixed), or None (nobody)."""
        return None

    def pending_after(self, failure: NDArray, pending: NDArray) -> NDArray:
        """The switches pending for the next step, given this step's ``failure`` (S,) bool."""
        return pending


#: Every band rule by policy name, in registration order (the built-in six first).
BAND_RULES: dict[str, type[BandRule]] = {}


def register(cls: type[BandRule]) -> type[BandRule]:
    """Class decorator: make ``cls`` available as ``band_policy=cls.name``."""
    if not (isinstance(cls, type) and issubclass(cls, BandRule)):
        raise TypeError(f"a band rule must subclass BandRule, got {cls!r}")
    if cls.switch_actions not in (1, 2):
        raise ValueError(f"band rule {cls.name!r}: switch_actions must be 1 or 2, "
                         f"got {cls.switch_actions!r}")
    BAND_RULES[cls.name] = cls
    return cls


def band_rule(name: str) -> BandRule:
    """A new instance of the rule registered as ``name``; ValueError if none is."""
    cls = BAND_RULES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"band_policy must be one of {tuple(BAND_RULES)}, got {name!r}")
    return cls()


@register
class Smart(BandRule):
    """The agent chooses the move and whether to switch band first (the paper's method)."""

    name = "smart"
    switch_actions = 2
    observes_band = True

    def before_move(self, acted, switch, pending):
        return None if switch is None else acted & switch


@register
class Blind(BandRule):
    """Switch band for the next step after a failure (the paper's reactive baseline)."""

    name = "blind"

    def before_move(self, acted, switch, pending):
        return acted & pending

    def pending_after(self, failure, pending):
        return failure


@register
class Optimal(BandRule):
    """The failure-aware oracle of :func:`oracle_band`, on the links at the new position."""

    name = "optimal"

    def after_link(self, rates_bps, band, threshold_bps, acted):
        return oracle_band(rates_bps, band, threshold_bps, acted) != band


@register
class MaxRate(BandRule):
    """Each step the band with the higher instantaneous rate (ties keep the band)."""

    name = "max_rate"

    def after_link(self, rates_bps, band, threshold_bps, acted):
        uav = np.arange(len(band))
        return acted & (rates_bps[uav, other_band(band)] > rates_bps[uav, band])


@register
class Sub6(BandRule):
    """Sub-6 only, never switching."""

    name = "sub6"
    fixed_band = BAND_NAMES.index("sub6")


@register
class MmWave(BandRule):
    """mmWave only, never switching."""

    name = "mmwave"
    fixed_band = BAND_NAMES.index("mmwave")


@register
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
