"""The exact joint optimum of two UAVs (``smart`` band rule) on a lattice small enough to
enumerate, by backward dynamic programming over the joint state (MODEL §8, §10, §14).

Lattice (:func:`joint_scenario`, overrides :data:`JOINT_OVERRIDES` of the ``tiny`` preset):
``area.step_m`` = 50 m at the single height 100 m (``h_min_m`` = ``h_max_m`` = 100: the
heights must be multiples of the pitch, and 100 m lies in the paper's 60–120 m band), so
x, y ∈ {0, 50, …, 400}: a 9 × 9 × 1 lattice of P = 81 points. Destination (300, 300, 100)
(``tiny``'s (320, 320, 70) moved onto the coarser lattice), starts at a horizontal Manhattan
distance of 300–550 m (6–11 moves): 37 start points, 666 unordered start pairs. Fading off
(every step's rate is deterministic), K = 20 moves, coupling ``network_band`` or
``full_buffer`` (the argument). Both UAVs fly to the scenario's fixed destination and start
on the scenario's initial band.

Joint state (t, p1, b1, p2, b2, done1, done2). Each step each flying UAV takes one of the 12
smart actions (move = a mod 6, switch = a div 6, the switch applied before the move). A UAV
that has arrived leaves U: it neither transmits nor costs. The team cost of a step is the sum
over the UAVs flying at its start of the objective's step cost at their new positions and
bands:

``failures``: 1{R < R_TH^b} + :data:`~multiuav.optimum.solve.FAILURE_TRAVEL_COST` per move +
    :data:`~multiuav.optimum.solve.FAILURE_SWITCH_COST` per switch;
``reward``: λ1 + λ2 · min(R_TH^b / R, c_max) + λ3 · [switch] (the scenario's reward weights;
    the env's reward is minus this when the progress and arrival weights are 0).

R is the coupled rate of MODEL §8 of the step's UAVs (both at their new points and bands, or
one alone: τ = 1, every cell active), computed by :func:`multiuav.sim.coupling.evaluate` on
the simulator's :class:`~multiuav.sim.problem.LinkTables` — the code the env steps with. With
fading off the (2P)² = 26 244 two-UAV configurations and the 2P = 162 one-UAV ones are
time-invariant and tabulated once (:func:`joint_tables`).

Truncation: a UAV not arrived after K moves adds :data:`TRUNCATION_PENALTY` (1e3) to the team
cost (larger than any K-step path's cost, so arrival within K is enforced wherever possible;
from every start pair of the region both UAVs can arrive, so the optimal values carry no
penalty). This matches the K-capped one-UAV optimum of :func:`multiuav.optimum.solve.solve`.

Backward DP over k = moves left (0..K), vectorised over all joint states: the two UAVs'
minimisations are done in turn (min over UAV 2's 12 actions, then UAV 1's), 2 × (2P)² × 12
per layer. Ties between joint actions go to the lowest index a1 · 12 + a2.

Also here, on the same tables: :func:`path_costs` (the team cost of any joint paths in this
model), :func:`brute_force_2uav` (exhaustive search over all joint action sequences of a short
horizon, with its own per-configuration link evaluation: the DP's check), :func:`alone_paths`
(each UAV's one-UAV optimum) and plain best response (:func:`best_response_step`,
:func:`best_response_2uav`: each UAV in turn takes its time-indexed best path given the
other's, on its own or on the team cost). The gap report of the approximate planners is
``python -m eval.joint_gap``.

>>> from multiuav.optimum.joint_exact import joint_optimum_2uav, joint_scenario
>>> opt = joint_optimum_2uav(joint_scenario("full_buffer"), "failures")
>>> opt.pairs.shape, opt.value.shape
((666, 2), (666,))
>>> path = opt.path(0)
>>> path.points.shape, path.bands.shape
((2, 21), (2, 21))
>>> bool(abs(path.cost - opt.value[0]) < 1e-9)
True
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.optimum.joint_model import SMART_ACTIONS
from multiuav.optimum.solve import FAILURE_SWITCH_COST, FAILURE_TRAVEL_COST
from multiuav.scenarios import get_scenario
from multiuav.sim.core import Simulator
from multiuav.sim.coupling import evaluate

__all__ = [
    "JOINT_OBJECTIVES",
    "JOINT_OVERRIDES",
    "TRUNCATION_PENALTY",
    "JointOptimum",
    "JointPath",
    "JointTables",
    "brute_force_2uav",
    "joint_optimum_2uav",
    "joint_scenario",
    "joint_tables",
    "path_costs",
]


#: Overrides of the ``tiny`` preset that give the 9 × 9 × 1 lattice (module docstring).
JOINT_OVERRIDES: dict = {
    "area": {"step_m": 50.0, "h_min_m": 100.0, "h_max_m": 100.0},
    "episode": {"max_moves": 20, "destination_m": (300.0, 300.0, 100.0),
                "start_min_manhattan_m": 300.0, "start_max_manhattan_m": 550.0},
    "channel": {"fading": False},
}
#: Team-cost penalty per UAV not arrived after K moves.
TRUNCATION_PENALTY = 1e3
JOINT_OBJECTIVES = ("failures", "reward")
N_ACTIONS = 12


def joint_scenario(coupling: str = "network_band", overrides: dict | None = None) -> Scenario:
    """The ``tiny`` preset with :data:`JOINT_OVERRIDES`, ``network.coupling`` = ``coupling``,
    then ``overrides`` (nested, e.g. ``{"episode": {"max_moves": 3}}``)."""
    base = get_scenario("tiny", JOINT_OVERRIDES)
    return get_scenario(base, {"network": {"coupling": coupling}, **(overrides or {})})


@dataclass(frozen=True, eq=False)
class JointTables:
    """Step costs of one scenario and objective for two UAVs, per configuration.

    A configuration is c = b · P + p (band b, flat lattice point p; 2P of them).
    ``next_config`` (2P, 12): the configuration after each smart action (blocked moves stay);
    ``switch`` (12,) bool; ``move_cost``, ``switch_cost``: the per-move and per-switch costs of
    the objective; ``lone_rate`` (2P,) bit/s and ``lone_cost`` (2P,): the rate and the rate
    part of the step cost of a UAV flying alone (τ = 1, a = 1); ``pair_rate`` (2, 2P, 2P)
    bit/s and ``pair_cost`` (2, 2P, 2P): the same for UAV u ∈ {0, 1} when both fly, indexed
    [u, c of UAV 0, c of UAV 1]; ``dest`` flat destination; ``initial_band``; ``max_moves``
    K; ``penalty`` per UAV not arrived at K; ``starts`` (37,) flat start points of the region.
    """

    scenario: Scenario
    objective: str
    n_points: int
    dest: int
    initial_band: int
    max_moves: int
    next_config: NDArray
    switch: NDArray
    move_cost: float
    switch_cost: float
    lone_rate: NDArray
    lone_cost: NDArray
    pair_rate: NDArray
    pair_cost: NDArray
    penalty: float
    starts: NDArray
    serving_cell: NDArray  # (2P,) the cell serving configuration c on its band

    @property
    def n_configs(self) -> int:
        return 2 * self.n_points

    def config(self, point, band) -> NDArray:
        """Configuration index of flat point(s) and band(s)."""
        return np.asarray(band) * self.n_points + np.asarray(point)

    def at_dest(self) -> NDArray:
        """(2P,) bool: the configuration's point is the destination."""
        return np.arange(self.n_configs) % self.n_points == self.dest


