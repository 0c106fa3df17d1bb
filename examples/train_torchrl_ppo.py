"""Train multi-agent PPO with TorchRL on uavsim's PettingZoo env (one policy shared by the UAVs), watched; compare it.

    python examples/train_torchrl_ppo.py --out trained-torchrl

1. ``PettingZooWrapper(env=parallel_env(normalize=True), use_mask=True, done_on_any=False)``: the agents
   ``uav_*`` form the group ``uav``; ``use_mask`` because a terminated UAV leaves; the action mask masks a
   ``MaskedCategorical``. Actor and critic are ``MultiAgentMLP``s with shared parameters. The reward is
   ``--reward`` (default ``throughput``: its episode sum is the score).
2. ``Collector`` + ``ClipPPOLoss`` with GAE, for ``--frames`` env steps (one thread), a line per iteration.
   Untrained, every ``--eval-every`` agent-steps and at the end the actor is evaluated in mode 6 on the
   held-out scenario seeds ``--eval-seeds`` (the score ``uavsim compare`` prints,
   ``uavsim.env.curve.LearningCurve``) and saved. It writes ``OUT/tensorboard/`` (TorchRL's own
   ``TensorboardLogger``: ``rollout/episode_return``, ``eval/score``, ``eval/score_seed_S``),
   ``OUT/learning_curve.csv``, ``OUT/learning_curve.png``, ``OUT/checkpoints/``, ``OUT/best.pt`` (the best
   evaluated actor) and ``OUT/actor.pt`` (the last): state dicts, so loading one runs no code.
3. ``uavsim compare -p train_torchrl_ppo --modes 0,4,6 --seed S`` on the first held-out seed with ``OUT/best.pt``:
   this file's ``uavsim_policies`` registers the actor.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from uavsim import Policy, hookimpl
from uavsim.env.curve import LearningCurve
from uavsim.env.extras import install_hint

HERE = Path(__file__).resolve().parent
MODEL = "UAVSIM_TORCHRL_MODEL"
FIELDS, ACTIONS, WIDTH = 7, 5, 64


def actor_net(n_agents: int):
    import torch
    from torchrl.modules import MultiAgentMLP

    return MultiAgentMLP(n_agent_inputs=FIELDS, n_agent_outputs=ACTIONS, n_agents=n_agents, centralised=False,
                         share_params=True, depth=2, num_cells=WIDTH, activation_class=torch.nn.Tanh)


def policy_of(net, description: str):
    """``net`` (one agent's actor) as the policy object ``torchrl-ppo``: the most likely allowed action on the
    normalised observations."""
    import torch

    def act(obs):
        with torch.no_grad():
            logits = net(torch.as_tensor(obs["observation"])[:, None, :])[:, 0]
        logits[~torch.as_tensor(obs["action_mask"]).bool()] = -torch.inf
        return logits.argmax(-1).numpy().astype(np.int64)

    return Policy("torchrl-ppo", act, observation="dict", normalize=True, description=description)


@hookimpl
def uavsim_policies():
    """The trained actor (``$UAVSIM_TORCHRL_MODEL``, default ``trained-torchrl/best.pt``) as a policy object."""
    try:
        import torch
        import torchrl  # noqa: F401  (actor_net's)
    except ImportError as exc:  # `uavsim compare -p train_torchrl_ppo` without the library: the line names the extra
        raise ImportError(f"needs {exc.name} (not installed): {install_hint('torchrl')}") from None

    torch.set_num_threads(1)
    net = actor_net(1)  # shared parameters: one agent's net serves every UAV
    net.load_state_dict(torch.load(os.environ.get(MODEL, "trained-torchrl/best.pt"), weights_only=True))
    return [policy_of(net, "PPO trained by examples/train_torchrl_ppo.py")]


def episode_returns(data, pending: float) -> tuple[list[float], float]:
    """The returns (summed over the UAVs) of the episodes that end in a collected batch, and the partial sum of the
    one still running: a batch may start and end inside an episode."""
    rewards = data["next", "uav", "reward"].sum(dim=(-2, -1)).reshape(-1).tolist()
    dones = data["next", "done"].reshape(-1).tolist()
    finished = []
    for r, d in zip(rewards, dones):
        pending += r
        if d:
            finished.append(pending)
            pending = 0.0
    return finished, pending


def train(args, out: Path, seeds: list[int]) -> tuple[int, float, LearningCurve]:
    import torch
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import PettingZooWrapper
    from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
    from torchrl.objectives import ClipPPOLoss, ValueEstimators
    from torchrl.record.loggers import TensorboardLogger

    from uavsim.env import parallel_env

    torch.manual_seed(args.seed)
    env = PettingZooWrapper(env=parallel_env(args.scenario, steps=args.steps, normalize=True,
                                             sets={"strategies.reward": args.reward}),
                            use_mask=True, done_on_any=False, seed=args.seed)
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
    logger = TensorboardLogger(exp_name="torchrl-ppo", log_dir=str(out / "tensorboard"))
    curve = LearningCurve(out, seeds, args.scenario, name="actor",
                          evaluation=dict(runs=args.runs, episodes=args.episodes, steps=args.steps))
    returns: list[float] = []  # finished episodes' returns since the last evaluation

    def evaluate(agent_steps: int, iteration: int, episodes: int) -> None:
        shared = actor_net(1)
        shared.load_state_dict(net.state_dict())
        row = curve.evaluate(policy_of(shared, "the TorchRL actor being trained"), agent_steps=agent_steps,
                             iteration=iteration, episodes=episodes,
                             episode_return=float(np.mean(returns)) if returns else float("nan"),
                             save=lambda path: torch.save(shared.state_dict(), path), suffix=".pt")
        returns.clear()
        logger.log_scalar("eval/score", row["score"], step=agent_steps)
        for s, v in row["scores"].items():
            logger.log_scalar(f"eval/score_seed_{s}", v, step=agent_steps)

    start, frames, pending, episodes, iteration, next_eval = time.perf_counter(), 0, 0.0, 0, 0, args.eval_every
    evaluate(0, 0, 0)  # the untrained actor: the curve's start
    for data in collector:
        frames += data.numel()
        iteration += 1
        finished, pending = episode_returns(data, pending)
        episodes += len(finished)
        returns.extend(finished)
        if finished:
            logger.log_scalar("rollout/episode_return", float(np.mean(finished)), step=frames * n)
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
        rate = frames * n / max(time.perf_counter() - start - curve.eval_seconds, 1e-9)
        last = curve.rows[-1]
        print(f"iteration {iteration:>4}  {frames * n:>10,}/{args.frames * n:,} agent-steps  {rate:>7,.0f}/s  "
              f"episode return {np.mean(finished) if finished else float('nan'):>10,.1f}  held-out score "
              f"{last['score']:,.1f} at {last['agent_steps']:,}", flush=True)
        if frames * n >= next_eval and frames < args.frames:
            evaluate(frames * n, iteration, episodes)
            next_eval = frames * n + args.eval_every
    evaluate(frames * n, iteration, episodes)  # the actor after the last update
    seconds = time.perf_counter() - start
    shared = actor_net(1)
    shared.load_state_dict(net.state_dict())
    torch.save(shared.state_dict(), out / "actor.pt")
    curve.write_png(out / "learning_curve.png", title="TorchRL PPO learning curve")
    return frames * n, seconds, curve


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import (Parser, check_scenario, common_arguments, count, evaluation_arguments,
                                      held_out_seeds, make_folder)

    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained-torchrl")
    p.add_argument("--frames", type=count(), default=24_000, help="env steps to train for (default 24,000)")
    p.add_argument("--batch", type=count(4), default=2_400,
                   help="env steps per PPO update (default 2,400; at least 4, the minibatches, and at most --frames)")
    evaluation_arguments(p, "actor", 40_000, unit="agent-steps (env steps x UAVs)")
    args = p.parse_args(argv)
    if args.batch > args.frames:
        p.error(f"argument --batch: {args.batch:,} env steps per update is more than the --frames {args.frames:,}")
    seeds = held_out_seeds(p, args)
    from uavsim.env.extras import require

    require("train_torchrl_ppo.py", "torchrl", "torch", "torchrl", "tensordict", "tensorboard")
    check_scenario(p, args, sets={"strategies.reward": args.reward})
    import torch

    torch.set_num_threads(1)
    out = make_folder(p, args.out)
    agent_steps, seconds, curve = train(args, out, seeds)
    best = curve.best
    rate = agent_steps / max(seconds - curve.eval_seconds, 1e-9)
    print(f"trained {agent_steps:,} agent-steps in {seconds:.0f} s ({rate:,.0f} agent-steps/s, evaluations aside); best held-out score {best['score']:,.1f} at {best['agent_steps']:,} "
          f"agent-steps, saved to {out / 'best.pt'}")
    print(f"learning curve: {curve.csv} and {out / 'learning_curve.png'}; tensorboard --logdir {out / 'tensorboard'}")
    from train_sb3_ppo import compare

    means = compare(out / "compare", out / "best.pt", args, plugin="train_torchrl_ppo", variable=MODEL, seed=seeds[0])
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "6": "proposed + the TorchRL policy"}
    for mode in ("0", "4", "6"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz "
              f"(held-out seed {seeds[0]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
