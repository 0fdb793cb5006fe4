"""MAPPO with BenchMARL on the batched env: one policy shared by every UAV, a centralised
critic, on the ``PAPER_MULTI`` task (4 UAVs, a destination each, smart band switching, T3).

BenchMARL's ``num_envs`` is the env's batch: one collector steps ``--num-envs`` episodes of N
UAVs at once (``multiuav.integrations.torchrl.MultiUAVTorchEnv``). BenchMARL prints the mean
return per iteration; at the end this prints % failures and arrival of the greedy policy on
``--eval-episodes`` episodes. ``--algorithm`` takes any of ippo, mappo, iql, qmix, vdn, masac,
isac; ``--task`` tiny, paper, paper_multi.

    python examples/benchmarl_mappo.py --frames 120000
"""

from __future__ import annotations

import argparse
import tempfile
import time

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from multiuav.integrations.benchmarl import ALGORITHMS, MultiUAVTask, experiment
from multiuav.integrations.torchrl import MultiUAVTorchEnv


def greedy(exp, task, episodes: int, seed: int) -> tuple[float, float]:
    """% failures over the UAV-steps flown and the arrival of the greedy policy, over
    ``episodes`` episodes (one batch row each, stepped until every episode ended)."""
    env = MultiUAVTorchEnv(num_envs=episodes, seed=seed, **task.config)
    policy = exp.policy
    td = env.reset()
    flown = fails = arrived = 0
    live = torch.ones(episodes, dtype=torch.bool)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(env.max_cycles):
            td = policy(td)
            td = env.step(td)
            acted = td[env.group, "mask"] & live[:, None]
            flown += int(acted.sum())
            fails += int((td["next", env.group, "info", "failure"] & acted).sum())
            arrived += int((td["next", env.group, "terminated"][..., 0] & acted).sum())
            live &= ~td["next", "done"][:, 0]
            if not live.any():
                break
            td = step_mdp(td)
    return 100.0 * fails / max(flown, 1), arrived / (episodes * env.n_agents)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algorithm", default="mappo", choices=ALGORITHMS)
    parser.add_argument("--task", default="paper_multi",
                        choices=[t.name.lower() for t in MultiUAVTask])
    parser.add_argument("--frames", type=int, default=120_000, help="frames to train")
    parser.add_argument("--frames-per-batch", type=int, default=12_000)
    parser.add_argument("--num-envs", type=int, default=60)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    task = MultiUAVTask[args.task.upper()].get_from_yaml()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        exp = experiment(
            args.algorithm, task, seed=args.seed, max_n_frames=args.frames,
            evaluation=False, save_folder=folder,
            on_policy_collected_frames_per_batch=args.frames_per_batch,
            on_policy_n_envs_per_worker=args.num_envs, on_policy_minibatch_size=1_000,
            on_policy_n_minibatch_iters=4,
            off_policy_collected_frames_per_batch=args.frames_per_batch,
            off_policy_n_envs_per_worker=args.num_envs, off_policy_n_optimizer_steps=100,
            lr=3e-4)
        exp.run()
    pct, arrival = greedy(exp, task, args.eval_episodes, seed=2_000_000)
    print(f"{args.algorithm} on {args.task}: {exp.total_frames} frames, "
          f"{time.perf_counter() - started:.0f} s; greedy policy on {args.eval_episodes} "
          f"episodes: {pct:.2f} % failures, arrival {arrival:.3f}")


if __name__ == "__main__":
    main()
