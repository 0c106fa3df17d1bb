"""Train multi-agent PPO with TorchRL on uavsim's PettingZoo env (one policy shared by the UAVs), then compare it.

    python examples/train_torchrl_ppo.py --out trained-torchrl

1. ``PettingZooWrapper(env=parallel_env(normalize=True), use_mask=True, done_on_any=False)``: the agents
   ``uav_*`` form the group ``uav``; ``use_mask`` because a terminated UAV leaves; the action mask masks a
   ``MaskedCategorical``. Actor and critic are ``MultiAgentMLP``s with shared parameters.
2. ``Collector`` + ``ClipPPOLoss`` with GAE, for ``--frames`` env steps (one thread); the actor's
   weights are saved as ``OUT/actor.pt`` (a state dict: loading it runs no code).
3. ``uavsim compare -p train_torchrl_ppo --modes 0,4,6``: this file's ``uavsim_policies`` registers the actor.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from uavsim import Policy, hookimpl
from uavsim.env.extras import install_hint

HERE = Path(__file__).resolve().parent
MODEL = "UAVSIM_TORCHRL_MODEL"
FIELDS, ACTIONS, WIDTH = 7, 5, 64


def actor_net(n_agents: int):
    import torch
    from torchrl.modules import MultiAgentMLP

    return MultiAgentMLP(n_agent_inputs=FIELDS, n_agent_outputs=ACTIONS, n_agents=n_agents, centralised=False,
                         share_params=True, depth=2, num_cells=WIDTH, activation_class=torch.nn.Tanh)


@hookimpl
def uavsim_policies():
    """The trained actor as a policy object: the most likely allowed action on the normalised observations."""
    try:
        import torch
        import torchrl  # noqa: F401  (actor_net's)
    except ImportError as exc:  # `uavsim compare -p train_torchrl_ppo` without the library: the line names the extra
        raise ImportError(f"needs {exc.name} (not installed): {install_hint('torchrl')}") from None

    torch.set_num_threads(1)
    net = actor_net(1)  # shared parameters: one agent's net serves every UAV
    net.load_state_dict(torch.load(os.environ.get(MODEL, "trained-torchrl/actor.pt"), weights_only=True))

    def act(obs):
        with torch.no_grad():
            logits = net(torch.as_tensor(obs["observation"])[:, None, :])[:, 0]
        logits[~torch.as_tensor(obs["action_mask"]).bool()] = -torch.inf
        return logits.argmax(-1).numpy().astype(np.int64)

    return [Policy("torchrl-ppo", act, observation="dict", normalize=True,
                   description="PPO trained by examples/train_torchrl_ppo.py")]


def train(args, out: Path) -> tuple[int, float]:
    import torch
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import PettingZooWrapper
    from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    from uavsim.env import parallel_env

    torch.manual_seed(args.seed)
    env = PettingZooWrapper(env=parallel_env(args.scenario, steps=args.steps, normalize=True), use_mask=True,
                            done_on_any=False, seed=args.seed)
    n = len(env.group_map["uav"])
    obs = ("uav", "observation", "observation")
    net = actor_net(n)
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=[obs], out_keys=[("uav", "logits")]),
        in_keys={"logits": ("uav", "logits"), "mask": ("uav", "action_mask")}, out_keys=[("uav", "action")],
        distribution_class=MaskedCategorical, return_log_prob=True, log_prob_key=("uav", "sample_log_prob"))
    critic = TensorDictModule(
        MultiAgentMLP(n_agent_inputs=FIELDS, n_agent_outputs=1, n_agents=n, centralised=False, share_params=True,
                      depth=2, num_cells=WIDTH, activation_class=torch.nn.Tanh),
        in_keys=[obs], out_keys=[("uav", "state_value")])
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2, entropy_coeff=0.01,
                       normalize_advantage=True, normalize_advantage_exclude_dims=(-2,))
    loss.set_keys(reward=("uav", "reward"), action=("uav", "action"), sample_log_prob=("uav", "sample_log_prob"),
                  value=("uav", "state_value"), done=("uav", "done"), terminated=("uav", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.95, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), 3e-4)
    collector = Collector(env, actor, frames_per_batch=args.batch, total_frames=args.frames, device="cpu",
                          auto_register_policy_transforms=False)
    start, frames = time.perf_counter(), 0
    for data in collector:
        frames += data.numel()
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        flat = data.reshape(-1)
        for _ in range(4):  # epochs over the batch, in minibatches of a quarter
            for idx in torch.randperm(flat.numel()).chunk(4):
                parts = loss(flat[idx])
                total = parts["loss_objective"] + parts["loss_critic"] + parts["loss_entropy"]
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
    seconds = time.perf_counter() - start
    shared = actor_net(1)
    shared.load_state_dict(net.state_dict())
    torch.save(shared.state_dict(), out / "actor.pt")
    return frames * n, seconds


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import Parser, check_scenario, common_arguments, count, make_folder

    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained-torchrl")
    p.add_argument("--frames", type=count(), default=24_000, help="env steps to train for (default 24,000)")
    p.add_argument("--batch", type=count(4), default=2_400,
                   help="env steps per PPO update (default 2,400; at least 4, the minibatches, and at most --frames)")
    args = p.parse_args(argv)
    if args.batch > args.frames:
        p.error(f"argument --batch: {args.batch:,} env steps per update is more than the --frames {args.frames:,}")
    from uavsim.env.extras import require

    require("train_torchrl_ppo.py", "torchrl", "torch", "torchrl", "tensordict")
    check_scenario(p, args)
    import torch

    torch.set_num_threads(1)
    out = make_folder(p, args.out)
    agent_steps, seconds = train(args, out)
    print(f"trained {agent_steps:,} agent-steps in {seconds:.0f} s ({agent_steps / seconds:,.0f} agent-steps/s); "
          f"actor saved to {out / 'actor.pt'}")
    from train_sb3_ppo import compare

    means = compare(out / "compare", out / "actor.pt", args, plugin="train_torchrl_ppo", variable=MODEL)
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "6": "proposed + the TorchRL policy"}
    for mode in ("0", "4", "6"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
