"""One training run: parameter-shared Double DQN over the multiuav bridge, in its run folder.

:func:`train` builds (or resumes) the model and runs SB3's ``learn`` with the training loop's
callback (:class:`_Loop`, driven by :class:`train.callbacks.LoopCallback`): greedy evaluations,
the best model, the logs and the checkpoints, at rollout boundaries. The run folder and what it
holds: :mod:`train.rundir`; checkpoints: :mod:`train.checkpoint`; logs: :mod:`train.logs`; the
env: :mod:`train.envs`. ``train(config, resume=True)`` continues an interrupted run from its
last complete checkpoint exactly as the uninterrupted run would have gone on (same config,
scenario and package version required unless ``force``).
"""

from __future__ import annotations

import copy
import os
import pickle
import random
import shutil
import signal
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch

from multiuav.evaluation import evaluate_greedy_batched
from multiuav.metrics import failure_pct
from train.callbacks import LoopCallback
from train.checkpoint import RunDir, read_eval_csv, write_eval_csv
from train.config import TrainConfig
from train.double_dqn import DoubleDQN
from train.envs import env_kwargs, make_env_fn, make_train_vec_env
from train.logs import AppendingCSV, run_logger
from train.model import build_model
from train.rundir import (
    EVAL_FIELDS,
    PUBLISHED,
    TRAIN_FILES,
    finish_run,
    prepare_run_folder,
    run_directory,
)

__all__ = ["TrainingInterrupted", "train"]


class TrainingInterrupted(Exception):
    """Training stopped on Ctrl-C after writing a checkpoint at ``step`` (resume continues it
    exactly)."""

    def __init__(self, run_dir: Path, step: int) -> None:
        super().__init__(f"training of {run_dir} interrupted at step {step}; checkpoint written")
        self.run_dir, self.step = run_dir, step


def train(config: TrainConfig, runs_dir: str | os.PathLike = "runs", resume: bool = False,
          progress: bool = True, force: bool = False, handle_sigint: bool = False) -> Path:
    """Train (or resume) ``config``; return the run directory.

    ``resume``: continue from the last complete checkpoint of ``<runs_dir>/<config.name>`` (or
    start it again if it has none); it refuses if the folder's config, scenario JSON or package
    version differ, unless ``force``. A forced resume continues the saved model, optimizer and
    replay buffer with their saved hyperparameters; of the new config, ``total_timesteps`` and
    the evaluation settings take effect (and it is saved as ``config.json``). Without
    ``resume`` a folder that holds a run is refused. A finished run is left as it is.
    The run folder is locked while training (a second process gets
    :class:`multiuav.fileio.LockedError`). ``handle_sigint``: the first Ctrl-C finishes the
    current rollout, writes a checkpoint and raises :class:`TrainingInterrupted` (the second
    aborts at once; the last checkpoint is kept).
    """
    torch.set_num_threads(config.torch_threads)
    run_dir = run_directory(runs_dir, config.name)
    env_fn = make_env_fn(config)
    scenario_json = env_fn().scenario.to_json()
    run = RunDir(run_dir)
    run.lock()
    try:
        return _train_locked(config, run, scenario_json, resume, progress, force,
                             handle_sigint)
    finally:
        run.release()


def _say(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr)


def _train_locked(config, run, scenario_json, resume, progress, force, handle_sigint):
    run_dir = run.path
    checkpoint = prepare_run_folder(run, config, scenario_json, resume, force)

    if checkpoint is not None:
        state = checkpoint.state()
        if state["num_timesteps"] >= config.total_timesteps and state["finished"]:
            run.publish(checkpoint, PUBLISHED)
            finish_run(run_dir, "train", TRAIN_FILES)
            print(f"run {run_dir} is already finished ({state['num_timesteps']} of "
                  f"{config.total_timesteps} steps); nothing to train", file=sys.stderr)
            return run_dir
        venv = state["venv"]
        copy_seeds = copy.copy(venv._copy_seeds)  # None or a list, per backend
        model = DoubleDQN.load(checkpoint.file("model.zip"), env=venv, device="cpu",
                               force_reset=False)  # continue the saved episodes
        model.load_replay_buffer(checkpoint.file("replay_buffer.pkl"))
        # DoubleDQN.load re-seeds everything from config.seed: put back the saved streams
        venv._copy_seeds = copy_seeds
        model.action_space = state["action_space"]
        np.random.set_state(state["rng"]["numpy"])  # noqa: NPY002 - SB3 samples with it
        random.setstate(state["rng"]["random"])
        torch.set_rng_state(state["rng"]["torch"])
        history = read_eval_csv(checkpoint.file("eval.csv"))
        _say(progress, f"resuming {run_dir} from its checkpoint at step {checkpoint.step}")
    else:
        state = {}
        venv = make_train_vec_env(config)  # config.env_backend: supersuit bridge or batched
        model = build_model(config, venv)
        history = []
    loop = _Loop(config, run, model, history, state, checkpoint)
    previous = signal.getsignal(signal.SIGINT) if handle_sigint else None
    if handle_sigint:
        signal.signal(signal.SIGINT, loop.on_sigint)
    try:
        remaining = config.total_timesteps - model.num_timesteps
        if remaining > 0:
            model.learn(remaining, callback=loop.callback(progress), reset_num_timesteps=False,
                        progress_bar=False)
        loop.close_bar()
        if handle_sigint:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # the final checkpoint is not cut
        loop.evaluate()
        loop.checkpoint(finished=True)
        finish_run(run_dir, "train", TRAIN_FILES)
    finally:
        loop.close_bar()
        if handle_sigint:
            signal.signal(signal.SIGINT, previous)
        loop.logger.close()
        venv.close()
    return run_dir


