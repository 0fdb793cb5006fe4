"""Training throughput: env slot-steps/s and gradient updates/s of parameter-shared DDQN.

    python benchmarks/bench_train.py [--steps 30000] [--repeats 3] [--cases today batched dyna]
    python benchmarks/bench_train.py --cases today dyna-run --repeats 1   # a whole shipped run

``today``: N = 1 (`paper`, 4 env copies = 4 slots) and N = 8 (`paper-multi`, 1 copy = 8 slots)
through the SuperSuit bridge (``env_backend="supersuit"``). ``batched``: N = 1 through the
batched env (``env_backend="batched"``) with 4 rows (the same algorithm as today: one
gradient step per 4 vector steps = per 16 slot-steps) and with 64 / 256 rows (one gradient
step per 256 / 1 024 slot-steps: a lower replay ratio, so more slot-steps per update). The
default TrainConfig hyperparameters otherwise. Each run reports the share of its wall time in
the env (``VecEnv.step_wait``) and in the learner (``DQN.train``: sampling + gradient steps);
the rest is SB3's loop (action selection, replay writes, callbacks). ``dyna``: the Dyna DDQN
of ``train.dyna`` with the shipped ``dyna/paper_smart_T3`` settings (8 192 flights, 12 gradient
steps per flight step, replanning every 2 M measurements) for ``--dyna-measurements`` slot-steps
(default 6 M) without the evaluations and the polishing phase, timed in its steady state (from
the first gradient step, which follows the first plan at 2 M measurements, to the end):
slot-steps/s (measurements per wall second), gradient updates/s and the shares of the flights
and of the updates in that phase; the full 30 M-measurement runs (with their evaluations and
polishing) and their distance to the optimum are in README "Training". ``dyna-run``: one
whole shipped run (``--dyna-config``, default ``dyna/paper_smart_T2``: all its measurements,
evaluations, replans and polishing, as ``python -m train.dyna`` runs it, about 10 minutes)
timed end to end: measurements per wall second of the whole run, and the greedy arrival and
% failures of its last evaluation (100 seeds; README "Training" has the 200-seed numbers
beside the optimum). Medians over repeats; the ratio to today's N = 1 path is printed when
both run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # train/ lives beside the package

from train.config import TrainConfig
from train.envs import make_train_vec_env
from train.model import build_model


def _timed(obj, name: str, clock: list) -> None:
    """Wrap ``obj.name`` to add its wall time to ``clock[0]``."""
    inner = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            clock[0] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def _measure(config: TrainConfig, steps: int) -> tuple[float, float, float, float]:
    """(slot-steps/s, gradient updates/s, env share, learner share) of ``steps`` slot-steps."""
    import torch

    torch.set_num_threads(config.torch_threads)
    venv = make_train_vec_env(config)
    model = build_model(config, venv)
    model.learn(config.learning_starts + 1_000 + venv.num_envs)  # warm up past learning_starts
    env_clock, learn_clock = [0.0], [0.0]
    _timed(venv, "step_wait", env_clock)
    _timed(model, "train", learn_clock)
    start_steps, start_updates = model.num_timesteps, model._n_updates
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    return ((model.num_timesteps - start_steps) / seconds,
            (model._n_updates - start_updates) / seconds,
            env_clock[0] / seconds, learn_clock[0] / seconds)


CASES = {
    "today": {
        "N=1 supersuit, 4 copies": TrainConfig(scenario="paper", n_uavs=1, n_copies=4),
        "N=8 supersuit, 1 copy": TrainConfig(scenario="paper-multi", n_uavs=8, n_copies=1),
    },
    "batched": {
        f"N=1 batched, {b} rows": TrainConfig(scenario="paper", n_uavs=1, n_copies=b,
                                              env_backend="batched")
        for b in (4, 64, 256)
    },
}


def _measure_dyna(measurements: int) -> tuple[float, float, float, float]:
    """(slot-steps/s, gradient updates/s, flight share, update share) of one Dyna run."""
    import csv
    import tempfile

    from train.double_dqn import DoubleDQN
    from train.dyna import DynaConfig, train_dyna
    from train.dyna.flights import Flights

    config = DynaConfig.from_file("dyna/paper_smart_T3").replace(
        measurements=measurements, eval_every=measurements, eval_plan=False, polish_updates=0)
    originals = Flights.step, DoubleDQN.fit_q_values
    flight_clock, update_clock, flights_done = [0.0], [0.0], [0]
    started, ended = [None], [0.0]
    step, fit = originals

    def timed_step(self, actions):  # flights: count and time them once learning runs
        t0 = time.perf_counter()
        try:
            return step(self, actions)
        finally:
            if started[0] is not None:
                flight_clock[0] += time.perf_counter() - t0
                flights_done[0] += self.n

    def timed_fit(self, *args, **kwargs):
        t0 = time.perf_counter()
        if started[0] is None:
            started[0] = t0
        try:
            return fit(self, *args, **kwargs)
        finally:
            ended[0] = time.perf_counter()
            update_clock[0] += ended[0] - t0

    Flights.step, DoubleDQN.fit_q_values = timed_step, timed_fit
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run = train_dyna(config, runs_dir=tmp, progress=False)
            seconds = ended[0] - started[0]  # first to last gradient step: no evaluation
            with (run / "eval.csv").open() as fh:
                row = list(csv.DictReader(fh))[-1]
    finally:
        Flights.step, DoubleDQN.fit_q_values = originals
    updates = float(row["gradient_steps"])
    return (flights_done[0] / seconds, updates / seconds, flight_clock[0] / seconds,
            update_clock[0] / seconds)


def _measure_dyna_run(config_name: str) -> tuple[float, float, float, float]:
    """(slot-steps/s, wall s, last greedy arrival, last % failures) of one whole run."""
    import csv
    import tempfile

    from train.dyna import DynaConfig, train_dyna

    config = DynaConfig.from_file(config_name)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = train_dyna(config, runs_dir=tmp, progress=False)
        seconds = time.perf_counter() - t0
        with (run / "eval.csv").open() as fh:
            row = list(csv.DictReader(fh))[-1]
    return (float(row["timesteps"]) / seconds, seconds, float(row["arrival_rate"]),
            float(row["failure_pct"]))


def _medians(measure, repeats: int) -> list[float]:
    """Per returned quantity, the median over ``repeats`` calls of ``measure()``."""
    runs = [measure() for _ in range(repeats)]
    return [statistics.median(r[i] for r in runs) for i in range(len(runs[0]))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", nargs="+", default=list(CASES),
                        choices=[*CASES, "dyna", "dyna-run"])
    parser.add_argument("--dyna-measurements", type=int, default=6_000_000,
                        help="slot-steps of the dyna case (default 6 M)")
    parser.add_argument("--dyna-config", default="dyna/paper_smart_T2",
                        help="the dyna-run case's config (default dyna/paper_smart_T2)")
    args = parser.parse_args()
    print(f"{args.steps} slot-steps per run, median of {args.repeats}")
    today = None
    for group in args.cases:
        if group == "dyna":
            rate, updates, flights, learn = _medians(
                partial(_measure_dyna, args.dyna_measurements), args.repeats)
            ratio = f"  = {rate / today:.1f}x today's N=1" if today else ""
            print(f"  {'N=1 Dyna DDQN, 8192 flights':26s} {rate:8,.0f} slot-steps/s "
                  f"{updates:6,.0f} gradient updates/s ({args.dyna_measurements:,} "
                  f"measurements)  flights {flights:4.0%}  updates {learn:4.0%}{ratio}")
            continue
        if group == "dyna-run":
            rate, seconds, arrival, fail = _medians(partial(_measure_dyna_run, args.dyna_config),
                                                    args.repeats)
            ratio = f"  = {rate / today:.1f}x today's N=1" if today else ""
            print(f"  {'N=1 Dyna DDQN, whole run':26s} {rate:8,.0f} slot-steps/s over "
                  f"{seconds:,.0f} s ({args.dyna_config}: evaluations, replans, polishing "
                  f"included; last greedy arrival {arrival:.2f}, {fail:.2f} % failures)"
                  f"{ratio}")
            continue
        for label, config in CASES[group].items():
            steps = max(args.steps, 20 * config.n_copies * config.n_uavs)
            rate, updates, env, learn = _medians(partial(_measure, config, steps), args.repeats)
            if group == "today" and config.n_uavs == 1:
                today = rate
            per_update = config.train_freq * config.n_copies * config.n_uavs
            print(f"  {label:26s} {rate:8,.0f} slot-steps/s {updates:6,.0f} gradient updates/s "
                  f"(1 per {per_update} slot-steps)  env {env:4.0%}  learner {learn:4.0%}")


if __name__ == "__main__":
    main()
