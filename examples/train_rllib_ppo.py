"""Train PPO with RLlib on uavsim's env (``ParallelPettingZooEnv``, one policy shared by the UAVs), watched; then compare it.

    python examples/train_rllib_ppo.py --out trained-rllib

1. ``register_env("uavsim", lambda config: rllib_env(**config))`` (:mod:`uavsim.env.rllib`: RLlib's
   ``ParallelPettingZooEnv`` with the episode's end told right) on the normalised box observations; every
   agent maps to the module ``uav``. The reward is ``--reward`` (default ``throughput``: its episode sum is the
   score).
2. ``PPOConfig`` on the new API stack, sampling in this process (one CPU), for ``--iterations`` of ``--batch``
   env steps, a line per iteration. Untrained, every ``--eval-every`` agent-steps and at the end the module is
   evaluated in mode 6 on the held-out scenario seeds ``--eval-seeds`` (the score ``uavsim compare`` prints,
   ``uavsim.env.curve.LearningCurve``) and saved. It writes ``OUT/tensorboard/`` (``rollout/episode_return``,
   ``eval/score``, ``eval/score_seed_S``), ``OUT/learning_curve.csv``, ``OUT/learning_curve.png``,
   ``OUT/checkpoints/``, ``OUT/best`` (the best evaluated module) and ``OUT/module`` (the last): folders of
   ``RLModule.save_to_path``. The TensorBoard files are written with tensorboardX's ``SummaryWriter``, the
   writer Ray's own ``TBXLoggerCallback`` uses: that callback is Tune's, it writes for a Tune ``Trial`` (a
   folder Tune's storage lays out, every tag under ``ray/tune/``), and ``Algorithm.train()`` outside Tune logs
   nowhere.
3. ``uavsim compare -p train_rllib_ppo --modes 0,4,6 --seed S`` on the first held-out seed with ``OUT/best``:
   this file's ``uavsim_policies`` registers the module.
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
MODEL = "UAVSIM_RLLIB_MODEL"


def policy_of(module, description: str):
    """``module`` as the policy object ``rllib-ppo``: the most likely action on the normalised box observations
    (a move the mask forbids is taken as Stay)."""
    import torch

    def act(obs):
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs)})
        return out["action_dist_inputs"].argmax(-1).numpy().astype(np.int64)

    return Policy("rllib-ppo", act, observation="box", normalize=True, description=description)


@hookimpl
def uavsim_policies():
    """The trained module (``$UAVSIM_RLLIB_MODEL``, default ``trained-rllib/best``) as a policy object."""
    try:
        import torch
        from ray.rllib.core.rl_module.rl_module import RLModule
    except ImportError as exc:  # `uavsim compare -p train_rllib_ppo` without the library: the line names the extra
        raise ImportError(f"needs {exc.name} (not installed): {install_hint('rllib')}") from None

    torch.set_num_threads(1)
    module = RLModule.from_checkpoint(os.path.abspath(os.environ.get(MODEL, "trained-rllib/best")))
    return [policy_of(module, "PPO trained by examples/train_rllib_ppo.py")]


def agent_steps_of(result: dict) -> int:
    """The agent-steps sampled so far: RLlib counts them per agent in a multi-agent run."""
    steps = result["env_runners"]["num_agent_steps_sampled_lifetime"]
    return int(sum(steps.values())) if isinstance(steps, dict) else int(steps)


def train(args, out: Path, seeds: list[int]) -> tuple[int, float, LearningCurve]:
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env
    from tensorboardX import SummaryWriter

    from uavsim.env.rllib import rllib_env

    finished: list[float] = []  # episodes' returns, summed over the UAVs, as the env runner ends them

    def on_episode_end(*, episode, **kwargs):
        finished.append(float(episode.get_return()))

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    register_env("uavsim", lambda config: rllib_env(**config))
    config = (PPOConfig()
              .environment("uavsim", env_config={"scenario": args.scenario, "steps": args.steps, "observation": "box",
                                                 "normalize": True, "sets": {"strategies.reward": args.reward}})
              .multi_agent(policies={"uav"}, policy_mapping_fn=lambda agent_id, episode, **kwargs: "uav")
              # num_env_runners=0: the env runner is this process's, so on_episode_end appends to `finished` here.
              .env_runners(num_env_runners=0, rollout_fragment_length="auto")
              .learners(num_learners=0)
              .callbacks(on_episode_end=on_episode_end)
              .training(train_batch_size_per_learner=args.batch, minibatch_size=args.batch // 4, num_epochs=4,
                        lr=3e-4, gamma=0.95, entropy_coeff=0.01)
              .debugging(seed=args.seed))
    algo = config.build_algo()
    writer = SummaryWriter(str(out / "tensorboard"))
    curve = LearningCurve(out, seeds, args.scenario, name="module",
                          evaluation=dict(runs=args.runs, episodes=args.episodes, steps=args.steps))
    returns: list[float] = []  # finished episodes' returns since the last evaluation

    def evaluate(agent_steps: int, iteration: int, episodes: int) -> None:
        module = algo.get_module("uav")  # the env runner's copy, given the learner's weights after every update
        row = curve.evaluate(policy_of(module, "the RLlib module being trained"), agent_steps=agent_steps,
                             iteration=iteration, episodes=episodes,
                             episode_return=float(np.mean(returns)) if returns else float("nan"),
                             save=lambda path: module.save_to_path(str(path)), suffix="")
        returns.clear()
        writer.add_scalar("eval/score", row["score"], agent_steps)
        for s, v in row["scores"].items():
            writer.add_scalar(f"eval/score_seed_{s}", v, agent_steps)
        writer.flush()

    start, steps, episodes, next_eval = time.perf_counter(), 0, 0, args.eval_every
    evaluate(0, 0, 0)  # the untrained module: the curve's start
    for iteration in range(1, args.iterations + 1):
        result = algo.train()
        steps = agent_steps_of(result)
        ended = finished[:]
        finished.clear()
        episodes += len(ended)
        returns.extend(ended)
        if ended:
            writer.add_scalar("rollout/episode_return", float(np.mean(ended)), steps)
        rate = steps / max(time.perf_counter() - start - curve.eval_seconds, 1e-9)
        last = curve.rows[-1]
        print(f"iteration {iteration:>4}/{args.iterations}  {steps:>10,} agent-steps  {rate:>7,.0f}/s  "
              f"episode return {np.mean(ended) if ended else float('nan'):>10,.1f}  held-out score "
              f"{last['score']:,.1f} at {last['agent_steps']:,}", flush=True)
        if steps >= next_eval and iteration < args.iterations:
            evaluate(steps, iteration, episodes)
            next_eval = steps + args.eval_every
    evaluate(steps, args.iterations, episodes)  # the module after the last update
    seconds = time.perf_counter() - start
    algo.get_module("uav").save_to_path(str(out / "module"))
    writer.close()
    algo.stop()
    ray.shutdown()
    curve.write_png(out / "learning_curve.png", title="RLlib PPO learning curve")
    return steps, seconds, curve


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import (Parser, check_scenario, common_arguments, count, evaluation_arguments,
                                      held_out_seeds, make_folder)

    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained-rllib")
    p.add_argument("--iterations", type=count(1, 10**6), default=10, help="PPO iterations (default 10)")
    p.add_argument("--batch", type=count(4), default=12_000,
                   help="env steps per iteration, each one agent-step per UAV (default 12,000; at least 4, the "
                        "minibatches)")
    evaluation_arguments(p, "module", 120_000, unit="agent-steps (env steps x UAVs)")
    args = p.parse_args(argv)
    seeds = held_out_seeds(p, args)
    from uavsim.env.extras import require

    require("train_rllib_ppo.py", "rllib", "torch", "ray.rllib", "tensorboardX")
    check_scenario(p, args, sets={"strategies.reward": args.reward})
    import torch

    torch.set_num_threads(1)
    out = make_folder(p, args.out.resolve())
    agent_steps, seconds, curve = train(args, out, seeds)
    best = curve.best
    print(f"trained {agent_steps:,} agent-steps in {seconds:.0f} s ({agent_steps / max(seconds - curve.eval_seconds, 1e-9):,.0f} "
          f"agent-steps/s, evaluations aside); best held-out score {best['score']:,.1f} at {best['agent_steps']:,} "
          f"agent-steps, saved to {out / 'best'}")
    print(f"learning curve: {curve.csv} and {out / 'learning_curve.png'}; tensorboard --logdir {out / 'tensorboard'}")
    from train_sb3_ppo import compare

    means = compare(out / "compare", out / "best", args, plugin="train_rllib_ppo", variable=MODEL, seed=seeds[0])
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "6": "proposed + the RLlib policy"}
    for mode in ("0", "4", "6"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz "
              f"(held-out seed {seeds[0]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
