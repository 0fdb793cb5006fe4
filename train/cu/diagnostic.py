"""The CU learner's own rule without its network, and where its network fails to arrive.

The rule: every UAV takes the best action of the run's final targets
(:meth:`train.cu.model.CUModel.targets` on the saved map), all at once, on the exact model
(:func:`rule_plan`, ``smart``) or flown in the env (:func:`fly_rule`, either rule; the oracle's
band is random, so its rule has no exact plan) — the CU learner's analogue of the one-UAV
learner's ``plan_*`` columns.

Beside the network and :func:`multiuav.optimum.reactive_plan` (the same rule on the exact map
with the one-UAV continuation) it splits the learner's gap: network − rule is what the network's
fit loses, rule − reactive what the learned map loses. :func:`greedy_loops` looks at the UAVs
that the network does not bring home: the cycle their greedy path ends in, how far from the
destination, and how much worse the network's action is there than the targets' best
(``python -m train.cu.diagnostic RUN --episodes 100``).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import multiuav
from multiuav.envs.codec import ObservationCodec
from multiuav.fileio import atomic_write_text, cli_errors
from multiuav.optimum.joint_model import JointModel, JointPlan, make_plan
from multiuav.sim.problem import DecisionProblem
from train.cu.config import CUConfig
from train.cu.loop import CU_FEATURES
from train.cu.maps import cu_map
from train.cu.model import CUModel

__all__ = ["fly_rule", "greedy_loops", "load_rule", "loop_period", "rule_plan"]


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


def _codec(env) -> ObservationCodec:
    """The CU's load counts of ``env``'s fleet (:data:`train.cu.loop.CU_FEATURES`)."""
    return ObservationCodec(env.scenario, CU_FEATURES, 0, env.sim.links.serving_cell,
                            env.max_num_agents)


def _fly(env, codec: ObservationCodec, obs: dict, act) -> tuple[dict, list]:
    """Fly ``env`` from its reset (``obs``) to the episode's end, every flying UAV at once on
    ``act(obs, live, point, band, counts)`` → its actions: ``live`` the flying UAVs' indices,
    ``point``, ``band`` and ``counts`` (the cell loads the CU broadcasts) theirs. Returns each
    agent's last info and the steps as (live, point, band, counts, actions)."""
    lattice, agents = env.sim.lattice, env.possible_agents
    index = {a: u for u, a in enumerate(agents)}
    last, trace = {}, []
    while env.agents:
        live = np.array([index[a] for a in env.agents], dtype=np.intp)
        point = lattice.flat(env.state.pos)
        band = np.asarray(env.state.band, dtype=np.intp)
        flying = np.zeros(point.size, dtype=bool)
        flying[live] = True
        counts = codec.load_counts(point, band, flying)[live]
        actions = np.asarray(act(obs, live, point[live], band[live], counts))
        trace.append((live, point[live], band[live], counts, actions))
        obs, _, _, _, infos = env.step({agents[u]: int(a)
                                        for u, a in zip(live, actions, strict=True)})
        last.update(infos)
    return last, trace


def fly_rule(cu: CUModel, env, seeds) -> list[tuple[float, float, float]]:
    """Fly the rule of ``cu`` in ``env`` (a :func:`multiuav.parallel_env` of the run's scenario
    and fleet, any coupling) on each episode seed: every flying UAV takes the best action of
    the targets at its point, band and the cell loads of that step, all at once (for the
    oracle the env then picks the band). Where destinations vary, ``cu`` must plan for every
    episode's destinations (:func:`load_rule` with them). Returns per episode (failures, steps,
    UAVs arrived), summed over its UAVs."""
    lattice, codec = env.sim.lattice, _codec(env)
    index = {int(d): i for i, d in enumerate(cu.dest_points) if d >= 0}
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        which = None
        if cu.varying:
            dest = lattice.flat(env.state.dest)
            missing = sorted({int(d) for d in dest} - set(index))
            if missing:
                raise ValueError(f"episode {seed}: the CU model has no plan for destinations "
                                 f"{missing[:5]} (give load_rule the episodes' destinations)")
            which = np.array([index[int(d)] for d in dest], dtype=np.intp)

        def act(_obs, live, point, band, counts, which=which):
            return cu.targets(point, band, counts,
                              None if which is None else which[live]).argmax(axis=1)

        last, trace = _fly(env, codec, obs, act)
        failures = sum(float(i["n_failures"]) for i in last.values())
        arrived = sum(float(i["arrived"]) for i in last.values())
        out.append((failures, float(sum(step[0].size for step in trace)), arrived))
    return out


def loop_period(points, max_period: int = 8) -> int:
    """The period p ≤ ``max_period`` of the cycle a path ends in (its last 2p points repeat
    with period p), 0 if it ends in none. ``points``: the path's flat lattice points."""
    points = np.asarray(points).reshape(-1)
    for p in range(1, max_period + 1):
        if points.size >= 2 * p and (points[-p:] == points[-2 * p:-p]).all():
            return p
    return 0