def _rate_cost(rate: NDArray, band: NDArray, scenario: Scenario, threshold: NDArray,
               objective: str) -> NDArray:
    """Rate part of the step cost (the env's terms: ``multiuav.sim.reward.reward_terms``)."""
    thr = threshold[band]
    if objective == "failures":
        return (rate < thr).astype(float)
    cap = scenario.reward.rate_cost_cap
    return scenario.reward.rate * (np.minimum(thr, cap * rate) / np.maximum(rate, 1e-300))


def _check(scenario: Scenario, objective: str) -> None:
    if objective not in JOINT_OBJECTIVES:
        raise ValueError(f"objective must be one of {JOINT_OBJECTIVES}, got {objective!r}")
    if scenario.channel.fading:
        raise ValueError("the joint DP needs deterministic rates: channel.fading = False")
    if any(b.beam == "steered" for b in scenario.bands):
        raise NotImplementedError("the joint DP tabulates fixed beams only")
    if scenario.episode.destination_m is None:
        raise ValueError("the joint DP needs a fixed destination (episode.destination_m)")


def joint_tables(scenario: Scenario, objective: str = "failures") -> JointTables:
    """Tabulate every one- and two-UAV configuration's rates and step costs (see
    :class:`JointTables`) with :func:`multiuav.sim.coupling.evaluate`, all 26 244 pairs as
    one batch of independent two-slot episodes."""
    _check(scenario, objective)
    sim = Simulator(scenario, 2, "smart")
    links, lattice, problem = sim.links, sim.lattice, sim.problem
    n_p = lattice.n_points
    configs = np.arange(2 * n_p)
    point, band = configs % n_p, configs // n_p
    move, switch = problem.actions.decode(problem.actions.all())
    next_config = ((band[:, None] ^ switch[None, :]) * n_p
                   + lattice.next_point[point][:, move]).astype(np.intp)
    full_buffer = scenario.network.coupling == "full_buffer"
    args = (links.noise_mw, links.bandwidth_hz, full_buffer)
    # one UAV alone at every point: P one-slot episodes, both bands
    lone = evaluate(links.interferer, links.signal, links.serving_cell,
                    np.zeros(n_p, dtype=np.int64), np.ones(n_p, dtype=bool), None, *args,
                    n_episodes=n_p)
    lone_rate = lone.rate_bps[point, band]
    # both flying: episode e = (c0, c1), slot 2e is UAV 0, slot 2e + 1 UAV 1
    c0, c1 = np.divmod(np.arange((2 * n_p) ** 2), 2 * n_p)
    slot_cfg = np.stack([c0, c1], axis=1).reshape(-1)
    slot_p, slot_b = slot_cfg % n_p, slot_cfg // n_p
    pair = evaluate(links.interferer[:, slot_p], links.signal[:, slot_p],
                    links.serving_cell[:, slot_p], slot_b, np.ones(slot_p.size, dtype=bool),
                    None, *args, n_episodes=c0.size)
    rate = pair.rate_bps[np.arange(slot_p.size), slot_b]
    pair_rate = rate.reshape(2 * n_p, 2 * n_p, 2).transpose(2, 0, 1)
    thr = links.threshold_bps
    pair_band = np.stack([np.broadcast_to(band[:, None], pair_rate.shape[1:]),
                          np.broadcast_to(band[None, :], pair_rate.shape[1:])])
    if objective == "failures":
        move_cost, switch_cost = FAILURE_TRAVEL_COST, FAILURE_SWITCH_COST
    else:
        move_cost, switch_cost = scenario.reward.time, scenario.reward.switch
    for arr in (next_config, switch, lone_rate, pair_rate):
        arr.setflags(write=False)
    return JointTables(
        scenario=scenario, objective=objective, n_points=n_p, dest=int(problem.dest_point),
        initial_band=int(problem.initial_band), max_moves=int(problem.max_moves),
        next_config=next_config, switch=switch, move_cost=float(move_cost),
        switch_cost=float(switch_cost), lone_rate=lone_rate,
        lone_cost=_rate_cost(lone_rate, band, scenario, thr, objective), pair_rate=pair_rate,
        pair_cost=_rate_cost(pair_rate, pair_band, scenario, thr, objective),
        penalty=TRUNCATION_PENALTY, starts=problem.start_points(),
        serving_cell=links.serving_cell[band, point])


