"""The BenchMARL callback of :mod:`eval.marl_baselines`: the greedy policy flown on the
evaluation episodes every few collected batches (a module of its own: BenchMARL pickles its
callbacks, so the class must be importable, and it needs the ``benchmarl`` extra)."""

from __future__ import annotations

import time

from benchmarl.experiment.callback import Callback

__all__ = ["GreedyEvaluation"]


class GreedyEvaluation(Callback):
    """Every ``every`` collected batches, and at the last, ``evaluate(policy)`` -> (% failures,
    arrival) is logged in ``curve`` with the frames collected and the wall time."""

    def __init__(self, evaluate, every: int, frames: int, label: str, log=print) -> None:
        super().__init__()
        self.evaluate, self.every, self.frames = evaluate, every, frames
        self.label, self.log = label, log
        self.curve: list[dict] = []
        self.started = time.perf_counter()

    def on_batch_collected(self, batch) -> None:
        exp = self.experiment
        done = exp.n_iters_performed + 1  # total_frames counts this batch already
        if done % self.every and exp.total_frames < self.frames:
            return
        pct, arrival = self.evaluate(exp.policy)
        row = {"frames": int(exp.total_frames), "wall_s": time.perf_counter() - self.started,
               "failure_pct": pct, "arrival": arrival}
        self.curve.append(row)
        self.log(f"{self.label}: {row['frames']} frames, {pct:.2f} % failures, arrival "
                 f"{arrival:.3f}, {row['wall_s']:.0f} s")