def greedy_loops(run_dir: str | Path, seeds, coupling: str | None = None,
                 tail: int = 20) -> list[dict]:
    """Fly the run's network greedily (each UAV on its own observation, as evaluated) on each
    episode seed of its scenario and fleet (``coupling``: the run's, or another); for every
    UAV that does not arrive, one record over the last ``tail`` states of its path:

    ``episode_seed``, ``agent``; ``period`` (:func:`loop_period`: 2 for a back-and-forth);
    ``steps_to_dest`` (the fewest lattice steps, L1, to its destination over those states);
    ``points`` (distinct points); ``best_share`` (the share of those states on which the
    network's action is a best action of the run's targets, :func:`load_rule` planned for the
    episodes' destinations); ``gap`` (the mean of best target − the target of the network's
    action, in the reward's units; the network's error where it loops).
    """
    from train.envs import env_kwargs
    from train.policy import TrainedPolicy

    policy = TrainedPolicy.load(run_dir)
    kwargs = env_kwargs(policy.config)
    if coupling is not None:
        kwargs["network"] = {**kwargs.get("network", {}), "coupling": coupling}
    env = multiuav.parallel_env(**kwargs)
    lattice, agents, codec = env.sim.lattice, env.possible_agents, _codec(env)

    def act(obs, live, _point, _band, _counts):
        return policy.predict(np.stack([obs[agents[u]] for u in live]))[0]

    stuck = []  # (seed, agent, destination, points, bands, counts, actions) of the last states
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        dest = lattice.flat(env.state.dest)
        last, trace = _fly(env, codec, obs, act)
        for u, agent in enumerate(agents):
            if last[agent]["arrived"]:
                continue
            mine = [(step, int(np.flatnonzero(step[0] == u)[0]))
                    for step in trace if u in step[0]][-tail:]
            points, bands, counts, actions = (np.array([step[k][i] for step, i in mine])
                                              for k in (1, 2, 3, 4))
            stuck.append((int(seed), agent, int(dest[u]), points, bands, counts, actions))
    env.close()
    if not stuck:
        return []
    model = JointModel(env.scenario, "reward")
    cu = load_rule(run_dir, model, [s[2] for s in stuck] if env.sim.fixed_dest is None
                   else None)
    index = {int(d): i for i, d in enumerate(cu.dest_points)}
    out = []
    for seed, agent, d, points, bands, counts, actions in stuck:
        which = None if not cu.varying else np.full(points.size, index[d], dtype=np.intp)
        q = cu.targets(points, bands, counts.astype(np.int64), which)
        chosen = q[np.arange(points.size), actions]
        steps = np.abs(lattice.coords[points] - lattice.coords[d]).sum(axis=1)
        out.append({"episode_seed": seed, "agent": agent, "period": loop_period(points),
                    "steps_to_dest": int(steps.min()), "points": int(np.unique(points).size),
                    "best_share": float((chosen >= q.max(axis=1) - 1e-9).mean()),
                    "gap": float((q.max(axis=1) - chosen).mean())})
    return out


def summarise_loops(records: list[dict], near: int = 3) -> str:
    """Lines of text: how many UAVs did not arrive, the periods of their cycles, and, within
    ``near`` lattice steps of the destination and beyond, the median gap and the share of
    states on which the network's action is a best one."""
    if not records:
        return "every UAV arrived"
    periods = Counter(r["period"] for r in records)
    lines = [f"{len(records)} UAVs did not arrive; cycle periods (0: none) "
             + ", ".join(f"{p}: {c}" for p, c in sorted(periods.items()))]
    for name, group in ((f"within {near} steps of the destination",
                         [r for r in records if r["steps_to_dest"] <= near]),
                        (f"farther than {near} steps",
                         [r for r in records if r["steps_to_dest"] > near])):
        if group:
            lines.append(f"{name}: {len(group)}, gap of the network's action median "
                         f"{np.median([r['gap'] for r in group]):.2f}, a best action on "
                         f"{np.mean([r['best_share'] for r in group]):.0%} of the states")
    return "\n".join(lines)


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m train.cu.diagnostic",
        description="Where a CU run's network does not bring its UAVs home: fly it greedily "
                    "and, for every UAV that does not arrive, the cycle its path ends in and "
                    "the network's error against the run's targets there.")
    parser.add_argument("run", help="a finished train.cu run folder")
    parser.add_argument("--episodes", type=int, default=100,
                        help="evaluation episodes, seeds 2 000 000 + i (default 100)")
    parser.add_argument("--coupling", choices=("network_band", "full_buffer"), default=None,
                        help="fly under this coupling (default: the run's)")
    parser.add_argument("--out", default=None, help="write the records to this JSON file")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    try:
        records = greedy_loops(args.run, range(2_000_000, 2_000_000 + args.episodes),
                               args.coupling)
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    print(summarise_loops(records))
    if args.out:
        atomic_write_text(args.out, json.dumps(records, indent=1))
        print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