@dataclass(frozen=True)
class JointPath:
    """An optimal joint path: ``points`` (2, K+1) flat lattice points, ``bands`` (2, K+1),
    ``actions`` (2, K) smart actions (−1 once a UAV has arrived), ``step_costs`` (2, K) each
    UAV's step cost (0 once arrived), ``arrived`` (2,) bool and ``cost`` the team cost (the
    step costs plus the truncation penalties)."""

    points: NDArray
    bands: NDArray
    actions: NDArray
    step_costs: NDArray
    arrived: NDArray
    cost: float


@dataclass(frozen=True, eq=False)
class JointOptimum:
    """The joint optimum of two UAVs (module docstring).

    ``pairs`` (n_pairs, 2): the unordered start pairs (flat points, first < second) of the
    scenario's start region; ``value`` (n_pairs,): the optimal team cost from each, both on
    the initial band; ``joint_value`` (K+1, 2P, 2P): the optimal team cost with k moves left
    and both flying, [k, c of UAV 0, c of UAV 1]; ``single_value`` (K+1, 2P): the same with
    one UAV flying (the K-capped one-UAV optimum); ``info``: ``seconds`` (total),
    ``tables_seconds``, ``dp_seconds``.
    """

    tables: JointTables
    pairs: NDArray
    value: NDArray
    joint_value: NDArray
    single_value: NDArray
    info: dict = field(default_factory=dict)

    def value_at(self, starts, bands=None, moves_left: int | None = None) -> float:
        """Optimal team cost from flat ``starts`` (2,) on ``bands`` (2,) (default the initial
        band) with ``moves_left`` (default K); a start at the destination has arrived."""
        t = self.tables
        k = t.max_moves if moves_left is None else int(moves_left)
        bands = (t.initial_band,) * 2 if bands is None else bands
        c = [int(t.config(s, b)) for s, b in zip(starts, bands, strict=True)]
        done = [int(s) == t.dest for s in starts]
        if done[0] and done[1]:
            return 0.0
        if done[0] or done[1]:
            return float(self.single_value[k, c[1] if done[0] else c[0]])
        return float(self.joint_value[k, c[0], c[1]])

    def path(self, pair, bands=None) -> JointPath:
        """The optimal joint path from start pair number ``pair`` (an index into ``pairs``) or
        from two flat start points (a length-2 sequence)."""
        t = self.tables
        starts = self.pairs[pair] if np.ndim(pair) == 0 else np.asarray(pair)
        bands = (t.initial_band,) * 2 if bands is None else bands
        k_max, n_p, nc, sw = t.max_moves, t.n_points, t.next_config, t.switch_cost * t.switch
        cfg = [int(t.config(s, b)) for s, b in zip(starts, bands, strict=True)]
        done = [int(s) == t.dest for s in starts]
        configs = np.zeros((2, k_max + 1), dtype=np.int64)
        actions = np.full((2, k_max), -1, dtype=np.int64)
        configs[:, 0] = cfg
        for step in range(k_max):
            k = k_max - step
            if not done[0] and not done[1]:
                arrive = _arrive_pair(t, self.joint_value[k - 1], self.single_value[k - 1])
                q = (arrive[nc[cfg[0]][:, None], nc[cfg[1]][None, :]] + sw[None, :]) \
                    + sw[:, None]
                a0, a1 = divmod(int(np.argmin(q)), N_ACTIONS)
                actions[:, step] = a0, a1
            else:
                u = 1 if done[0] else 0
                if not done[u]:
                    arrive = _arrive_single(t, self.single_value[k - 1])
                    actions[u, step] = int(np.argmin(arrive[nc[cfg[u]]] + sw))
            for u in range(2):
                if actions[u, step] >= 0:
                    cfg[u] = int(nc[cfg[u], actions[u, step]])
            configs[:, step + 1] = cfg
            done = [d or c % n_p == t.dest for d, c in zip(done, cfg, strict=True)]
            if done[0] and done[1]:
                configs[:, step + 2:] = np.array(cfg)[:, None]
                break
        points, bands_out = configs % n_p, configs // n_p
        total, steps, arrived = path_costs(t, points, bands_out)
        return JointPath(points, bands_out, actions, steps, arrived, float(total))


