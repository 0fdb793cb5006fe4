"""Exact optima of the one-UAV MDPs (MODEL §14): expected step costs, planners, policies.

* :mod:`multiuav.optimum.costs` — expected step costs per (band, lattice point) from the radio
  map and the fading (closed form + quadrature, error stated there);
* the planners on given cost arrays (``plan_smart``, ``plan_blind``, ``plan_oracle``) live in
  :mod:`multiuav.sim.planners`, called by each band rule's planning view
  (:mod:`multiuav.sim.band_rules`);
* :mod:`multiuav.optimum.solve` — :func:`solve` a scenario for a band policy and objective,
  cached on disk;
* :mod:`multiuav.optimum.policy` — :class:`OptimumPolicy`, to fly a solution in the env;
* :mod:`multiuav.optimum.exact_eval` — :func:`evaluate_table`, the exact expected metrics of
  any deterministic (position, band) smart policy over the whole start distribution, and
  :func:`policy_table` to tabulate a policy with ``predict`` (e.g. a trained Q-network);
* :mod:`multiuav.optimum.reference` — :func:`single_uav_reference`, the exact single-UAV
  optimum of each UAV from its own start to its own destination (scenarios without a fixed
  destination, e.g. ``paper-multi``);
* :mod:`multiuav.optimum.joint` — yardsticks for N UAVs (MODEL §15): :func:`evaluate_joint`
  (the exact expectations of a fixed joint plan in the coupled model), :func:`selfish_plan`
  (every UAV on its one-UAV optimum, together), :func:`coordinated_plan` (a joint plan on the
  team cost), :func:`reactive_plan` (each UAV on the cell loads it sees now, a diagnostic),
  :class:`JointPlanPolicy` to fly them.

>>> import multiuav
>>> from multiuav.optimum import OptimumPolicy, OPTIMUM_FEATURES, solve
>>> scenario = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
>>> optimum = solve(scenario, "smart", use_disk=False)
>>> env = multiuav.parallel_env(scenario, band_policy="smart",
...                             obs_features=OPTIMUM_FEATURES["smart"])
>>> obs, _ = env.reset(seed=0)
>>> actions, _ = OptimumPolicy(optimum).predict(obs["uav_0"])
>>> actions.shape
(1,)
"""

from multiuav.optimum.costs import StepCosts, step_costs
from multiuav.optimum.exact_eval import evaluate_table, policy_table
from multiuav.optimum.joint import (
    JointPlan,
    alone_expected,
    coordinated_plan,
    reactive_plan,
    selfish_plan,
)
from multiuav.optimum.joint_model import JointModel, JointPaths, evaluate_joint
from multiuav.optimum.joint_policy import JOINT_FEATURES, FixedEpisodes, JointPlanPolicy
from multiuav.optimum.policy import OPTIMUM_FEATURES, OptimumPolicy
from multiuav.optimum.reference import SingleUavReference, single_uav_reference
from multiuav.optimum.solve import OBJECTIVES, OPTIMUM_POLICIES, Optimum, get_step_costs, solve
from multiuav.sim.planners import (
    BlindSolution,
    OracleSolution,
    SmartSolution,
    plan_blind,
    plan_oracle,
    plan_smart,
)

__all__ = ["JOINT_FEATURES", "OBJECTIVES", "OPTIMUM_FEATURES", "OPTIMUM_POLICIES",
           "BlindSolution", "FixedEpisodes", "JointModel", "JointPaths", "JointPlan",
           "JointPlanPolicy", "Optimum", "OptimumPolicy", "OracleSolution", "SingleUavReference",
           "SmartSolution", "StepCosts", "alone_expected", "coordinated_plan", "evaluate_joint",
           "evaluate_table", "get_step_costs", "plan_blind", "plan_oracle", "plan_smart",
           "policy_table", "reactive_plan", "selfish_plan", "single_uav_reference", "solve",
           "step_costs"]
