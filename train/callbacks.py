"""The SB3 callback of :func:`train.run.train`: SB3's training events handed to the training
loop (:class:`train.run._Loop`, which this module does not import): the progress bar, the
episode monitor, and the evaluations and checkpoints at rollout boundaries — the one point where
model, optimizer, replay buffer, env copies and every generator are consistent.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback
from tqdm.auto import tqdm

__all__ = ["LoopCallback"]


class LoopCallback(BaseCallback):
    """Hands SB3's training events to ``loop`` (a :class:`train.run._Loop`)."""

    def __init__(self, loop, progress: bool) -> None:
        super().__init__()
        self.loop, self.progress = loop, progress

    def _on_training_start(self) -> None:
        if self.progress:
            config = self.loop.config
            self.loop.bar = tqdm(total=config.total_timesteps, initial=self.model.num_timesteps,
                                 desc=config.name, unit="step", dynamic_ncols=True)

    def _on_rollout_start(self) -> None:
        self.loop.at_rollout_start(self.model.num_timesteps)

    def _on_step(self) -> bool:
        loop = self.loop
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is not None:
                loop.episodes.append(ep)
        if loop.bar is not None:
            loop.bar.n = min(self.num_timesteps, loop.config.total_timesteps)
        return True