def _arrive_single(t: JointTables, single_prev: NDArray) -> NDArray:
    """(2P,): move cost + rate cost of arriving at c' alone + what follows (0 at the
    destination, else the one-UAV value with one move fewer)."""
    return t.move_cost + t.lone_cost + np.where(t.at_dest(), 0.0, single_prev)


def _arrive_pair(t: JointTables, joint_prev: NDArray, single_prev: NDArray) -> NDArray:
    """(2P, 2P): both UAVs' move and rate costs of arriving at (c0', c1') + what follows."""
    d = t.at_dest()
    cont = np.where(d[:, None] & d[None, :], 0.0,
                    np.where(d[:, None], single_prev[None, :],
                             np.where(d[None, :], single_prev[:, None], joint_prev)))
    return 2.0 * t.move_cost + (t.pair_cost[0] + t.pair_cost[1]) + cont


def joint_optimum_2uav(scenario: Scenario, objective: str = "failures",
                       tables: JointTables | None = None) -> JointOptimum:
    """The exact joint optimum of two UAVs on ``scenario`` for ``objective`` (``failures`` |
    ``reward``) by backward DP over every joint state (module docstring)."""
    started = time.perf_counter()
    t = tables if tables is not None else joint_tables(scenario, objective)
    tables_seconds = time.perf_counter() - started
    k_max, n_c = t.max_moves, t.n_configs
    nc, sw = t.next_config, t.switch_cost * t.switch
    single = np.empty((k_max + 1, n_c))
    joint = np.empty((k_max + 1, n_c, n_c))
    single[0] = t.penalty
    joint[0] = 2.0 * t.penalty
    dp_started = time.perf_counter()
    for k in range(1, k_max + 1):
        single[k] = (_arrive_single(t, single[k - 1])[nc] + sw).min(axis=1)
        arrive = _arrive_pair(t, joint[k - 1], single[k - 1])
        best1 = (arrive[:, nc] + sw).min(axis=2)  # [c0', c1]: UAV 1's best action
        joint[k] = (best1[nc] + sw[None, :, None]).min(axis=1)  # [c0, c1]
    dp_seconds = time.perf_counter() - dp_started
    starts = np.sort(t.starts)
    pairs = np.array(list(itertools.combinations(starts.tolist(), 2)), dtype=np.int64)
    c = t.config(pairs, t.initial_band)
    value = joint[k_max][c[:, 0], c[:, 1]]
    single.setflags(write=False)
    joint.setflags(write=False)
    info = {"seconds": time.perf_counter() - started, "tables_seconds": tables_seconds,
            "dp_seconds": dp_seconds}
    return JointOptimum(t, pairs, value, joint, single, info)


