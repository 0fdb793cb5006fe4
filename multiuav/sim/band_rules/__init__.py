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

Each rule also carries its planning view (:mod:`multiuav.sim.band_rules.base`): its model
state, expected-cost form, planner and exact step outcomes, which the exact optima, their
exact evaluation and the model-based learner read. One file per rule: ``smart.py``,
``blind.py``, ``optimal.py``, ``heuristics.py`` (no planning view).

Adding a rule = one file with one subclass of :class:`BandRule`, registered with
:func:`register` (see ``tests/sim/test_band_rules.py`` for a toy rule flown end to end, and a
toy plannable rule solved, evaluated exactly and learned).
"""

from __future__ import annotations

from multiuav.sim.band_rules.base import (
    FAILURE_SWITCH_COST,
    FAILURE_TRAVEL_COST,
    OBJECTIVES,
    BandRule,
    ExpectedCosts,
    PlanObjective,
    PlanSolution,
    StepOutcomes,
    after_link_outcomes,
    other_band,
    plan_objective,
    rate_cost,
    switch_band,
)
from multiuav.sim.band_rules.blind import Blind
from multiuav.sim.band_rules.heuristics import FirstFit, MaxRate, MmWave, Sub6
from multiuav.sim.band_rules.optimal import Optimal, oracle_band
from multiuav.sim.band_rules.smart import Smart

__all__ = [
    "BAND_RULES",
    "BLIND",
    "FAILURE_SWITCH_COST",
    "FAILURE_TRAVEL_COST",
    "OBJECTIVES",
    "OPTIMAL",
    "PAPER_POLICIES",
    "SMART",
    "BandRule",
    "ExpectedCosts",
    "PlanObjective",
    "PlanSolution",
    "StepOutcomes",
    "after_link_outcomes",
    "band_rule",
    "check_plannable",
    "oracle_band",
    "other_band",
    "plan_objective",
    "plannable_rules",
    "rate_cost",
    "register",
    "switch_band",
]

#: The paper's three band policies (the learned switch, the reactive baseline, the oracle), by
#: name: the methods whose claims the evaluation judges.
SMART, BLIND, OPTIMAL = PAPER_POLICIES = ("smart", "blind", "optimal")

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


def check_plannable(name: str) -> BandRule:
    """The rule registered as ``name`` if it has a planning view; ValueError otherwise."""
    rule = BAND_RULES.get(name) if isinstance(name, str) else None
    if rule is None or not rule.plannable:
        raise ValueError(f"policy must be one of {plannable_rules()} (the band rules with a "
                         f"planning view), got {name!r}")
    return rule()


def plannable_rules() -> tuple[str, ...]:
    """The registered rules with a planning view (exact optimum, model-based learning)."""
    return tuple(name for name, cls in BAND_RULES.items() if cls.plannable)


for _rule in (Smart, Blind, Optimal, MaxRate, Sub6, MmWave, FirstFit):
    register(_rule)
