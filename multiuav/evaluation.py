"""Rollouts and greedy evaluations: any policy on fixed evaluation seeds, with common random
numbers, as tidy records or as one summary.

Below both ``train`` and ``eval`` (each imports it; it imports neither, nor SB3 or torch): a
:class:`Policy` is anything with SB3's ``predict`` (``PolicyPredictor``): a trained model, a
scripted policy, an exact optimum.

Every policy sees the same starts, destinations and fading streams on the same episode seed: the
env draws them from the seed alone (starts from ``named_rng(seed, "starts")``, the fading of every
link of all N UAV slots and every step from ``named_rng(seed, "fading")`` at reset), so they do
not depend on the policy's actions.

``rollout`` returns one record per (episode, agent) and, with ``trace=True``, one per
(episode, agent, step) for trajectory plots. ``evaluate_greedy`` summarises the greedy rollouts
of a set of seeds as an :class:`EvalResult` (what the training loops log and keep in
``eval.csv``); ``evaluate_greedy_batched`` gives the same numbers with every seed's episode in
one row of a ``multiuav.vector_env`` batch (% radio failures pooled over the episodes:
:func:`multiuav.metrics.failure_pct`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

import multiuav
from multiuav.config import BAND_NAMES
from multiuav.envs.parallel import RATE_INFO_KEYS
from multiuav.metrics import failure_pct
from multiuav.physics.radiomap import radio_map_key
from multiuav.sim.reward import paper_weights

__all__ = ["EpisodeRecord", "EvalResult", "Policy", "StepRecord", "evaluate_greedy",
           "evaluate_greedy_batched", "rollout"]

MMWAVE = BAND_NAMES.index("mmwave")
RATE_SUB6, RATE_MMWAVE = RATE_INFO_KEYS


@runtime_checkable
class Policy(Protocol):
    """What :func:`rollout` flies (the shape of SB3's ``PolicyPredictor``)."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]:
        """(n, obs_size) observations of the live agents -> ((n,) actions, state)."""
        ...


@dataclass(frozen=True)
class EpisodeRecord:
    """One agent in one episode."""

    scenario: str
    scenario_key: str  # radio-map key (physics) + threshold + band policy, shortened
    policy: str
    band_policy: str
    threshold: str
    training_seed: int | None
    episode_seed: int
    agent: str
    n_uavs: int  # agents in the episode
    steps: int
    failures: int
    switches: int
    arrived: bool
    episode_return: float
    mean_rate_bps: float
    time_share_sub6: float
    time_share_mmwave: float
    mean_cell_load: float  # mean over steps of n_k: UAVs sharing this UAV's serving cell (≥ 1)
    # The paper's return λ1ΣF1 + λ2ΣF2 + λ3ΣF3 (no progress / arrival terms), comparable across
    # methods whatever shaping they were trained and flown with; episode_return is the env's.
    paper_return: float = float("nan")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class StepRecord:
    policy: str
    episode_seed: int
    agent: str
    t: int
    x_m: float
    y_m: float
    h_m: float
    band: str
    rate_bps: float
    rate_sub6_bps: float
    rate_mmwave_bps: float
    failure: bool
    switched: bool
    serving_du: int
    serving_sector: int
    cell_load: int  # n_k of the serving cell this step (UAVs it time-shares among, this one too)

    def as_dict(self) -> dict:
        return asdict(self)


def rollout(
    policy: Policy,
    env_fn: Callable,
    seeds: Iterable[int],
    policy_name: str,
    training_seed: int | None = None,
    trace: bool = False,
    deterministic: bool = True,
) -> tuple[list[EpisodeRecord], list[StepRecord]]:
    """Run ``policy`` (``predict(obs_batch) -> (actions, state)``) on each episode seed."""
    env = env_fn()
    scenario = env.scenario
    key = f"{radio_map_key(scenario)[:12]}-{scenario.threshold}-{env.band_policy}"
    paper = [(f"reward_{term}", w) for term, w in paper_weights(scenario.reward).items()]
    episodes: list[EpisodeRecord] = []
    steps_out: list[StepRecord] = []
    for seed in seeds:
        seed = int(seed)
        obs, infos = env.reset(seed=seed)
        agents = list(env.agents)
        ret = dict.fromkeys(agents, 0.0)
        paper_ret = dict.fromkeys(agents, 0.0)
        rate_sum = dict.fromkeys(agents, 0.0)
        on_mmwave = dict.fromkeys(agents, 0)
        n_steps = dict.fromkeys(agents, 0)
        load_sum = dict.fromkeys(agents, 0)
        last = {}
        while env.agents:
            live = list(env.agents)
            actions, _ = policy.predict(np.stack([obs[a] for a in live]),
                                        deterministic=deterministic)
            obs, rew, _, _, infos = env.step(dict(zip(live, np.asarray(actions).tolist(),
                                                      strict=True)))
            cells = [(infos[a]["serving_du"], infos[a]["serving_sector"]) for a in live]
            load = Counter(cells)  # n_k: UAVs each serving cell time-shares among this step
            for a, cell in zip(live, cells, strict=True):
                info = infos[a]
                load_sum[a] += load[cell]
                ret[a] += rew[a]
                paper_ret[a] += sum(w * info[k] for k, w in paper)
                rate_sum[a] += info["rate_bps"]
                on_mmwave[a] += info["band"] == MMWAVE
                n_steps[a] += 1
                last[a] = info
                if trace:
                    x, y, h = info["position_m"]
                    steps_out.append(StepRecord(
                        policy_name, seed, a, n_steps[a], x, y, h, BAND_NAMES[info["band"]],
                        info["rate_bps"], info[RATE_SUB6], info[RATE_MMWAVE],
                        info["failure"], info["switched"],
                        int(cell[0]), int(cell[1]), load[cell]))
        for a in agents:
            info, n = last[a], n_steps[a]
            episodes.append(EpisodeRecord(
                scenario=scenario.name, scenario_key=key, policy=policy_name,
                band_policy=env.band_policy, threshold=scenario.threshold,
                training_seed=training_seed, episode_seed=seed, agent=a,
                n_uavs=len(agents), steps=n,
                failures=info["n_failures"], switches=info["n_switches"],
                arrived=info["arrived"], episode_return=ret[a], mean_rate_bps=rate_sum[a] / n,
                time_share_sub6=1.0 - on_mmwave[a] / n, time_share_mmwave=on_mmwave[a] / n,
                mean_cell_load=load_sum[a] / n, paper_return=paper_ret[a]))
    return episodes, steps_out


@dataclass(frozen=True)
class EvalResult:
    """Greedy evaluation over fixed seeds (per agent-episode averages). ``mean_steps``: moves
    per agent-episode, arrived or not (``eval.metrics``' ``mission_steps`` is the mean over the
    arrived episodes only; this was called ``mission_steps`` before)."""

    arrival_rate: float
    failure_pct: float
    switches: float
    mean_steps: float
    episode_return: float
    n_agent_episodes: int

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.__dict__.items()}