def path_costs(tables: JointTables, points, bands) -> tuple[NDArray, NDArray, NDArray]:
    """Team cost of joint paths in this model: ``points``, ``bands`` (..., 2, K+1) flat
    points and bands (every step one lattice move or a blocked one; a UAV stays at the
    destination once there). Returns the team cost (...), the step costs (..., 2, K) of each
    UAV (0 once arrived) and arrival (..., 2) bool; a UAV not arrived at step K adds the
    penalty."""
    t = tables
    points, bands = np.asarray(points), np.asarray(bands)
    cfg = t.config(points, bands)
    at = points == t.dest
    # flying during step s (s → s + 1): not at the destination at any time ≤ s
    flying = ~np.logical_or.accumulate(at, axis=-1)[..., :-1]
    new = cfg[..., 1:]
    both = flying[..., 0, :] & flying[..., 1, :]
    pair = t.pair_cost[:, new[..., 0, :], new[..., 1, :]]  # (2, ..., K)
    pair = np.moveaxis(pair, 0, -2)
    rate = np.where(both[..., None, :], pair, t.lone_cost[new])
    switched = bands[..., 1:] != bands[..., :-1]
    steps = np.where(flying, t.move_cost + t.switch_cost * switched + rate, 0.0)
    arrived = at.any(axis=-1)
    total = steps.sum(axis=(-2, -1)) + t.penalty * (~arrived).sum(axis=-1)
    return total, steps, arrived


