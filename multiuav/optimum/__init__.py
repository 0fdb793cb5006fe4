"""Exact optima of the one-UAV MDPs (MODEL §14): expected step costs, planners, policies.

* :mod:`multiuav.optimum.planners` — generic planners on given cost arrays
  (``plan_smart``, ``plan_blind``, ``plan_oracle``).
"""

from multiuav.optimum.planners import (
    BlindSolution,
    OracleSolution,
    SmartSolution,
    plan_blind,
    plan_oracle,
    plan_smart,
)

__all__ = ["BlindSolution", "OracleSolution", "SmartSolution", "plan_blind", "plan_oracle",
           "plan_smart"]
