"""The simulator core (no agents, no spaces): :class:`Simulator` and its band rules."""

from multiuav.sim.band_rules import BAND_RULES, BandRule, band_rule, register
from multiuav.sim.core import BAND_POLICIES, SimState, Simulator, StepResult
from multiuav.sim.lattice import MOVES, ActionCodec, Lattice, LinkTables
from multiuav.sim.problem import DecisionProblem

__all__ = ["BAND_POLICIES", "BAND_RULES", "MOVES", "ActionCodec", "BandRule", "DecisionProblem",
           "Lattice", "LinkTables", "SimState", "Simulator", "StepResult", "band_rule",
           "register"]