def brute_force_2uav(scenario: Scenario, start_pair, horizon: int,
                     objective: str = "failures", bands=None) -> float:
    """Least team cost over every joint action sequence (144^horizon of them) from the flat
    ``start_pair`` (2,) on ``bands`` (default the initial band), truncated after ``horizon``
    moves with the DP's penalty per UAV not arrived; keep ``horizon`` ≤ 3 (3M sequences).

    Independent of :func:`joint_tables` (an exhaustive check of the DP and its tables): each
    configuration met is evaluated on its own, as a one-episode call of
    :func:`multiuav.sim.coupling.evaluate` with the flying mask of the step, as the
    simulator's step does."""
    _check(scenario, objective)
    sim = Simulator(scenario, 2, "smart")
    links, lattice, problem = sim.links, sim.lattice, sim.problem
    dest, thr = int(problem.dest_point), links.threshold_bps
    full_buffer = scenario.network.coupling == "full_buffer"
    band0 = (problem.initial_band,) * 2 if bands is None else tuple(bands)
    if objective == "failures":
        move_cost, switch_cost = FAILURE_TRAVEL_COST, FAILURE_SWITCH_COST
    else:
        move_cost, switch_cost = scenario.reward.time, scenario.reward.switch
    seqs = np.array(list(itertools.product(range(N_ACTIONS), repeat=horizon)), dtype=np.int64)
    move, switch = SMART_ACTIONS.decode(seqs)

    def roll(start, band):
        """Per UAV sequence: points, bands (n, H+1), flying per step, fixed cost."""
        p = np.full((len(seqs), horizon + 1), int(start))
        b = np.full((len(seqs), horizon + 1), int(band))
        done = np.full(len(seqs), int(start) == dest)
        fly = np.zeros((len(seqs), horizon), dtype=bool)
        fixed = np.zeros(len(seqs))
        for s in range(horizon):
            fly[:, s] = ~done
            p[:, s + 1] = np.where(done, p[:, s], lattice.next_point[p[:, s], move[:, s]])
            b[:, s + 1] = np.where(done, b[:, s], b[:, s] ^ switch[:, s])
            fixed += np.where(done, 0.0, move_cost + switch_cost * (switch[:, s] & ~done))
            done = done | (p[:, s + 1] == dest)
        fixed += np.where(done, 0.0, TRUNCATION_PENALTY)
        return p, b, fly, fixed

    roll0, roll1 = roll(start_pair[0], band0[0]), roll(start_pair[1], band0[1])
    cache: dict = {}

    def rate_costs(p0, b0, p1, b1, f0, f1):
        key = (p0, b0, p1, b1, f0, f1)
        if key not in cache:
            pt = np.array([p0, p1])
            link = evaluate(links.interferer[:, pt], links.signal[:, pt],
                            links.serving_cell[:, pt], np.array([b0, b1]),
                            np.array([f0, f1]), None, links.noise_mw, links.bandwidth_hz,
                            full_buffer)
            band = np.array([b0, b1])
            cost = _rate_cost(link.rate_bps[[0, 1], band], band, scenario, thr, objective)
            cache[key] = cost[0] * f0 + cost[1] * f1
        return cache[key]

    # the rate cost of step s depends on the two UAVs' (point, band, flying) after it
    state0 = [np.stack([roll0[0][:, s + 1], roll0[1][:, s + 1], roll0[2][:, s]], axis=1)
              for s in range(horizon)]
    state1 = [np.stack([roll1[0][:, s + 1], roll1[1][:, s + 1], roll1[2][:, s]], axis=1)
              for s in range(horizon)]
    total = roll0[3][:, None] + roll1[3][None, :]
    for s in range(horizon):
        u0, i0 = np.unique(state0[s], axis=0, return_inverse=True)
        u1, i1 = np.unique(state1[s], axis=0, return_inverse=True)
        table = np.array([[rate_costs(int(a[0]), int(a[1]), int(b[0]), int(b[1]), bool(a[2]),
                                      bool(b[2])) if (a[2] or b[2]) else 0.0 for b in u1]
                          for a in u0])
        total = total + table[i0.reshape(-1)][:, i1.reshape(-1)]
    return float(total.min())


def alone_paths(opt: JointOptimum, starts, bands=None) -> tuple[NDArray, NDArray]:
    """Each UAV's one-UAV optimal path (K-capped, alone: the lone rates), from flat
    ``starts`` (...,) on ``bands`` (default the initial band): points, bands (..., K+1).
    Ties go to the lowest action, as in the one-UAV planners."""
    t = opt.tables
    starts = np.asarray(starts)
    band = np.full(starts.shape, t.initial_band) if bands is None else np.asarray(bands)
    cfg = t.config(starts, band).reshape(-1)
    out = np.empty((cfg.size, t.max_moves + 1), dtype=np.int64)
    out[:, 0] = cfg
    sw, at = t.switch_cost * t.switch, t.at_dest()
    done = at[cfg]
    for step in range(t.max_moves):
        arrive = _arrive_single(t, opt.single_value[t.max_moves - step - 1])
        a = np.argmin(arrive[t.next_config[cfg]] + sw, axis=1)
        cfg = np.where(done, cfg, t.next_config[cfg, a])
        done = done | at[cfg]
        out[:, step + 1] = cfg
    out = out.reshape(*starts.shape, -1)
    return out % t.n_points, out // t.n_points


def _own_costs(t: JointTables, points, bands) -> NDArray:
    """(..., 2) each UAV's own episode cost (its step costs plus its penalty)."""
    _, steps, arrived = path_costs(t, points, bands)
    return steps.sum(axis=-1) + t.penalty * ~arrived


