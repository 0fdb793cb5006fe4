"""Off-the-shelf MARL baselines against the yardsticks: BenchMARL's IPPO, MAPPO, IQL and QMIX
and RLlib's PPO (one shared policy each) on the batched env, beside the exact optimum.

    python -m eval.marl_baselines --task paper paper_multi --frames 600000
        [--methods ippo mappo iql qmix rllib_ppo] [--eval-every 60000] [--episodes 8]

Tasks (the BenchMARL tasks of :mod:`multiuav.integrations.benchmarl`, smart, T3):

* ``paper``: one UAV; the yardstick is its exact optimum (``optimum``);
* ``paper_multi``: 4 UAVs, a destination each (``network_band``); the yardsticks are each UAV
  alone (``alone``, its one-UAV optimum) and the joint plan ``coordinated``
  (:func:`multiuav.optimum.coordinated_plan`).

Every BenchMARL method trains for ``--frames`` frames (a frame is one step of one episode of
N UAVs), RLlib's PPO for ``--rllib-frames`` (it steps the ParallelEnv one episode at a time),
with seed ``--seed``; every ``--eval-every`` frames its greedy policy flies the evaluation
episodes (seeds 2 000 000 + i, the yardsticks' episodes, disjoint from training) and the
% failures (failure steps over UAV-steps flown) and the arrival (UAVs that reached their
destination) are logged with the wall time. Written to ``--out`` (default
``results/marl-baselines``): ``<task>/<method>.csv`` (the curve), ``rows.json``,
``summary.md`` (last evaluation beside the yardsticks, ratio = learned / yardstick) and
``<task>.png`` (the curves with the yardsticks as lines). The env's reward is the paper's
(no arrival term); ``--shaped`` adds the progress shaping and arrival bonus of the project's
Double DQN configs (the penalty method for the paper's constraint to arrive). A finished
method's curve is kept and not trained again (``--force`` retrains).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from eval.multi_reference import draw_episodes
from multiuav.fileio import atomic_write_text, cli_errors, save_figure
from multiuav.metrics import failure_pct

TASKS = {"paper": "PAPER", "paper_multi": "PAPER_MULTI"}
BENCHMARL = ("ippo", "mappo", "iql", "qmix")
METHODS = (*BENCHMARL, "rllib_ppo")
EVAL_SEED_BASE = 2_000_000
CURVE_FIELDS = ("frames", "wall_s", "failure_pct", "arrival")
#: ``--shaped``: the reward terms of the project's Double DQN configs (train.config defaults).
SHAPED_REWARD = {"progress": 3.0, "arrival": 20.0}


# --------------------------------------------------------------------------- yardsticks


def yardsticks(task_config: dict, episodes: int, cache_dir=None) -> dict[str, float]:
    """% failures of the yardsticks on the evaluation episodes (exact expectations)."""
    from multiuav.optimum import coordinated_plan, single_uav_reference

    n = int(task_config["n_uavs"])
    seeds = range(EVAL_SEED_BASE, EVAL_SEED_BASE + episodes)
    sc, uavs = draw_episodes(task_config["scenario"], n, seeds, "smart",
                             task_config.get("threshold", "T3"), None, cache_dir)
    starts = [u["start_m"] for u in uavs]
    dests = [u["destination_m"] for u in uavs]
    alone = single_uav_reference(sc, starts, dests, "smart", cache_dir=cache_dir,
                                 progress=False)
    out = {"optimum" if n == 1 else "alone": failure_pct(alone.failures.sum(),
                                                         alone.steps.sum())}
    if n > 1:
        fails = steps = 0.0
        for seed in seeds:
            mine = [u for u in uavs if u["episode_seed"] == seed]
            plan = coordinated_plan(sc, [u["start_m"] for u in mine],
                                    [u["destination_m"] for u in mine], cache_dir=cache_dir)
            fails += float(plan.expected["failures"].sum())
            steps += float(plan.expected["steps"].sum())
        out["coordinated"] = failure_pct(fails, steps)
    return out


# --------------------------------------------------------------------------- evaluation


def fly(act: Callable[[np.ndarray, np.ndarray], np.ndarray], task_config: dict,
        episodes: int) -> tuple[float, float]:
    """(% failures, arrival) of ``act(obs (E, N, D), mask (E, N, A)) -> actions (E, N)`` on the
    evaluation episodes, each flown once to its end in the batched env."""
    import multiuav

    cfg = dict(task_config)
    env = multiuav.vector_env(cfg.pop("scenario"), num_envs=episodes, n_uavs=cfg.pop("n_uavs"),
                              **cfg)
    obs, _ = env.reset(seed=EVAL_SEED_BASE)
    live = np.ones(episodes, dtype=bool)
    fails = flown = arrived = 0
    for _ in range(env.max_cycles):
        actions = act(obs, env.legal_actions())
        obs, _, term, _, infos = env.step(actions)
        acted = infos["active"] & live[:, None]
        flown += int(acted.sum())
        fails += int((infos["failure"] & acted).sum())
        arrived += int((term & acted).sum())
        live &= ~infos["_final_obs"]
        if not live.any():
            break
    return failure_pct(fails, flown), arrived / (episodes * env.n_uavs)


def _torch_act(policy, group: str):
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    def act(obs, mask):
        b, n = obs.shape[:2]
        td = TensorDict({group: TensorDict({
            "observation": torch.as_tensor(obs), "action_mask": torch.as_tensor(mask)},
            batch_size=(b, n))}, batch_size=(b,))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return policy(td)[group, "action"].numpy().astype(np.int64)

    return act


# --------------------------------------------------------------------------- learners


def _benchmarl(method: str, task_name: str, config: dict, frames: int, eval_every: int,
               episodes: int, seed: int, log) -> list[dict]:
    import functools
    import tempfile

    from eval.marl_callback import GreedyEvaluation
    from multiuav.integrations.benchmarl import MultiUAVTask, experiment

    task = MultiUAVTask[TASKS[task_name]].get_task(config)
    per_batch = 6_000
    evaluation = GreedyEvaluation(functools.partial(_fly_policy, config=task.config,
                                                    episodes=episodes),
                                  max(eval_every // per_batch, 1), frames,
                                  f"{task_name} {method}", log)
    with tempfile.TemporaryDirectory() as folder:
        exp = experiment(
            method, task, seed=seed, max_n_frames=frames, evaluation=False,
            save_folder=folder, lr=3e-4,
            on_policy_collected_frames_per_batch=per_batch, on_policy_n_envs_per_worker=60,
            on_policy_minibatch_size=1_000, on_policy_n_minibatch_iters=4,
            off_policy_collected_frames_per_batch=per_batch, off_policy_n_envs_per_worker=60,
            off_policy_n_optimizer_steps=200, off_policy_train_batch_size=256,
            off_policy_memory_size=200_000, exploration_anneal_frames=frames // 2,
            callbacks=[evaluation])
        exp.run()
    return evaluation.curve


def _fly_policy(policy, config: dict, episodes: int) -> tuple[float, float]:
    return fly(_torch_act(policy, "uav"), config, episodes)


def _rllib(task_name: str, config: dict, frames: int, eval_every: int, episodes: int,
           seed: int, log) -> list[dict]:
    import ray
    import torch
    from ray.rllib.algorithms.ppo import PPOConfig

    from multiuav.integrations.benchmarl import MultiUAVTask
    from multiuav.integrations.rllib import register

    task = MultiUAVTask[TASKS[task_name]].get_task(config)
    started = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    batch = 4_000
    config = (PPOConfig()
              .environment(register(), env_config=dict(task.config))
              .multi_agent(policies={"shared"},
                           policy_mapping_fn=lambda agent_id, *a, **k: "shared")
              .env_runners(num_env_runners=0, rollout_fragment_length="auto")
              .training(train_batch_size_per_learner=batch, minibatch_size=500,
                        num_epochs=5, lr=3e-4)
              .debugging(seed=seed))
    algo = config.build_algo()
    curve: list[dict] = []
    try:
        module = algo.get_module("shared")

        def act(obs, mask):
            b, n, d = obs.shape
            with torch.no_grad():
                out = module.forward_inference({"obs": torch.as_tensor(obs.reshape(b * n, d))})
            logits = out["action_dist_inputs"].numpy()
            return logits.argmax(axis=1).reshape(b, n).astype(np.int64)

        done_frames, next_eval = 0, eval_every
        while done_frames < frames:
            result = algo.train()
            done_frames = int(result.get("num_env_steps_sampled_lifetime", done_frames + batch))
            if done_frames >= next_eval or done_frames >= frames:
                next_eval += eval_every
                module = algo.get_module("shared")
                pct, arrival = fly(act, task.config, episodes)
                curve.append({"frames": done_frames, "wall_s": time.perf_counter() - started,
                              "failure_pct": pct, "arrival": arrival})
                log(f"{task_name} rllib_ppo: {done_frames} frames, {pct:.2f} % failures, "
                    f"arrival {arrival:.3f}, {curve[-1]['wall_s']:.0f} s")
    finally:
        algo.stop()
        ray.shutdown()
    return curve


# --------------------------------------------------------------------------- output


def _write_curve(path: Path, curve: list[dict]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CURVE_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in curve:
        writer.writerow({k: (f"{row[k]:.6g}" if isinstance(row[k], float) else row[k])
                         for k in CURVE_FIELDS})
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, buf.getvalue())


def _read_curve(path: Path) -> list[dict]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows or set(rows[0]) != set(CURVE_FIELDS):
        raise ValueError(f"{path}: not a baseline curve (columns {CURVE_FIELDS})")
    return [{"frames": int(r["frames"]), "wall_s": float(r["wall_s"]),
             "failure_pct": float(r["failure_pct"]), "arrival": float(r["arrival"])}
            for r in rows]


def summary_markdown(result: dict) -> str:
    lines = ["| task | method | frames | wall s | learned % failures | arrival | yardstick | "
             "yardstick % failures | ratio |", "|---|---|---|---|---|---|---|---|---|"]
    for task, entry in result["tasks"].items():
        for method, curve in entry["curves"].items():
            last = curve[-1]
            for name, value in entry["yardsticks"].items():
                lines.append(f"| {task} | {method} | {last['frames']} | {last['wall_s']:.0f} | "
                             f"{last['failure_pct']:.2f} | {last['arrival']:.3f} | {name} | "
                             f"{value:.2f} | {last['failure_pct'] / max(value, 1e-9):.2f}× |")
    return "\n".join(lines) + "\n"


def figure(task: str, entry: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for method, curve in entry["curves"].items():
        x = [r["frames"] for r in curve]
        ax.plot(x, [r["failure_pct"] for r in curve], marker="o", ms=3, label=method)
        ax2.plot(x, [r["arrival"] for r in curve], marker="o", ms=3, label=method)
    for (name, value), style in zip(entry["yardsticks"].items(), ("-", "--"), strict=False):
        ax.axhline(value, color="k", ls=style, lw=1, label=name)
    ax.set(xlabel="frames", ylabel="% failures (greedy)", title=f"{task}: % failures")
    ax2.set(xlabel="frames", ylabel="arrival", ylim=(-0.02, 1.02), title=f"{task}: arrival")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.marl_baselines",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--task", nargs="+", choices=sorted(TASKS), default=sorted(TASKS))
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--frames", type=int, default=600_000, help="BenchMARL's budget")
    parser.add_argument("--rllib-frames", type=int, default=300_000,
                        help="RLlib's budget (it steps the ParallelEnv one episode at a time)")
    parser.add_argument("--eval-every", type=int, default=60_000)
    parser.add_argument("--episodes", type=int, default=8, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/marl-baselines")
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--force", action="store_true", help="retrain finished methods")
    parser.add_argument("--shaped", action="store_true",
                        help="train on the reward of the project's Double DQN configs: the "
                             "paper's plus progress shaping 3 and arrival bonus 20 (the "
                             "penalty method for arriving); written as <task>_shaped")
    args = parser.parse_args(argv)
    if min(args.frames, args.rllib_frames, args.eval_every, args.episodes) < 1:
        parser.error("--frames, --rllib-frames, --eval-every and --episodes must be >= 1")
    out = Path(args.out)
    log = _log
    from multiuav.integrations.benchmarl import MultiUAVTask

    result = {"frames": args.frames, "rllib_frames": args.rllib_frames, "seed": args.seed,
              "episodes": args.episodes, "tasks": {}}
    for task_name in args.task:
        config = MultiUAVTask[TASKS[task_name]].get_from_yaml().config
        task = task_name
        if args.shaped:
            config = {**config, "reward": dict(SHAPED_REWARD)}
            task = f"{task_name}_shaped"
        entry = {"config": config, "yardsticks": yardsticks(config, args.episodes,
                                                             args.cache_dir), "curves": {}}
        log(f"{task}: yardsticks " + ", ".join(f"{k} {v:.2f} %" for k, v in
                                               entry["yardsticks"].items()))
        for method in args.methods:
            path = out / task / f"{method}.csv"
            budget = args.rllib_frames if method == "rllib_ppo" else args.frames
            if path.is_file() and not args.force:
                curve = _read_curve(path)
                if curve[-1]["frames"] >= budget:
                    log(f"{task} {method}: kept {path}")
                    entry["curves"][method] = curve
                    continue
            if method == "rllib_ppo":
                curve = _rllib(task_name, config, budget, args.eval_every, args.episodes,
                               args.seed, log)
            else:
                curve = _benchmarl(method, task_name, config, args.frames, args.eval_every,
                                   args.episodes, args.seed, log)
            _write_curve(path, curve)
            entry["curves"][method] = curve
        result["tasks"][task] = entry
        figure(task, entry, out / f"{task}.png")
    atomic_write_text(out / "rows.json", json.dumps(result, indent=1) + "\n")
    md = summary_markdown(result)
    atomic_write_text(out / "summary.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
