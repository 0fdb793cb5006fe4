"""The CU learner's own rule without its network: every UAV takes the best action of the run's
final targets (:meth:`train.cu.model.CUModel.targets` on the saved map), all at once, on the
exact model (:func:`rule_plan`, ``smart``) or flown in the env (:func:`fly_rule`, either rule;
the oracle's band is random, so its rule has no exact plan) — the CU learner's analogue of the
one-UAV learner's ``plan_*`` columns.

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

__all__ = ["fly_rule", "load_rule", "rule_plan"]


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


def fly_rule(cu: CUModel, env, seeds) -> list[tuple[float, float, float]]:
    """Fly the rule of ``cu`` in ``env`` (a :func:`multiuav.parallel_env` of the run's scenario
    and fleet, any coupling) on each episode seed: every flying UAV takes the best action of
    the targets at its point, band and the cell loads of that step, all at once (for the
    oracle the env then picks the band). Where destinations vary, ``cu`` must plan for every
    episode's destinations (:func:`load_rule` with them). Returns per episode (failures, steps,
    UAVs arrived), summed over its UAVs."""
    lattice = env.sim.lattice
    codec = ObservationCodec(env.scenario, CU_FEATURES, 0, env.sim.links.serving_cell,
                             env.max_num_agents)
    index = {int(d): i for i, d in enumerate(cu.dest_points) if d >= 0}
    out = []
    for seed in seeds:
        env.reset(seed=int(seed))
        state = env.state
        which = None
        if cu.varying:
            dest = lattice.flat(state.dest)
            missing = sorted({int(d) for d in dest} - set(index))
            if missing:
                raise ValueError(f"episode {seed}: the CU model has no plan for destinations "
                                 f"{missing[:5]} (give load_rule the episodes' destinations)")
            which = np.array([index[int(d)] for d in dest], dtype=np.intp)
        last, steps = {}, 0
        while env.agents:
            live = [env.possible_agents.index(a) for a in env.agents]
            point, band = lattice.flat(state.pos), np.asarray(state.band, dtype=np.intp)
            flying = np.zeros(point.size, dtype=bool)
            flying[live] = True
            counts = codec.load_counts(point, band, flying)[live]
            q = cu.targets(point[live], band[live], counts,
                           None if which is None else which[live])
            actions = q.argmax(axis=1)
            _, _, _, _, infos = env.step({env.possible_agents[u]: int(a)
                                          for u, a in zip(live, actions, strict=True)})
            last.update(infos)
            steps += len(live)
            state = env.state
        failures = sum(float(i["n_failures"]) for i in last.values())
        arrived = sum(float(i["arrived"]) for i in last.values())
        out.append((failures, float(steps), arrived))
    return out
