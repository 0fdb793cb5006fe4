"""One training run: parameter-shared Double DQN over the multiuav bridge, with its run folder.

``runs/<name>/`` holds ``config.json`` (the TrainConfig), ``scenario.json``, ``meta.json``
(package version, git commit, library versions), ``model.zip`` (latest checkpoint's model),
``best_model.zip`` (best greedy evaluation so far), ``eval.csv`` (every evaluation),
``progress.csv`` and TensorBoard event files (SB3 logger: episode return, arrival rate, % radio
failures, switches per episode, loss, ε), ``checkpoints/<step>/`` (:mod:`train.checkpoint`: the
two newest complete checkpoints) and ``.lock`` while a process trains in it. Every file is
written atomically. ``train(config, resume=True)`` continues an interrupted run from its last
complete checkpoint exactly as the uninterrupted run would have gone on (same config, scenario
and package version required unless ``force``).
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import platform
import random
import shutil
import signal
import subprocess
import sys
import time
import warnings
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

import multiuav
from multiuav.evaluation import evaluate_greedy_batched
from multiuav.fileio import atomic_write_text
from multiuav.metrics import failure_pct
from train.checkpoint import read_eval_csv, write_eval_csv
from train.config import TrainConfig
from train.envs import env_kwargs, make_env_fn, make_train_vec_env

__all__ = ["TrainingInterrupted", "run_directory", "summary", "train"]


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


def _policy_kwargs(config: TrainConfig, q_policy: bool = False) -> dict:
    from train.features import FourierFeatures, LatticeOneHot

    kwargs: dict = {"net_arch": list(config.net_arch)}
    if q_policy or config.dueling or config.q_offset != 0.0 or config.q_scale != 1.0 \
            or config.mask_blocked_moves:
        position_index = None
        if config.mask_blocked_moves:
            env = multiuav.parallel_env(**env_kwargs(config))
            slices = env.obs_codec.slices
            env.close()
            if "position" not in slices:
                raise ValueError("train config mask_blocked_moves needs the position in the "
                                 f"observation (obs_features {config.obs_features!r})")
            position_index = slices["position"].start
        kwargs.update(dueling=config.dueling, q_offset=config.q_offset, q_scale=config.q_scale,
                      position_index=position_index,
                      optimizer_kwargs={"fused": True})  # torch's one-kernel Adam step
    if config.input_encoding == "fourier" and config.fourier_frequencies:
        kwargs["features_extractor_class"] = FourierFeatures
        kwargs["features_extractor_kwargs"] = {"n_frequencies": config.fourier_frequencies}
    elif config.input_encoding == "onehot":
        shape = multiuav.get_scenario(config.scenario, config.scenario_overrides).area.shape
        kwargs["features_extractor_class"] = LatticeOneHot
        kwargs["features_extractor_kwargs"] = {"lattice_shape": tuple(shape)}
    return kwargs


def _build_model(config: TrainConfig, venv, q_policy: bool = False):
    """The config's DoubleDQN on ``venv``; ``q_policy``: use :class:`train.networks.QPolicy`
    even with a plain head (its output scale can then be set later)."""
    from stable_baselines3.common.utils import LinearSchedule

    from train.bridge import SlotReplayBuffer
    from train.double_dqn import DoubleDQN
    from train.vector import FlatSlotReplayBuffer

    learning_rate = config.learning_rate if config.learning_rate_final is None else \
        LinearSchedule(config.learning_rate, config.learning_rate_final, 1.0)
    from train.networks import QPolicy

    policy_kwargs = _policy_kwargs(config, q_policy)
    return DoubleDQN(
        QPolicy if "dueling" in policy_kwargs else "MlpPolicy", venv,
        learning_rate=learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=config.gamma, train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval, tau=config.target_tau,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        replay_buffer_class=FlatSlotReplayBuffer if config.env_backend == "batched"
        else SlotReplayBuffer,
        replay_buffer_kwargs={"n_steps": config.n_steps, "gamma": config.gamma},
        policy_kwargs=policy_kwargs,
        seed=config.seed, device="cpu", verbose=0,
    )


class TrainingInterrupted(Exception):
    """Training stopped on Ctrl-C after writing a checkpoint at ``step`` (resume continues it
    exactly)."""

    def __init__(self, run_dir: Path, step: int) -> None:
        super().__init__(f"training of {run_dir} interrupted at step {step}; checkpoint written")
        self.run_dir, self.step = run_dir, step


def run_directory(runs_dir: str | os.PathLike, name: str) -> Path:
    """``<runs_dir>/<name>``; a name that would leave ``runs_dir`` is rejected."""
    base = Path(runs_dir).resolve()
    path = (base / name).resolve()
    if path == base or base not in path.parents:
        raise ValueError(f"run name {name!r} must name a folder inside --runs-dir {runs_dir}")
    return Path(runs_dir) / name


_PUBLISHED = ("model.zip", "best_model.zip", "eval.csv")


def _saved_differences(run_dir: Path, config: TrainConfig, scenario_json: str) -> list[str]:
    """How the run folder's config, scenario and package version differ from this run's."""
    out = []
    try:
        saved = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        saved = None
    if saved is not None and saved != config.to_dict():
        keys = sorted(k for k in set(saved) | set(config.to_dict())
                      if saved.get(k) != config.to_dict().get(k))
        out.append("its config.json differs from the given config ("
                   + ", ".join(f"{k}: {saved.get(k)!r} -> {config.to_dict().get(k)!r}"
                               for k in keys) + ")")
    try:
        if (run_dir / "scenario.json").read_text() != scenario_json:
            out.append("its scenario.json differs from the scenario the config gives now "
                       "(a preset or the scenario code changed)")
    except OSError:
        pass
    try:
        version = json.loads((run_dir / "meta.json").read_text()).get("multiuav")
    except (OSError, ValueError):
        version = multiuav.__version__
    if version != multiuav.__version__:
        out.append(f"it was trained with multiuav {version}, this is {multiuav.__version__}")
    return out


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
    import torch

    from train.checkpoint import RunDir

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
    import torch

    from train.double_dqn import DoubleDQN

    run_dir = run.path
    checkpoint = run.latest()
    started_before = checkpoint is not None or any(
        (run_dir / name).is_file() for name in ("config.json", "model.zip"))
    if started_before and not resume:
        raise ValueError(f"run directory {run_dir} already holds a run; pass --resume to "
                         "continue it or choose another --name")
    if started_before:
        differences = _saved_differences(run_dir, config, scenario_json)
        if differences and not force:
            raise ValueError(f"cannot resume {run_dir}: " + "; ".join(differences)
                             + " (use another --name, or --force to continue it anyway)")
    if checkpoint is None:  # a fresh start: remove what an attempt without checkpoint left
        if (run_dir / "model.zip").is_file():
            warnings.warn(f"run directory {run_dir} has a model.zip but no complete checkpoint "
                          "(killed before its first one, or an older run layout): training it "
                          "again from the start", stacklevel=3)
        for stale in ("progress.csv", "eval.csv", "model.zip", "best_model.zip",
                      "replay_buffer.pkl", "meta.json"):
            (run_dir / stale).unlink(missing_ok=True)
        for events in run_dir.glob("events.out.tfevents.*"):
            events.unlink()
    atomic_write_text(run_dir / "config.json", json.dumps(config.to_dict(), indent=1))
    atomic_write_text(run_dir / "scenario.json", scenario_json)
    if checkpoint is None or force or not (run_dir / "meta.json").exists():
        atomic_write_text(run_dir / "meta.json", json.dumps(_meta(), indent=1))

    if checkpoint is not None:
        state = checkpoint.state()
        if state["num_timesteps"] >= config.total_timesteps and state["finished"]:
            run.publish(checkpoint, _PUBLISHED)
            _say(progress, f"run {run_dir} is finished ({state['num_timesteps']} of "
                           f"{config.total_timesteps} steps); nothing to train")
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
        history = _read_eval_csv(checkpoint.file("eval.csv"))
        _say(progress, f"resuming {run_dir} from its checkpoint at step {checkpoint.step}")
    else:
        state = {}
        venv = make_train_vec_env(config)  # config.env_backend: supersuit bridge or batched
        model = _build_model(config, venv)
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
        self.csv = _appending_csv(run.path / "progress.csv", state.get("progress_rows", 0))
        from stable_baselines3.common.logger import Logger, make_output_format

        self.logger = Logger(str(run.path), [self.csv,
                                             make_output_format("tensorboard", str(run.path))])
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
        import torch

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
                   "eval.csv": lambda path: _write_eval_csv(Path(path), self.history)}
        if getattr(self, "new_best", False):
            writers["best_model.zip"] = model.save
        elif self.best_file is not None:
            writers["best_model.zip"] = lambda path, src=self.best_file: shutil.copyfile(src,
                                                                                         path)
        self.new_best = False
        written = self.run.write(model.num_timesteps, writers, publish=_PUBLISHED)
        if written.file("best_model.zip").is_file():
            self.best_file = written.file("best_model.zip")

    # ------------------------------------------------------------------ the SB3 callback
    def callback(self, progress: bool):
        from train.callbacks import LoopCallback

        return LoopCallback(self, progress)

    def close_bar(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _appending_csv(path: Path, keep_rows: int):
    """A :class:`_AppendingCSV` (a subclass of SB3's ``KVWriter``, built on first use so that
    importing this module does not import SB3)."""
    from stable_baselines3.common.logger import KVWriter

    global _AppendingCSV
    if _AppendingCSV is None:
        _AppendingCSV = type("_AppendingCSV", (_AppendingCSVBase, KVWriter), {})
    return _AppendingCSV(path, keep_rows)


_AppendingCSV = None


class _AppendingCSVBase:
    """SB3's CSV log (``progress.csv``) continued across resumes: the first ``keep_rows`` data
    rows of an existing file are kept (those the checkpoint had seen; later rows came from a
    session that was killed and are written again), new rows are appended. Keys as in SB3's
    ``CSVOutputFormat``: a new key widens the header and every earlier row."""

    def __init__(self, path: Path, keep_rows: int) -> None:
        from stable_baselines3.common.logger import CSVOutputFormat

        lines = path.read_text().splitlines(keepends=True) if path.is_file() else []
        header, rows = (lines[0], lines[1:1 + keep_rows]) if lines and keep_rows else ("", [])
        rows = [r for r in rows if r.endswith("\n")]
        atomic_write_text(path, header + "".join(rows))
        self._format = CSVOutputFormat.__new__(CSVOutputFormat)
        self._format.file = open(path, "r+")  # noqa: SIM115 - closed by close()
        self._format.file.seek(0, os.SEEK_END)
        self._format.keys = header.rstrip("\n").split(",") if header else []
        self._format.separator, self._format.quotechar = ",", '"'
        self.n_rows = len(rows)

    def write(self, key_values, key_excluded, step: int = 0) -> None:
        self._format.write(key_values, key_excluded, step)
        self.n_rows += 1

    def close(self) -> None:
        self._format.close()


def summary(run_dir: str | os.PathLike) -> str:
    """The final and the best greedy evaluation of a run and where their models are."""
    run_dir = Path(run_dir)
    rows = _read_eval_csv(run_dir / "eval.csv")
    if not rows:
        return f"run {run_dir}: no evaluation yet"

    def line(row: dict) -> str:
        return (f"step {int(row['timesteps'])}: arrival {row['arrival_rate']:.3f}, radio "
                f"failures {row['failure_pct']:.2f} %, switches {row['switches']:.2f}, return "
                f"{row['episode_return']:.2f}")

    best = max(rows, key=lambda r: (r["arrival_rate"], r["episode_return"]))
    return "\n".join([f"run {run_dir} ({len(rows)} evaluations in {run_dir / 'eval.csv'})",
                      f"  final  {line(rows[-1])}  -> {run_dir / 'model.zip'}",
                      f"  best   {line(best)}  -> {run_dir / 'best_model.zip'}"])


_EVAL_FIELDS = ("timesteps", "arrival_rate", "failure_pct", "switches", "mean_steps",
                "episode_return", "n_agent_episodes", "wall_s", "exploration_rate")


def _write_eval_csv(path: Path, rows: list[dict]) -> None:
    write_eval_csv(path, rows, _EVAL_FIELDS)


def _read_eval_csv(path: Path) -> list[dict]:
    return read_eval_csv(path)
