"""The simulator core shared by every view (MODEL §7–§10)."""

from multiuav.sim.core import BAND_POLICIES, MOVES, SimState, Simulator, StepResult

__all__ = ["BAND_POLICIES", "MOVES", "SimState", "Simulator", "StepResult"]