def evaluate_greedy(policy: Policy, env_fn: Callable, seeds: Iterable[int]) -> EvalResult:
    """Run ``policy.predict(obs, deterministic=True)`` on each seed (all agents of an episode in
    one batch: one shared network), through :func:`rollout`; ``env_fn()`` returns a new
    ``ParallelEnv``."""
    records, _ = rollout(policy, env_fn, seeds, policy_name="greedy")
    n = len(records)
    steps = sum(r.steps for r in records)
    return EvalResult(
        arrival_rate=sum(r.arrived for r in records) / n,
        failure_pct=failure_pct(sum(r.failures for r in records), steps),
        switches=sum(r.switches for r in records) / n, mean_steps=steps / n,
        episode_return=float(np.mean([r.episode_return for r in records])),
        n_agent_episodes=n,
    )


def evaluate_greedy_batched(policy: Policy, kwargs: dict, seeds: Iterable[int]) -> EvalResult:
    """:func:`evaluate_greedy`'s numbers for the env ``multiuav.parallel_env(**kwargs)`` (a
    training config's: ``train.envs.env_kwargs``), with every seed's episode in one row of a
    ``multiuav.vector_env`` batch: row b replays the ParallelEnv episode of seed b bit for bit,
    so the result is the same, for one ``predict`` per step of the batch instead of one per
    step of each episode."""
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate_greedy_batched: no seeds")
    env = multiuav.vector_env(num_envs=len(seeds), **kwargs)
    obs, _ = env.reset(seed=seeds)
    b, n = len(seeds), env.n_uavs
    running = np.ones(b, dtype=bool)  # rows still in their first episode
    ret = np.zeros((b, n))
    steps = np.zeros((b, n), dtype=np.int64)
    failures, switches = np.zeros((b, n)), np.zeros((b, n))
    arrived = np.zeros((b, n), dtype=bool)
    while running.any():
        actions, _ = policy.predict(obs.reshape(b * n, -1), deterministic=True)
        obs, rewards, _, _, infos = env.step(np.asarray(actions, dtype=np.int64).reshape(b, n))
        live = running[:, None] & infos["active"]
        ret += np.where(live, rewards, 0.0)
        steps += live
        ended = running & infos["_final_obs"]
        failures[ended] = infos["n_failures"][ended]
        switches[ended] = infos["n_switches"][ended]
        arrived[ended] = infos["arrived"][ended]
        running &= ~ended
    env.close()
    return EvalResult(
        arrival_rate=float(arrived.mean()), failure_pct=failure_pct(failures, steps),
        switches=float(switches.mean()), mean_steps=float(steps.mean()),
        episode_return=float(ret.mean()), n_agent_episodes=b * n)
