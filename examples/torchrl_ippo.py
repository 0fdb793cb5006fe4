"""IPPO in plain TorchRL on the batched env: one policy and one critic shared by every UAV.

``MultiUAVTorchEnv`` steps B episodes of N UAVs as one batch; a ``SyncDataCollector`` gathers
``--frames-per-batch`` frames, GAE runs on each UAV's own done flags (a UAV that arrives stops,
the others fly on), and ``ClipPPOLoss`` trains a ``MultiAgentMLP`` policy (masked categorical:
blocked moves are never drawn) and critic with parameters shared across the UAVs. Each
iteration prints the batch's mean reward per UAV-step, % failures over the UAV-steps flown and
the share of finished UAVs that arrived.

    python examples/torchrl_ippo.py --scenario paper-multi --n-uavs 4 --iterations 30
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import SyncDataCollector
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from multiuav.integrations.torchrl import MultiUAVTorchEnv


def build(env: MultiUAVTorchEnv, hidden: int):
    g = env.group
    n_obs = env.observation_spec[g, "observation"].shape[-1]
    n_act = env.full_action_spec_unbatched[g, "action"].space.n
    policy_net = MultiAgentMLP(n_obs, n_act, n_agents=env.n_agents, centralised=False,
                               share_params=True, depth=2, num_cells=hidden,
                               activation_class=nn.Tanh)
    policy = ProbabilisticActor(
        TensorDictModule(policy_net, in_keys=[(g, "observation")], out_keys=[(g, "logits")]),
        in_keys={"logits": (g, "logits"), "mask": (g, "action_mask")},
        out_keys=[(g, "action")], distribution_class=MaskedCategorical,
        return_log_prob=True, log_prob_key=(g, "sample_log_prob"),
        spec=env.full_action_spec_unbatched[g, "action"])
    critic_net = MultiAgentMLP(n_obs, 1, n_agents=env.n_agents, centralised=False,
                               share_params=True, depth=2, num_cells=hidden,
                               activation_class=nn.Tanh)
    critic = TensorDictModule(critic_net, in_keys=[(g, "observation")],
                              out_keys=[(g, "state_value")])
    return policy, critic


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper-multi")
    parser.add_argument("--n-uavs", type=int, default=4)
    parser.add_argument("--num-envs", type=int, default=64, help="episodes in the batch")
    parser.add_argument("--frames-per-batch", type=int, default=12_800)
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--minibatch", type=int, default=1_600, help="frames per minibatch")
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)
    env = MultiUAVTorchEnv(args.scenario, num_envs=args.num_envs, n_uavs=args.n_uavs,
                           seed=args.seed)
    g = env.group
    policy, critic = build(env, args.hidden)
    collector = SyncDataCollector(env, policy, frames_per_batch=args.frames_per_batch,
                                  total_frames=args.frames_per_batch * args.iterations)
    loss = ClipPPOLoss(policy, critic, clip_epsilon=0.2, entropy_coeff=0.01,
                       normalize_advantage=False)
    loss.set_keys(reward=(g, "reward"), action=(g, "action"),
                  sample_log_prob=(g, "sample_log_prob"), value=(g, "state_value"),
                  done=(g, "done"), terminated=(g, "terminated"))
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=True)
    gae.set_keys(reward=(g, "reward"), value=(g, "state_value"), done=(g, "done"),
                 terminated=(g, "terminated"))
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)
    started = time.perf_counter()
    for i, batch in enumerate(collector):
        flat = batch.reshape(-1)
        with torch.no_grad():
            gae(flat)
        for _ in range(args.epochs):
            for idx in torch.randperm(flat.shape[0]).split(args.minibatch):
                out = loss(flat[idx])
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
        acted = batch[g, "mask"]
        fail = batch["next", g, "info", "failure"] & acted
        term = batch["next", g, "terminated"][..., 0] & acted
        ended = (batch["next", g, "done"][..., 0] & acted).sum()
        reward = batch["next", g, "reward"][..., 0][acted].mean()
        print(f"iteration {i + 1}: reward/step {float(reward):.3f}, failures "
              f"{100 * float(fail.sum()) / max(int(acted.sum()), 1):.2f} %, arrival "
              f"{float(term.sum()) / max(int(ended), 1):.3f} ({int(ended)} UAVs finished), "
              f"{time.perf_counter() - started:.0f} s", flush=True)
    collector.shutdown()


if __name__ == "__main__":
    main()
