"""Trained models as policies with the same ``predict`` interface as the scripted ones.

``predict(observation, state=None, episode_start=None, deterministic=True)`` →
``(actions, state)`` (SB3's ``PolicyPredictor`` protocol), so evaluation never branches on the
kind of policy.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from train.config import TrainConfig
from train.rundir import check_finished

__all__ = ["RandomPolicy", "TrainedPolicy"]


class TrainedPolicy:
    """A saved :class:`~train.double_dqn.DoubleDQN` model, greedy by default."""

    def __init__(self, model, config=None, unfinished: str | None = None) -> None:
        self.model = model
        self.config = config
        self.unfinished = unfinished
        """None, or why the run it comes from is not finished (loaded with
        ``allow_unfinished``)."""

    @classmethod
    def load(cls, path: str | Path, checkpoint: str = "final",
             allow_unfinished: bool = False) -> TrainedPolicy:
        """From a run directory or a ``.zip`` file.

        A run directory must hold a finished run (its ``manifest.json``, :mod:`train.rundir`):
        an unfinished or altered one raises :class:`~train.rundir.UnfinishedRunError`, unless
        ``allow_unfinished`` (then a warning is printed and kept in :attr:`unfinished`).

        In a run directory ``checkpoint="final"`` (default) loads ``model.zip``, the model at
        the end of training — the one the evaluation grids score (``eval.tasks.train_eval``) —
        and ``checkpoint="best"`` loads ``best_model.zip``, the best greedy evaluation of the
        training loop (on its own seeds, ``eval_seed_base + i``).
        """
        from train.double_dqn import DoubleDQN  # SB3 is the train extra: RandomPolicy needs none

        if checkpoint not in ("final", "best"):
            raise ValueError(f"checkpoint must be 'final' or 'best', got {checkpoint!r}")
        path = Path(path)
        config = None
        unfinished = None
        if path.is_dir():
            unfinished = check_finished(path, allow_unfinished)
            if (path / "config.json").is_file():
                config = TrainConfig.from_dict(json.loads((path / "config.json").read_text()))
            name = "model.zip" if checkpoint == "final" else "best_model.zip"
            if not (path / name).is_file():
                raise ValueError(f"no {name} in run directory {path} (no checkpoint yet?)")
            path = path / name
        elif not path.is_file():
            raise ValueError(f"no such model file or run directory: {str(path)!r}")
        return cls(DoubleDQN.load(path, device="cpu"), config, unfinished)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.model.predict(observation, state, episode_start, deterministic)


class RandomPolicy:
    """Uniform random actions (a reference for tests and figures)."""

    def __init__(self, n_actions: int, seed: int = 0) -> None:
        self.n_actions = n_actions
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        n = np.asarray(observation).reshape(-1, np.asarray(observation).shape[-1]).shape[0]
        return self.rng.integers(self.n_actions, size=n), state
