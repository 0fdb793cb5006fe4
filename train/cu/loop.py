"""The CU learner's run: N-UAV flights, the CU's map, plans, Double DQN fits, evaluations.

:func:`train_cu` alternates, all seeded from ``ddqn.seed`` (same seed, same run):

1. **Flights**: B episodes of N UAVs each, in the simulator's fresh-fading batch (the env's own
   step, MODEL §6–§10 with the N-UAV coupling of §8), every UAV acting ε-greedily on the
   shared network (on the plan before the first fit). Every UAV's measurement of every step
   goes to the CU's map (:func:`~train.cu.maps.cu_map`), its time share taken out.
2. **Planning** every ``replan_every`` slot-steps: the one-UAV plan on the map (the cost to go)
   and the share-level costs (:class:`~train.cu.model.CUModel`).
3. **Double DQN fits** (:meth:`train.double_dqn.DoubleDQN.fit_q_values`): states sampled from
   the recent flight states (point, band, cell loads) get the model return of each action, and
   the one network regresses them; ``polish_updates`` more on the final maps. With ``ema_tau``
   the run's policy is a Polyak average of the trained network.

What is evaluated is the network, every UAV acting on its own observation (position, band,
cell loads, and its destination where destinations vary): greedy, in the coupled env on the
evaluation seeds (``eval.csv``, with the arrival at every evaluation and the network's
``fit_agreement`` with its targets).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections import deque
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

import multiuav
from multiuav.evaluation import evaluate_greedy_batched
from multiuav.fileio import atomic_write, atomic_write_text
from multiuav.sim.core import Simulator
from train.checkpoint import write_eval_csv
from train.cu.config import CUConfig
from train.cu.maps import cu_map
from train.cu.model import CU_RULES, CUModel
from train.cu.planning import PlanAhead
from train.envs import env_kwargs, make_env_fn
from train.rundir import train_in_folder

__all__ = ["CU_FEATURES", "DESTINATION_FEATURES", "train_cu"]

#: What a run writes besides its cu.json (a restart removes them).
_OUTPUTS = ("config.json", "scenario.json", "eval.csv", "progress.csv", "model.zip",
           "radio_map_estimate.npz")

#: What the shared network sees: its position, band and the cell loads (and where the scenario
#: draws a destination per UAV, its destination: ``destination`` and/or ``offset``).
CU_FEATURES = ("position", "band", "load")
#: The destination features, one of which a network needs where destinations vary.
DESTINATION_FEATURES = ("destination", "offset")


class _States:
    """Recent (point, band, cell-load counts, destination index) of the flights: a ring
    buffer."""

    def __init__(self, size: int, n_cells: int) -> None:
        self.size, self.full, self.head = size, False, 0
        self.point = np.zeros(size, dtype=np.intp)
        self.band = np.zeros(size, dtype=np.int64)
        self.load = np.zeros((size, 2, n_cells), dtype=np.int16)
        self.dest = np.zeros(size, dtype=np.intp)

    def add(self, point, band, load, dest) -> None:
        n = len(point)
        idx = (self.head + np.arange(n)) % self.size
        self.point[idx], self.band[idx], self.load[idx] = point, band, load
        self.dest[idx] = dest
        self.full = self.full or self.head + n >= self.size
        self.head = (self.head + n) % self.size

    def sample(self, rng: np.random.Generator, n: int):
        idx = rng.integers(self.size if self.full else self.head, size=n)
        return self.point[idx], self.band[idx], self.load[idx], self.dest[idx]


class _Destinations:
    """The training destinations of a scenario that draws one per UAV: ``size`` live ones that
    new flights fly to, drawn as the scenario draws them (uniform over the lattice). At every
    :meth:`rotate` the oldest is retired (no new flights) and a fresh one, planned on the CU's
    current map, takes its place; a retired one's plan is dropped ``drop_after`` flight steps
    later, when no flight can still fly to it (an episode lasts at most K moves).

    The destinations to come are drawn in the same order whenever they are drawn, so
    :meth:`plan_ahead` can draw the next ones early and have the CU plan them ahead."""

    def __init__(self, cu: CUModel, rng: np.random.Generator, lattice, size: int,
                 drop_after: int) -> None:
        self.cu, self.rng, self.lattice, self.drop_after = cu, rng, lattice, drop_after
        self.upcoming: deque[int] = deque()  # drawn, not yet added
        self.asked = 0  # how many of the upcoming ones the CU plans ahead on its current map
        self.active = [self._new() for _ in range(size)]
        self.retired: list[tuple[int, int]] = []  # (slot, flight step retired)

    def _draw(self) -> int:
        return int(self.lattice.flat(self.rng.integers(0, self.lattice.shape)))

    def _new(self) -> int:
        point = self.upcoming.popleft() if self.upcoming else self._draw()
        self.asked = max(self.asked - 1, 0)
        return self.cu.add_destination(point)

    def plan_ahead(self, n: int, new_map: bool = False) -> None:
        """Have the CU plan the next ``n`` destinations ahead (``new_map``: it replanned, so
        what it was asked before is void)."""
        if new_map:
            self.asked = 0
        while len(self.upcoming) < n:
            self.upcoming.append(self._draw())
        if n > self.asked:
            self.cu.plan_ahead(list(self.upcoming)[self.asked:n])
            self.asked = n

    def pick(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.asarray(self.active)[rng.integers(len(self.active), size=n)]

    def rotate(self, flight_step: int) -> None:
        self.retired.append((self.active.pop(0), flight_step))
        self.active.append(self._new())

    def drop_retired(self, flight_step: int) -> None:
        while self.retired and flight_step - self.retired[0][1] > self.drop_after:
            self.cu.drop_destination(self.retired.pop(0)[0])


#: Destinations the CU plans ahead at most (each plan held is about 6 MB on the paper lattice).
PLAN_AHEAD = 8


def train_cu(config: CUConfig, runs_dir: str = "runs", progress: bool = True,
             force: bool = False, plan_ahead: bool | None = None) -> Path:
    """Run ``config``; return the run directory (``cu.json``, ``config.json`` — the DDQN part
    as a TrainConfig —, ``eval.csv``, ``model.zip`` — the run's network, loadable by
    ``train.policy.TrainedPolicy`` —, and ``radio_map_estimate.npz``, the CU's map, written
    last).

    The run-folder protocol (:mod:`train.rundir`): the folder is locked while the run trains,
    ``manifest.json`` is written last; an unfinished run of the same config (killed) is trained
    again from the start under its name, one of another config is refused unless ``force``,
    and a finished one is refused.

    ``plan_ahead``: where destinations vary, plan the coming training destinations in a
    second process (:class:`~train.cu.planning.PlanAhead`; the same results either way).
    None: when this process may run on more than one CPU."""
    if plan_ahead is None:
        plan_ahead = len(os.sched_getaffinity(0)) > 1 if hasattr(os, "sched_getaffinity") \
            else (os.cpu_count() or 1) > 1
    return train_in_folder(runs_dir, config.name, "cu", "cu.json",
                           json.dumps(config.to_dict(), indent=1), _OUTPUTS, force,
                           lambda run_dir: _train_cu(config, run_dir, progress, plan_ahead))


def _train_cu(config: CUConfig, run_dir: Path, progress: bool, plan_ahead: bool) -> Path:
    # the worker starts at the first map it is given: never where the destination is fixed
    with PlanAhead() if plan_ahead else contextlib.nullcontext() as ahead:
        return _run(config, run_dir, progress, ahead)


def _run(config: CUConfig, run_dir: Path,  # noqa: C901 - the run loop
         progress: bool, ahead: PlanAhead | None) -> Path:
    import torch as th
    from stable_baselines3.common.logger import configure

    from train.bridge import make_vec_env
    from train.model import build_model

    tc = config.train_config()
    if tc.band_policy not in CU_RULES:
        raise ValueError(f"the CU learner learns the band rules {list(CU_RULES)} "
                         f"(ddqn.band_policy); got {tc.band_policy!r}")
    features = tuple(tc.obs_features or ())
    varying = multiuav.get_scenario(tc.scenario, tc.scenario_overrides
                                    ).episode.destination_m is None
    extra = set(features) - set(CU_FEATURES)
    if not set(CU_FEATURES) <= set(features) or not extra <= set(DESTINATION_FEATURES) or (
            varying and not extra) or (not varying and extra):
        need = (f"{list(CU_FEATURES)} and its destination (one or both of "
                f"{list(DESTINATION_FEATURES)}: scenario {tc.scenario!r} draws one per UAV)"
                if varying else f"{list(CU_FEATURES)}")
        raise ValueError(f"the CU learner's network sees {need} (ddqn.obs_features); got "
                         f"{list(features)}")
    th.set_num_threads(tc.torch_threads)
    atomic_write_text(run_dir / "config.json", json.dumps(tc.to_dict(), indent=1))
    env_fn = make_env_fn(tc)
    eval_kwargs = env_kwargs(tc)
    env = env_fn()
    scenario = env.scenario
    codec = env.obs_codec
    atomic_write_text(run_dir / "scenario.json", scenario.to_json())
    n_uavs, b = tc.n_uavs, config.n_flights
    venv = make_vec_env(env_fn, n_copies=1, seed=tc.seed)  # spaces for SB3 only
    model = build_model(tc, venv, q_policy=config.normalise_q)
    model.set_logger(configure(str(run_dir), ["csv"]))

    sim = Simulator(scenario, n_uavs, tc.band_policy, radio_map=env.sim.radio_map)
    problem = sim.problem
    lattice = problem.lattice
    n_cells = int(scenario.network.n_cells)
    seeds_flights, seeds_fading = np.random.SeedSequence([tc.seed, 1]).spawn(2)
    flight_rng = np.random.default_rng(seeds_flights)
    state = sim.batch_state(b, fading_rng=np.random.default_rng(seeds_fading))
    rng = np.random.default_rng([tc.seed, 2])
    smart = tc.band_policy == "smart"
    maps = cu_map(tc.band_policy, scenario.area.shape, scenario.reward.rate_cost_cap, n_uavs)
    cu = CUModel(problem, config, scenario.reward, sim.links.serving_cell,
                 [] if varying else None)
    cu.use_plan_ahead(ahead if varying else None)
    cu.replan(maps)
    # where destinations vary: the rolling set of training destinations the flights fly to
    pool = _Destinations(cu, np.random.default_rng([tc.seed, 3]), lattice,
                         config.destinations, 2 * problem.max_moves) if varying else None
    slot_dest = np.zeros(b * n_uavs, dtype=np.intp)  # each slot's destination slot in the CU
    # (a fixed destination is slot 0)

    def restart(rows):
        if pool is None:
            return sim.restart_episodes(state, rows, flight_rng)
        pick = pool.pick(flight_rng, len(rows) * n_uavs)
        slots = sim.restart_episodes(state, rows, flight_rng,
                                     destinations=lattice.coords[cu.dest_points[pick]])
        slot_dest[slots] = pick
        return slots

    restart(np.arange(b))
    states = _States(config.state_buffer, n_cells)
    threshold = np.asarray(sim.threshold_bps, dtype=float)

    def encode_states(point, band, load, dest):
        pos = lattice.coords[point]
        goal = lattice.coords[cu.dest_points[dest]]
        return codec.encode(pos, goal, band, None, 0, np.ones(len(point), dtype=bool),
                            load=load)

    def greedy_obs(obs, net=None):
        net = model.q_net if net is None else net
        with th.no_grad():
            return net._predict(th.as_tensor(obs)).numpy()

    def set_output_scale():
        flying = state.flying
        returns = cu.plan_returns(problem.initial_band, state.point[flying], slot_dest[flying])
        offset, scale = float(returns.mean()), float(max(returns.std(), 1e-3))
        model.policy.set_output_scale(offset, scale)
        atomic_write_text(run_dir / "config.json", json.dumps(
            tc.replace(q_offset=offset, q_scale=scale).to_dict(), indent=1))

    losses: list[float] = []

    def sample_states(gen: np.random.Generator, n: int, draws: int = 2):
        """Up to n recent flight states: where destinations vary, ``draws`` · n are drawn and
        those of dropped destinations left out."""
        if pool is None:
            return states.sample(gen, n)
        point, band, load, dest = states.sample(gen, draws * n)
        keep = np.flatnonzero(cu.dest_points[dest] >= 0)[:n]
        return point[keep], band[keep], load[keep], dest[keep]

    def learn(n_updates: int = config.updates_per_step):
        for k in range(n_updates):
            point, band, load, dest = sample_states(rng, tc.batch_size)
            obs = th.as_tensor(encode_states(point, band, load, dest))
            targets = th.as_tensor(cu.targets(point, band, load.astype(np.int64), dest),
                                   dtype=th.float32)
            losses.append(model.fit_q_values(obs, targets, prepare=k == 0,
                                             advantage_weight=config.advantage_weight,
                                             margin_weight=config.margin_weight,
                                             margin=config.margin))
            if config.ema_tau:
                model.polyak_average(config.ema_tau)

    def run_policy():
        # the network the run reports and saves: the Polyak average where ema_tau is set
        return model.averaged(bool(config.ema_tau))

    seeds = range(tc.eval_seed_base, tc.eval_seed_base + tc.n_eval_episodes)

    check_rng = np.random.default_rng([tc.seed, 4])

    def fit_agreement(n: int = 4096) -> float:
        """The share of recent flight states on which the run's greedy action is a best action
        of the targets (the network's fit, on the states it trains on)."""
        if not learning or (states.head == 0 and not states.full):
            return float("nan")
        point, band, load, dest = sample_states(check_rng, n, draws=1)
        targets = cu.targets(point, band, load.astype(np.int64), dest)
        with run_policy():
            chosen = greedy_obs(encode_states(point, band, load, dest))
        best = targets.max(axis=1)
        return float((targets[np.arange(len(chosen)), chosen] >= best - 1e-9).mean())

    def evaluate_row(done_steps: int) -> dict:
        with run_policy():
            result = evaluate_greedy_batched(model, eval_kwargs, seeds)
        row = {"timesteps": done_steps, **result.as_dict()}
        row["seen_fraction"] = float((maps.count > 0).mean())
        row["gradient_steps"] = float(model._n_updates)
        row["loss"] = float(np.mean(losses)) if losses else float("nan")
        row["polished"] = float(polished)
        row["fit_agreement"] = fit_agreement()
        losses.clear()
        row["wall_s"] = time.perf_counter() - started
        row["cpu_s"] = time.process_time() - cpu_started
        return row

    slots = b * n_uavs
    n_steps = -(-config.measurements // slots)
    first_learning_step = -(-config.replan_every // slots)
    total_updates = (max(n_steps - first_learning_step + 1, 0) * config.updates_per_step
                     + config.polish_updates)

    def save_progress() -> None:
        write_eval_csv(run_dir / "eval.csv", history)
        with run_policy():
            atomic_write(run_dir / "model.zip", model.save)

    history: list[dict] = []
    polished = False
    started, cpu_started = time.perf_counter(), time.process_time()
    done_steps, next_replan, next_eval = 0, config.replan_every, config.eval_every
    next_destination, flight_step = config.destination_every, 0

    def plan_ahead(new_map: bool = False) -> None:
        """Ask for the plans of the destinations due before the next replan (at most
        PLAN_AHEAD of them; a rotation in the replan's own step still uses the old map, and a
        plan the worker made on another map is made here)."""
        if pool is None or ahead is None:  # nothing to plan ahead, or planned here
            return
        due = (next_replan - next_destination) // config.destination_every + 1
        pool.plan_ahead(min(PLAN_AHEAD, max(due, 0)), new_map)

    plan_ahead()
    learning = False
    bar = tqdm(total=config.measurements, desc=config.name, unit="step", dynamic_ncols=True,
               disable=not progress)
    all_rows = np.arange(b)
    n_actions = problem.actions.n
    while done_steps < config.measurements:
        flying = state.flying
        load = codec.load_counts(state.point, state.band, flying, b)
        if learning:
            obs = codec.encode(state.pos, state.dest, state.band, None, state.t, flying, b,
                               load=load)
            chosen = greedy_obs(obs)
        else:
            chosen = cu.plan_actions(state.band, state.point, slot_dest)
        explore = rng.random(slots) < config.flight_eps
        actions = np.where(explore, rng.integers(n_actions, size=slots), chosen)
        live = np.flatnonzero(flying)
        states.add(state.point[live], state.band[live], load[live], slot_dest[live])
        move, switch = problem.actions.decode(actions)
        result = sim.step_batch(state, move, switch)
        acted = np.flatnonzero(result.acted)
        if smart:
            band_now = state.band[acted]
            share = state.link.share[acted, band_now]
            maps.update(band_now, state.point[acted], result.rate_bps[acted],
                        np.rint(1.0 / share).astype(np.int64), threshold)
        else:  # the oracle read both bands: both rates, each with its time share
            maps.update(state.point[acted], state.link.rate_bps[acted],
                        state.link.share[acted], threshold, problem.rule)
        done_steps += acted.size
        flight_step += 1
        if pool is not None:
            while done_steps >= next_destination:
                next_destination += config.destination_every
                pool.rotate(flight_step)
            pool.drop_retired(flight_step)
            plan_ahead()
        model._current_progress_remaining = max(1.0 - model._n_updates / max(total_updates, 1),
                                                0.0)
        finished = all_rows[~state.flying.reshape(b, n_uavs).any(axis=1)]
        if finished.size:
            restart(finished)
        if done_steps >= next_replan:
            next_replan += config.replan_every
            cu.replan(maps, plans=pool is None)  # rolling destinations: the new ones plan on it
            plan_ahead(new_map=True)
            if not learning:
                learning = True
                if config.normalise_q:
                    set_output_scale()
        if learning:
            learn()
        if done_steps >= next_eval or done_steps >= config.measurements:
            next_eval += config.eval_every
            history.append(evaluate_row(done_steps))
            save_progress()
            bar.set_postfix(arrival=f"{history[-1]['arrival_rate']:.2f}",
                            fail=f"{history[-1]['failure_pct']:.1f}%")
        bar.n = min(done_steps, config.measurements)
        bar.refresh()
    bar.close()
    if config.polish_updates and learning:
        cu.replan(maps, plans=pool is None)
        for start in range(0, config.polish_updates, config.updates_per_step):
            model._current_progress_remaining = max(
                1.0 - model._n_updates / max(total_updates, 1), 0.0)
            learn(min(config.updates_per_step, config.polish_updates - start))
        polished = True
        history.append(evaluate_row(done_steps))
        save_progress()

    def save_map(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **maps.arrays(),
                     training_destinations=np.asarray(cu.all_points, dtype=np.intp))

    atomic_write(run_dir / "radio_map_estimate.npz", save_map)
    venv.close()
    env.close()
    return run_dir
