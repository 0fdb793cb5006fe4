"""One training run: parameter-shared Double DQN over the multiuav bridge, with its run folder.

``runs/<name>/`` holds ``config.json`` (the TrainConfig), ``scenario.json``, ``meta.json``
(package version, git commit, library versions), ``model.zip`` (latest checkpoint),
``replay_buffer.pkl`` (for resuming), ``best_model.zip`` (best greedy evaluation so far),
``eval.csv`` (every evaluation), ``progress.csv`` and TensorBoard event files (SB3 logger:
episode return, arrival rate, % radio failures, switches per episode, loss, ε).
Every file is written atomically. ``train(config, resume=True)`` continues an interrupted run
from its last checkpoint (same config required).
"""

from __future__ import annotations

import csv
import json
import os
import platform
import subprocess
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import multiuav
from multiuav.fileio import atomic_write, atomic_write_text
from train.config import TrainConfig

__all__ = ["EvalResult", "evaluate_greedy", "make_env_fn", "train"]


def make_env_fn(config: TrainConfig):
    """Factory of the config's ParallelEnv (shaping weight and overrides applied)."""
    overrides = json.loads(json.dumps(config.scenario_overrides))  # deep copy
    reward = dict(overrides.pop("reward", {}))
    reward.setdefault("progress", config.progress_shaping)
    reward.setdefault("arrival", config.arrival_bonus)
    features = tuple(config.obs_features) if config.obs_features is not None else None

    def env_fn():
        return multiuav.parallel_env(config.scenario, n_uavs=config.n_uavs,
                                     band_policy=config.band_policy,
                                     threshold=config.threshold, obs_features=features,
                                     reward=reward, **overrides)

    return env_fn


@dataclass(frozen=True)
class EvalResult:
    """Greedy evaluation over fixed seeds (per agent-episode averages)."""

    arrival_rate: float
    failure_pct: float
    switches: float
    mission_steps: float
    episode_return: float
    n_agent_episodes: int

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.__dict__.items()}


def evaluate_greedy(policy, env_fn, seeds) -> EvalResult:
    """Run ``policy.predict(obs, deterministic=True)`` on each seed (all agents of an episode in
    one batch: one shared network), through :func:`eval.rollouts.rollout`."""
    from eval.rollouts import rollout

    records, _ = rollout(policy, env_fn, seeds, policy_name="greedy")
    n = len(records)
    steps = sum(r.steps for r in records)
    return EvalResult(
        arrival_rate=sum(r.arrived for r in records) / n,
        failure_pct=100.0 * sum(r.failures for r in records) / max(steps, 1),
        switches=sum(r.switches for r in records) / n, mission_steps=steps / n,
        episode_return=float(np.mean([r.episode_return for r in records])),
        n_agent_episodes=n,
    )


