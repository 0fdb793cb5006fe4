"""The CU learner's own rule without its network: every UAV takes the best action of the run's
final targets (:meth:`train.cu.model.CUModel.targets` on the saved map), all at once, on the
exact model — the CU learner's analogue of the one-UAV learner's ``plan_*`` columns.

Beside the network and :func:`multiuav.optimum.reactive_plan` (the same rule on the exact map
with the one-UAV continuation) it splits the learner's gap: network − rule is what the network's
fit loses, rule − reactive what the learned map loses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from multiuav.envs.codec import ObservationCodec
from multiuav.optimum.joint_model import JointModel, JointPlan, make_plan
from multiuav.sim.problem import DecisionProblem
from train.cu.config import CUConfig
from train.cu.loop import CU_FEATURES
from train.cu.maps import cu_map
from train.cu.model import CUModel

__all__ = ["load_rule", "rule_plan"]


def load_rule(run_dir: str | Path, model: JointModel, destinations=None) -> CUModel:
    """The run's :class:`CUModel` replanned on its saved map (``radio_map_estimate.npz``),
    for the scenario of ``model`` (its coupling may differ from the run's); ``destinations``
    (flat lattice points) where the scenario draws one per UAV: the rule plans for those (an
    episode's), not for the run's training destinations."""
    run_dir = Path(run_dir)
    config = CUConfig.from_dict(json.loads((run_dir / "cu.json").read_text()))
    tc = config.train_config()
    n, rule = tc.n_uavs, tc.band_policy
    sc = model.scenario
    try:
        maps = cu_map(rule, sc.area.shape, sc.reward.rate_cost_cap, n)
        maps.load_arrays(np.load(run_dir / "radio_map_estimate.npz"))
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{run_dir / 'radio_map_estimate.npz'}: not a CU map of this "
                         f"scenario and fleet ({exc})") from None
    problem = model.problem if model.problem.rule.name == rule else DecisionProblem(
        sc, rule, model.problem.dest_point)
    cu = CUModel(problem, config, sc.reward, model.links.serving_cell,
                 None if destinations is None else np.unique(np.asarray(destinations)))
    cu.replan(maps)
    return cu


def rule_plan(model: JointModel, cu: CUModel, start: np.ndarray, dest=None) -> JointPlan:
    """The joint paths of the rule from flat ``start`` (N,) to flat ``dest`` (N,) (default:
    the problem's fixed destination; each one of ``cu``'s destinations), evaluated exactly in
    ``model`` (deterministic: smart decisions on points and bands)."""
    if not cu.smart:
        raise ValueError("the CU rule without its network is flown exactly for smart only: "
                         "the oracle's band is random (fly it through the env instead)")
    codec = ObservationCodec(model.scenario, CU_FEATURES, 0, model.links.serving_cell, start.size)
    if dest is None:
        dest = np.full(start.size, int(model.problem.dest_point))
        which = None
    else:
        dest = np.asarray(dest, dtype=np.intp).reshape(-1)
        index = {int(d): i for i, d in enumerate(cu.dest_points)}
        which = np.array([index.get(int(d), -1) for d in dest], dtype=np.intp)
        if dest.size != start.size or (which < 0).any():
            raise ValueError("rule_plan needs one destination per start, each one the CU "
                             "model plans for")
    p = start.astype(np.intp).copy()
    b = np.full(p.size, model.initial_band, dtype=np.intp)
    flying = p != dest
    pts, bds = [p.copy()], [b.copy()]
    for _ in range(model.max_moves):
        if not flying.any():
            break
        counts = codec.load_counts(p, b, flying)
        move, switch = model.problem.actions.decode(cu.targets(p, b, counts, which).argmax(1))
        p = np.where(flying, model.lattice.next_point[p, move], p)
        b = np.where(flying & switch, 1 - b, b)
        flying &= p != dest
        pts.append(p.copy())
        bds.append(b.copy())
    return make_plan(model, "smart", start, dest, np.array(pts).T,
                     np.array(bds).T, {"method": "cu rule"})