class _Loop:
    """The training loop's own state: evaluations, best model, logs, checkpoints.

    Evaluations and checkpoints happen at rollout boundaries (:meth:`BaseCallback.
    _on_rollout_start`: the previous rollout is stored and trained on, the next not begun), the
    one point where the whole state (model, optimizer, replay buffer, env copies, counters,
    random generators) is consistent; so a run resumed from any checkpoint continues exactly
    as the uninterrupted run (writing a checkpoint draws no random numbers).
    """

    def __init__(self, config, run, model, history, state, checkpoint) -> None:
        self.config, self.run, self.model = config, run, model
        self.eval_kwargs = env_kwargs(config)  # the greedy evaluations' env (batched)
        self.history = history
        self.seeds = range(config.eval_seed_base, config.eval_seed_base + config.n_eval_episodes)
        self.episodes = deque(state.get("episodes", ()), maxlen=200)
        steps = model.num_timesteps
        self.next_eval = state.get("next_eval",
                                   (steps // config.eval_every + 1) * config.eval_every)
        self.best = state.get("best", (-1.0, -np.inf))
        self.best_file = (checkpoint.file("best_model.zip") if checkpoint is not None
                          and checkpoint.file("best_model.zip").is_file() else None)
        self.wall_before = state.get("wall_s", 0.0)
        self.started = time.perf_counter()
        self.stop_requested = False
        self.bar = None
        self.csv = AppendingCSV(run.path / "progress.csv", state.get("progress_rows", 0))
        self.logger = run_logger(run.path, self.csv)
        model.set_logger(self.logger)

    def on_sigint(self, signum, frame) -> None:
        if self.stop_requested:
            raise KeyboardInterrupt
        self.stop_requested = True
        print("\ninterrupt: finishing this rollout and writing a checkpoint (Ctrl-C again to "
              "stop at once, keeping the last checkpoint)", file=sys.stderr)

    def wall(self) -> float:
        return time.perf_counter() - self.started + self.wall_before

    # ------------------------------------------------------------------ per evaluation
    def evaluate(self) -> None:
        model, steps = self.model, self.model.num_timesteps
        if self.history and int(self.history[-1]["timesteps"]) == steps:
            return  # already evaluated at this step (a finished run resumed with --force)
        if self.episodes:
            eps = list(self.episodes)
            n = sum(e["l"] for e in eps)
            self.logger.record("rollout/ep_return", float(np.mean([e["r"] for e in eps])))
            self.logger.record("rollout/arrival_rate", float(np.mean([e["arrived"]
                                                                      for e in eps])))
            self.logger.record("rollout/failure_pct",
                               failure_pct(sum(e["failures"] for e in eps), n))
            self.logger.record("rollout/switches", float(np.mean([e["switches"] for e in eps])))
        result = evaluate_greedy_batched(model, self.eval_kwargs, self.seeds)
        row = {"timesteps": steps, **result.as_dict(), "wall_s": self.wall(),
               "exploration_rate": model.exploration_rate}
        self.history.append(row)
        for key, value in result.as_dict().items():
            self.logger.record(f"eval/{key}", value)
        self.logger.record("time/total_timesteps", steps)
        self.logger.dump(steps)
        self.new_best = (result.arrival_rate, result.episode_return) > tuple(self.best)
        if self.new_best:
            self.best = (result.arrival_rate, result.episode_return)
        self.next_eval = (steps // self.config.eval_every + 1) * self.config.eval_every
        if self.bar is not None:
            self.bar.set_postfix(eval_arrival=f"{result.arrival_rate:.2f}",
                                 fail=f"{result.failure_pct:.1f}%",
                                 eps=f"{model.exploration_rate:.2f}")

    def checkpoint(self, finished: bool = False) -> None:
        model = self.model
        state = {
            "format": 1, "num_timesteps": model.num_timesteps, "finished": finished,
            "venv": model.env, "action_space": model.action_space,
            "rng": {"numpy": np.random.get_state(),  # noqa: NPY002 - SB3 samples with it
                    "random": random.getstate(),
                    "torch": torch.get_rng_state()},
            "episodes": list(self.episodes), "next_eval": self.next_eval, "best": self.best,
            "progress_rows": self.csv.n_rows, "wall_s": self.wall(),
            "config": self.config.to_dict(),
        }

        def write_state(path: str) -> None:
            with open(path, "wb") as fh:
                pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)

        writers = {"model.zip": model.save, "replay_buffer.pkl": model.save_replay_buffer,
                   "state.pkl": write_state,
                   "eval.csv": lambda path: write_eval_csv(Path(path), self.history,
                                                           EVAL_FIELDS)}
        if getattr(self, "new_best", False):
            writers["best_model.zip"] = model.save
        elif self.best_file is not None:
            writers["best_model.zip"] = lambda path, src=self.best_file: shutil.copyfile(src,
                                                                                         path)
        self.new_best = False
        written = self.run.write(model.num_timesteps, writers, publish=PUBLISHED)
        if written.file("best_model.zip").is_file():
            self.best_file = written.file("best_model.zip")

    # ------------------------------------------------------------------ the SB3 callback
    def at_rollout_start(self, steps: int) -> None:
        """At a rollout boundary (``steps``: SB3's ``num_timesteps``): evaluate and checkpoint
        when an evaluation is due, else checkpoint when a stop was requested; then stop."""
        if steps >= self.next_eval:
            self.evaluate()
            self.checkpoint()
        elif self.stop_requested:
            self.checkpoint()
        if self.stop_requested:
            raise TrainingInterrupted(self.run.path, steps)

    def callback(self, progress: bool):
        return LoopCallback(self, progress)

    def close_bar(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
