"""The model-based learner's run: flights, the learned map, plans, Double DQN fits, evaluations.

:func:`train_dyna` alternates, all seeded from ``ddqn.seed`` (same seed, same run):

1. **Flights** (:class:`~train.dyna.flights.Flights`, the simulator's batch): B one-UAV
   episodes flown ε-greedily around the current plan; each step's measurements go into the
   :class:`~train.dyna.radio_map.RadioMapEstimate` (the band rule says what they tell).
2. **Planning** every ``replan_every`` measurements: the rule's plan on the learned map
   (:class:`~train.dyna.model.LearnedModel`).
3. **Double DQN fits** (:meth:`train.double_dqn.DoubleDQN.fit_q_values`): a sampled state
   (:class:`~train.dyna.experience.StateStore`) gets the model return of each of its actions
   and the network regresses all its Q-values on them; ``polish_updates`` more follow the last
   measurement, on the final plan. With ``ema_tau`` the run's policy is a Polyak average of
   the trained network (kept in SB3's otherwise unused target network).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from multiuav.envs.codec import default_features
from multiuav.evaluation import evaluate_greedy_batched
from multiuav.fileio import atomic_write, atomic_write_text
from multiuav.optimum import Optimum, OptimumPolicy
from multiuav.sim.band_rules import band_rule, plannable_rules
from train.checkpoint import write_eval_csv
from train.dyna.config import DynaConfig
from train.dyna.experience import StateStore
from train.dyna.flights import Flights
from train.dyna.model import LearnedModel
from train.dyna.radio_map import RadioMapEstimate
from train.envs import env_kwargs, make_env_fn
from train.rundir import train_in_folder

__all__ = ["plan_policy", "train_dyna"]

#: What a run writes besides its dyna.json (a restart removes them).
_OUTPUTS = ("config.json", "scenario.json", "eval.csv", "onpolicy.csv", "progress.csv", "model.zip",
           "radio_map_estimate.npz")

_ONPOLICY_FIELDS = ("gradient_steps", "timesteps", "cycle_states", "model_arrival",
                    "policy_model_arrival", "cycle_distance")


def plan_policy(scenario, value, action, dest_point: int, policy: str = "smart",
                obs_features=None):
    """A plan (value and action per (model state, point)) as a policy with ``predict``: the
    exact optimum's :class:`~multiuav.optimum.OptimumPolicy` flying the learner's plan in an
    env with ``obs_features`` (default: the optimum's own)."""
    optimum = Optimum(scenario, policy, "reward", np.asarray(value), np.asarray(action),
                      int(dest_point))
    return OptimumPolicy(optimum, tuple(obs_features) if obs_features else None)


def _check_features(band_policy: str, features: tuple[str, ...]) -> None:
    """The network sees its model state: the position and the rule's state features."""
    rule = band_rule(band_policy)
    needs = ("position", *rule.state_features)
    missing = [f for f in needs if f not in features]
    extra = [f for f in features if f not in ("position", "band", "pending")]
    if missing or extra:
        raise ValueError(
            f"the {band_policy} Dyna learner's network sees its model state: ddqn."
            f"obs_features must hold {list(needs)} (and at most 'pending' more); "
            f"got {list(features)}" + (f" (missing {missing})" if missing else "")
            + (f" ({extra} cannot be encoded from a model state)" if extra else ""))


def train_dyna(config: DynaConfig, runs_dir: str = "runs", progress: bool = True,
               force: bool = False) -> Path:
    """Run ``config``; return the run directory (``dyna.json``, ``config.json`` — the DDQN
    part as a TrainConfig —, ``eval.csv``, ``onpolicy.csv``, ``model.zip`` — the final DDQN,
    loadable by ``train.policy.TrainedPolicy`` —, and ``radio_map_estimate.npz``, the learned
    map's counts and sums, written last).

    The run-folder protocol (:mod:`train.rundir`): the folder is locked while the run trains,
    ``manifest.json`` is written last; an unfinished run of the same config (killed) is trained
    again from the start under its name, one of another config is refused unless ``force``,
    and a finished one is refused."""
    return train_in_folder(runs_dir, config.name, "dyna", "dyna.json",
                           json.dumps(config.to_dict(), indent=1), _OUTPUTS, force,
                           lambda run_dir: _train_dyna(config, run_dir, progress))


def _train_dyna(config: DynaConfig, run_dir: Path,  # noqa: C901 - the run loop
                progress: bool) -> Path:
    # torch and SB3 are the train extra: this module imports without them
    import torch as th
    from stable_baselines3.common.logger import configure

    from train.bridge import make_vec_env
    from train.model import build_model

    tc = config.train_config()
    rule = band_rule(tc.band_policy)
    if not rule.plannable or tc.n_uavs != 1:
        raise ValueError(f"the Dyna learner flies one UAV (n_uavs 1) with a band policy that "
                         f"has a planning view {plannable_rules()}; got {tc.band_policy!r}, "
                         f"n_uavs {tc.n_uavs}")
    features = tuple(tc.obs_features) if tc.obs_features else None
    th.set_num_threads(tc.torch_threads)
    atomic_write_text(run_dir / "config.json", json.dumps(tc.to_dict(), indent=1))
    env_fn = make_env_fn(tc)
    eval_kwargs = env_kwargs(tc)  # the evaluations' env, batched
    env = env_fn()
    scenario = env.scenario
    features = features or default_features(scenario, tc.band_policy)
    _check_features(tc.band_policy, features)
    atomic_write_text(run_dir / "scenario.json", scenario.to_json())

    venv = make_vec_env(env_fn, n_copies=1, seed=tc.seed)  # spaces for SB3 only
    model = build_model(tc, venv, q_policy=config.normalise_q)
    model.set_logger(configure(str(run_dir), ["csv"]))
    flights = Flights(scenario, config.n_flights, seed=int(
        np.random.SeedSequence([tc.seed, 1]).generate_state(1)[0]), radio_map=env.sim.radio_map,
        band_policy=tc.band_policy)
    problem = flights.problem
    rng = np.random.default_rng([tc.seed, 2])
    radio = RadioMapEstimate(scenario.area.shape, scenario.reward.rate_cost_cap)
    learned = LearnedModel(problem, config, scenario.reward)
    store = StateStore(learned, env.obs_codec, config, rng)
    store.add_starts(flights.point)
    model_state = rule.model_state

    def greedy(point, state, net=None):
        net = model.q_net if net is None else net
        out = np.empty(len(point), dtype=np.int64)
        with th.no_grad():
            for i in range(0, len(point), 65_536):
                obs = th.as_tensor(store.encode(point[i:i + 65_536], state[i:i + 65_536]))
                out[i:i + 65_536] = net._predict(obs).numpy()  # masked if so
        return out

    diagnostic_rng = np.random.default_rng([tc.seed, 3])

    def policy_model_arrival() -> float:
        # the run's policy (the Polyak average) flown in the model; nan without one
        if not config.ema_tau or not config.watch_starts:
            return float("nan")
        return store.model_arrival(lambda p, s: greedy(p, s, model.q_net_target),
                                   diagnostic_rng, config.watch_starts)

    def set_output_scale():
        # the first plan on measured data: Q-values are of the order of its returns
        returns = learned.plan_return[learned.start_state, store.starts]
        offset, scale = float(returns.mean()), float(max(returns.std(), 1e-3))
        model.policy.set_output_scale(offset, scale)
        atomic_write_text(run_dir / "config.json", json.dumps(
            tc.replace(q_offset=offset, q_scale=scale).to_dict(), indent=1))

    def learn(n_updates: int = config.updates_per_step):
        for k in range(n_updates):
            if store.onpolicy is None or model._n_updates % config.onpolicy_every == 0:
                store.refresh_onpolicy(greedy)
                refresh_log.append({"gradient_steps": model._n_updates,
                                    "timesteps": done_steps, **store.last_refresh,
                                    "policy_model_arrival": policy_model_arrival()})
            point, state = store.sample_states(tc.batch_size)
            obs = th.as_tensor(store.encode(point, state))
            targets = th.as_tensor(learned.targets(point, state), dtype=th.float32)
            losses.append(model.fit_q_values(obs, targets, prepare=k == 0,
                                             advantage_weight=config.advantage_weight,
                                             margin_weight=config.margin_weight,
                                             margin=config.margin))
            if config.ema_tau:  # a running mean until 1 / ema_tau updates, then the EMA
                model.polyak_average(config.ema_tau)

    def run_policy():
        # the network the run reports and saves: the Polyak average where ema_tau is set
        return model.averaged(bool(config.ema_tau))

    def evaluate_row(done_steps: int) -> dict:
        with run_policy():
            result = evaluate_greedy_batched(model, eval_kwargs, seeds)
        row = {"timesteps": done_steps, **result.as_dict()}
        row["polished"] = float(model._n_updates >= total_updates and config.polish_updates > 0)
        if config.eval_plan:
            policy = plan_policy(scenario, learned.value, learned.plan, problem.dest_point,
                                 tc.band_policy, features)
            plan_result = evaluate_greedy_batched(policy, eval_kwargs, seeds)
            row.update({f"plan_{k}": v for k, v in plan_result.as_dict().items()
                        if k in ("arrival_rate", "failure_pct", "episode_return")})
        row["seen_fraction"] = float((radio.count > 0).mean())
        row["gradient_steps"] = float(model._n_updates)
        if learning:  # the greedy network flown in the model, now
            store.refresh_onpolicy(greedy)
        row["model_arrival"] = store.onpolicy_arrival
        if config.ema_tau:
            row["policy_model_arrival"] = policy_model_arrival()
        row["loss"] = float(np.mean(losses)) if losses else float("nan")
        losses.clear()
        row["wall_s"] = time.perf_counter() - started
        row["cpu_s"] = time.process_time() - cpu_started
        return row

    total_updates = config.total_updates

    def progress_left() -> float:
        # SB3's learning-rate schedule: the share of the gradient steps left
        return max(1.0 - model._n_updates / max(total_updates, 1), 0.0)

    refresh_log: list[dict] = []  # every on-policy refresh of training: when, what it found

    def save_progress() -> None:
        # eval.csv, onpolicy.csv and model.zip (the run's policy) after an evaluation
        write_eval_csv(run_dir / "eval.csv", history)
        write_eval_csv(run_dir / "onpolicy.csv", refresh_log, _ONPOLICY_FIELDS)
        with run_policy():
            atomic_write(run_dir / "model.zip", model.save)

    seeds = range(tc.eval_seed_base, tc.eval_seed_base + tc.n_eval_episodes)
    history: list[dict] = []
    started, cpu_started = time.perf_counter(), time.process_time()
    learned.replan(radio)
    done_steps, next_replan, next_eval = 0, config.replan_every, config.eval_every
    learning = False  # updates start after the first plan on measured data
    losses: list[float] = []
    bar = None
    if progress:
        bar = tqdm(total=config.measurements, desc=config.name, unit="step", dynamic_ncols=True)
    while done_steps < config.measurements:
        state = model_state(flights.band, flights.pending)
        plan_action = learned.plan[state, flights.point]
        explore = rng.random(config.n_flights) < config.flight_eps
        actions = np.where(explore, rng.integers(learned.n_actions, size=config.n_flights),
                           plan_action)
        store.add(flights.point, state)
        step = flights.step(actions)
        learned.measure(radio, step)
        store.add_starts(flights.point[step["arrived"] | step["truncated"]])
        done_steps += config.n_flights
        model._current_progress_remaining = progress_left()
        if done_steps >= next_replan:
            next_replan += config.replan_every
            learned.replan(radio)
            if not learning:
                learning = True
                if config.normalise_q:
                    set_output_scale()
        if learning:
            learn()
        if done_steps >= next_eval or done_steps >= config.measurements:
            next_eval += config.eval_every
            row = evaluate_row(done_steps)
            history.append(row)
            save_progress()
            if bar is not None:
                bar.set_postfix(arrival=f"{row['arrival_rate']:.2f}",
                                fail=f"{row['failure_pct']:.1f}%")
        if bar is not None:
            bar.n = min(done_steps, config.measurements)
            bar.refresh()
    if bar is not None:
        bar.close()
    if config.polish_updates and learning:  # the final plan, frozen
        for start in range(0, config.polish_updates, config.updates_per_step):
            model._current_progress_remaining = progress_left()
            learn(min(config.updates_per_step, config.polish_updates - start))
        history.append(evaluate_row(done_steps))
        save_progress()

    def save_map(tmp: str) -> None:
        # the map's second statistic under its meaning (optimal: the oracle's switches)
        with open(tmp, "wb") as fh:
            np.savez(fh, count=radio.count, cost_sum=radio.cost_sum,
                     **{f"{rule.statistic}_sum": radio.fail_sum})

    atomic_write(run_dir / "radio_map_estimate.npz", save_map)
    venv.close()
    return run_dir