# --------------------------------------------------------------------------- files


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _meta() -> dict[str, Any]:
    import stable_baselines3
    import supersuit
    import torch

    return {"multiuav": multiuav.__version__, "git_commit": _git_commit(),
            "python": platform.python_version(), "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "supersuit": getattr(supersuit, "__version__", "unknown"),
            "numpy": np.__version__, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


# --------------------------------------------------------------------------- training


def _policy_kwargs(config: TrainConfig) -> dict:
    from train.features import FourierFeatures, LatticeOneHot

    kwargs: dict = {"net_arch": list(config.net_arch)}
    if config.input_encoding == "fourier" and config.fourier_frequencies:
        kwargs["features_extractor_class"] = FourierFeatures
        kwargs["features_extractor_kwargs"] = {"n_frequencies": config.fourier_frequencies}
    elif config.input_encoding == "onehot":
        shape = multiuav.get_scenario(config.scenario, config.scenario_overrides).area.shape
        kwargs["features_extractor_class"] = LatticeOneHot
        kwargs["features_extractor_kwargs"] = {"lattice_shape": tuple(shape)}
    return kwargs


def _build_model(config: TrainConfig, venv):
    from stable_baselines3.common.utils import LinearSchedule

    from train.bridge import SlotReplayBuffer
    from train.double_dqn import DoubleDQN

    learning_rate = config.learning_rate if config.learning_rate_final is None else \
        LinearSchedule(config.learning_rate, config.learning_rate_final, 1.0)
    return DoubleDQN(
        "MlpPolicy", venv, learning_rate=learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=config.gamma, train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval, tau=config.target_tau,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        replay_buffer_class=SlotReplayBuffer,
        replay_buffer_kwargs={"n_steps": config.n_steps, "gamma": config.gamma},
        policy_kwargs=_policy_kwargs(config),
        seed=config.seed, device="cpu", verbose=0,
    )


def train(config: TrainConfig, runs_dir: str | os.PathLike = "runs", resume: bool = False,
          progress: bool = True) -> Path:
    """Train (or resume) ``config``; return the run directory."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure

    from train.bridge import make_vec_env
    from train.double_dqn import DoubleDQN

    torch.set_num_threads(config.torch_threads)
    run_dir = Path(runs_dir) / config.name
    model_path, buffer_path = run_dir / "model.zip", run_dir / "replay_buffer.pkl"
    env_fn = make_env_fn(config)
    probe = env_fn()
    if resume and model_path.exists():
        saved = TrainConfig.from_dict(json.loads((run_dir / "config.json").read_text()))
        if saved != config:
            raise ValueError(f"cannot resume {run_dir}: its config.json differs from the given "
                             "config (use another --name)")
    elif run_dir.exists() and any(run_dir.glob("*.zip")):
        raise ValueError(f"run directory {run_dir} already holds a run; pass --resume to "
                         "continue it or choose another --name")
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.json", json.dumps(config.to_dict(), indent=1))
    atomic_write_text(run_dir / "scenario.json", probe.scenario.to_json())
    if not (run_dir / "meta.json").exists():
        atomic_write_text(run_dir / "meta.json", json.dumps(_meta(), indent=1))

    venv = make_vec_env(env_fn, n_copies=config.n_copies, seed=config.seed)
    if resume and model_path.exists():
        model = DoubleDQN.load(model_path, env=venv, device="cpu")
        if buffer_path.exists():
            model.load_replay_buffer(buffer_path)
    else:
        model = _build_model(config, venv)
    logger = configure(str(run_dir), ["csv", "tensorboard"])
    model.set_logger(logger)
    seeds = range(config.eval_seed_base, config.eval_seed_base + config.n_eval_episodes)
    eval_csv = run_dir / "eval.csv"
    history = _read_eval_csv(eval_csv)

    class Monitor(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes = deque(maxlen=200)
            self.next_eval = (model.num_timesteps // config.eval_every + 1) * config.eval_every
            self.best = max((h["arrival_rate"], h["episode_return"]) for h in history) \
                if history else (-1.0, -np.inf)
            self.bar = None

        def _on_training_start(self):
            if progress:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=config.total_timesteps, initial=model.num_timesteps,
                                desc=config.name, unit="step", dynamic_ncols=True)

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    self.episodes.append(ep)
            if self.bar is not None:
                self.bar.n = min(self.num_timesteps, config.total_timesteps)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += config.eval_every
                self._evaluate()
            return True

        def _evaluate(self):
            if self.episodes:
                eps = list(self.episodes)
                steps = sum(e["l"] for e in eps)
                self.logger.record("rollout/ep_return", float(np.mean([e["r"] for e in eps])))
                self.logger.record("rollout/arrival_rate", float(np.mean([e["arrived"]
                                                                          for e in eps])))
                self.logger.record("rollout/failure_pct",
                                   100.0 * sum(e["failures"] for e in eps) / max(steps, 1))
                self.logger.record("rollout/switches", float(np.mean([e["switches"]
                                                                      for e in eps])))
            result = evaluate_greedy(model, env_fn, seeds)
            row = {"timesteps": self.num_timesteps, **result.as_dict(),
                   "wall_s": time.perf_counter() - started + previous_wall,
                   "exploration_rate": model.exploration_rate}
            history.append(row)
            for key, value in result.as_dict().items():
                self.logger.record(f"eval/{key}", value)
            self.logger.dump(self.num_timesteps)
            _write_eval_csv(eval_csv, history)
            score = (result.arrival_rate, result.episode_return)
            if score > self.best:
                self.best = score
                atomic_write(run_dir / "best_model.zip", model.save)
            atomic_write(model_path, model.save)
            atomic_write(buffer_path, model.save_replay_buffer)
            if self.bar is not None:
                self.bar.set_postfix(eval_arrival=f"{result.arrival_rate:.2f}",
                                     fail=f"{result.failure_pct:.1f}%",
                                     eps=f"{model.exploration_rate:.2f}")

        def _on_training_end(self):
            if self.bar is not None:
                self.bar.close()

    previous_wall = history[-1]["wall_s"] if history else 0.0
    started = time.perf_counter()
    remaining = config.total_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=Monitor(), reset_num_timesteps=False,
                    progress_bar=False)
    atomic_write(model_path, model.save)
    venv.close()
    return run_dir


_EVAL_FIELDS = ("timesteps", "arrival_rate", "failure_pct", "switches", "mission_steps",
                "episode_return", "n_agent_episodes", "wall_s", "exploration_rate")


def _write_eval_csv(path: Path, rows: list[dict]) -> None:
    lines = [",".join(_EVAL_FIELDS)]
    lines += [",".join(f"{row[k]:.6g}" for k in _EVAL_FIELDS) for row in rows]
    atomic_write_text(path, "\n".join(lines) + "\n")


def _read_eval_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]
