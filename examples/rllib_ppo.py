"""PPO with RLlib: one policy shared by every UAV (``policy_mapping_fn`` maps every agent to
``"shared"``), on ``paper-multi`` with 4 UAVs by default.

The env creator is :func:`multiuav.integrations.rllib.make_env`, registered as ``"multiuav"``;
``env_config`` holds ``multiuav.parallel_env``'s arguments. Each iteration prints the mean
episode return, the episodes finished and the env steps sampled so far.

    python examples/rllib_ppo.py --iterations 12
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper-multi")
    parser.add_argument("--n-uavs", type=int, default=4)
    parser.add_argument("--iterations", type=int, default=12)
    parser.add_argument("--batch", type=int, default=4_000, help="env steps per iteration")
    parser.add_argument("--env-runners", type=int, default=0,
                        help="remote env runners (0: sample in this process; Ray nices its "
                             "workers, which starve on a busy machine)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig

    from multiuav.integrations.rllib import register

    started = time.perf_counter()
    ray.init(num_cpus=max(args.env_runners, 1) + 1, include_dashboard=False,
             log_to_driver=False)
    name = register()
    config = (PPOConfig()
              .environment(name, env_config={"scenario": args.scenario,
                                             "n_uavs": args.n_uavs})
              .multi_agent(policies={"shared"},
                           policy_mapping_fn=lambda agent_id, *a, **k: "shared")
              .env_runners(num_env_runners=args.env_runners,
                           rollout_fragment_length="auto")
              .training(train_batch_size_per_learner=args.batch,
                        minibatch_size=min(500, args.batch), num_epochs=5, lr=3e-4)
              .debugging(seed=args.seed))
    algo = config.build_algo()
    try:
        for i in range(args.iterations):
            result = algo.train()
            runners = result.get("env_runners", {})
            ret = runners.get("episode_return_mean", float("nan"))
            print(f"iteration {i + 1}: return {ret:.2f}, "
                  f"{runners.get('num_episodes', 0)} episodes, "
                  f"{int(result.get('num_env_steps_sampled_lifetime', 0))} env steps, "
                  f"{time.perf_counter() - started:.0f} s", flush=True)
    finally:
        algo.stop()
        ray.shutdown()


if __name__ == "__main__":
    main()