def best_response_step(t: JointTables, points: NDArray, bands: NDArray, u: int,
                       cost: str = "team") -> tuple[NDArray, NDArray]:
    """UAV ``u``'s time-indexed best path given the other's path, for a batch of joint paths
    ``points``, ``bands`` (n, 2, K+1); ``cost`` ``own`` (u's episode cost) or ``team``.
    Returns u's best points, bands (n, K+1) (ties: the lowest action)."""
    k_max, n_p, nc = t.max_moves, t.n_points, t.next_config
    sw, at = t.switch_cost * t.switch, t.at_dest()
    o = 1 - u
    other = t.config(points[:, o], bands[:, o])  # (n, K+1)
    ofly = ~np.logical_or.accumulate(points[:, o] == t.dest, axis=-1)[:, :-1]  # (n, K)
    own_tab = t.pair_cost[0] if u == 0 else t.pair_cost[1].T  # [c_u, c_other]
    oth_tab = t.pair_cost[1] if u == 0 else t.pair_cost[0].T
    team = cost == "team"
    o_sw = bands[:, o, 1:] != bands[:, o, :-1]
    o_fixed = ofly * (t.move_cost + t.switch_cost * o_sw)  # (n, K)
    o_pen = t.penalty * ~(points[:, o] == t.dest).any(axis=-1)  # (n,)
    # D[s]: the other's cost from step s on with u done (team only)
    o_lone = o_fixed + ofly * t.lone_cost[other[:, 1:]]
    done_value = np.zeros((points.shape[0], k_max + 1))
    if team:
        done_value[:, :k_max] = np.cumsum(o_lone[:, ::-1], axis=1)[:, ::-1]
        done_value += o_pen[:, None]
    value = np.full((points.shape[0], 2 * n_p), t.penalty) + (o_pen[:, None] if team else 0.0)
    acts = np.empty((k_max, points.shape[0], 2 * n_p), dtype=np.int64)
    for s in range(k_max - 1, -1, -1):
        nxt = other[:, s + 1]
        rate = np.where(ofly[:, s, None], own_tab[:, nxt].T, t.lone_cost[None, :])
        if team:
            rate = rate + np.where(ofly[:, s, None], o_fixed[:, s, None] + oth_tab[:, nxt].T,
                                   0.0)
        arrive = t.move_cost + rate + np.where(at[None, :], done_value[:, s + 1, None], value)
        q = arrive[:, nc] + sw  # (n, 2P, 12)
        acts[s] = np.argmin(q, axis=2)
        value = np.take_along_axis(q, acts[s][..., None], axis=2)[..., 0]
    cfg = t.config(points[:, u, 0], bands[:, u, 0])
    out = np.empty((points.shape[0], k_max + 1), dtype=np.int64)
    out[:, 0] = cfg
    done = at[cfg]
    rows = np.arange(points.shape[0])
    for s in range(k_max):
        cfg = np.where(done, cfg, nc[cfg, acts[s][rows, cfg]])
        done = done | at[cfg]
        out[:, s + 1] = cfg
    return out % n_p, out // n_p


def best_response_2uav(t: JointTables, points, bands, cost: str = "team",
                       max_rounds: int = 50) -> tuple[NDArray, NDArray, dict]:
    """Plain best response from joint paths ``points``, ``bands`` (n, 2, K+1): UAV 0 and
    UAV 1 in turn replace their path by a time-indexed best path given the other's
    (:func:`best_response_step`), a change kept only where it lowers ``cost`` (``own``:
    the moving UAV's episode cost, ``team``: the team cost) by more than 1e-12, until
    neither changes (or ``max_rounds`` rounds of both). Returns the final points, bands and
    ``{"rounds": (n,) rounds until stable, "converged": (n,) bool}``."""
    if cost not in ("own", "team"):
        raise ValueError(f"cost must be 'own' or 'team', got {cost!r}")
    points, bands = np.array(points), np.array(bands)
    n = points.shape[0]
    stable = np.zeros(n, dtype=np.int64)  # consecutive UAV turns without a change
    rounds = np.zeros(n, dtype=np.int64)
    turn = 0
    while (stable < 2).any() and turn < 2 * max_rounds:
        u = turn % 2
        live = np.flatnonzero(stable < 2)
        p, b = points[live], bands[live]
        new_p, new_b = best_response_step(t, p, b, u, cost)
        cand_p, cand_b = p.copy(), b.copy()
        cand_p[:, u], cand_b[:, u] = new_p, new_b
        if cost == "team":
            old, new = path_costs(t, p, b)[0], path_costs(t, cand_p, cand_b)[0]
        else:
            old, new = _own_costs(t, p, b)[:, u], _own_costs(t, cand_p, cand_b)[:, u]
        better = new < old - 1e-12
        points[live[better]], bands[live[better]] = cand_p[better], cand_b[better]
        stable[live] = np.where(better, 0, stable[live] + 1)
        rounds[live] += u
        turn += 1
    return points, bands, {"rounds": rounds, "converged": stable >= 2}
