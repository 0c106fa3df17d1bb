"""Train PPO with RLlib on uavsim's env (``ParallelPettingZooEnv``, one policy shared by the UAVs), then compare it.

    python examples/train_rllib_ppo.py --out trained-rllib

1. ``register_env("uavsim", lambda config: rllib_env(**config))`` (:mod:`uavsim.env.rllib`: RLlib's
   ``ParallelPettingZooEnv`` with the episode's end told right) on the normalised box observations; every
   agent maps to the module ``uav``.
2. ``PPOConfig`` on the new API stack, sampling in this process (one CPU), for ``--iterations``; the module
   is saved in ``OUT/module``.
3. ``uavsim compare -p train_rllib_ppo --modes 0,4,6``: this file's ``uavsim_policies`` registers the module.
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
MODEL = "UAVSIM_RLLIB_MODEL"


@hookimpl
def uavsim_policies():
    """The trained module as a policy object: the most likely action on the normalised box observations."""
    try:
        import torch
        from ray.rllib.core.rl_module.rl_module import RLModule
    except ImportError as exc:  # `uavsim compare -p train_rllib_ppo` without the library: the line names the extra
        raise ImportError(f"needs {exc.name} (not installed): {install_hint('rllib')}") from None

    torch.set_num_threads(1)
    module = RLModule.from_checkpoint(os.path.abspath(os.environ.get(MODEL, "trained-rllib/module")))

    def act(obs):
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs)})
        return out["action_dist_inputs"].argmax(-1).numpy().astype(np.int64)

    return [Policy("rllib-ppo", act, observation="box", normalize=True,
                   description="PPO trained by examples/train_rllib_ppo.py")]


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import Parser, check_scenario, common_arguments, count, make_folder

    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained-rllib")
    p.add_argument("--iterations", type=count(1, 10**6), default=10, help="PPO iterations (default 10)")
    p.add_argument("--batch", type=count(4), default=12_000,
                   help="agent-steps per iteration (default 12,000; at least 4, the minibatches)")
    args = p.parse_args(argv)
    from uavsim.env.extras import require

    require("train_rllib_ppo.py", "rllib", "torch", "ray.rllib")
    check_scenario(p, args)
    import ray
    import torch
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    from uavsim.env.rllib import rllib_env

    torch.set_num_threads(1)
    out = make_folder(p, args.out.resolve())
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    register_env("uavsim", lambda config: rllib_env(**config))
    config = (PPOConfig()
              .environment("uavsim", env_config={"scenario": args.scenario, "steps": args.steps, "observation": "box",
                                                 "normalize": True})
              .multi_agent(policies={"uav"}, policy_mapping_fn=lambda agent_id, episode, **kwargs: "uav")
              .env_runners(num_env_runners=0, rollout_fragment_length="auto")
              .learners(num_learners=0)
              .training(train_batch_size_per_learner=args.batch, minibatch_size=args.batch // 4, num_epochs=4,
                        lr=3e-4, gamma=0.95, entropy_coeff=0.01)
              .debugging(seed=args.seed))
    algo = config.build_algo()
    start, steps = time.perf_counter(), 0
    for _ in range(args.iterations):
        result = algo.train()
        steps = result["env_runners"]["num_agent_steps_sampled_lifetime"]
    seconds = time.perf_counter() - start
    steps = int(sum(steps.values())) if isinstance(steps, dict) else int(steps)
    algo.get_module("uav").save_to_path(str(out / "module"))
    algo.stop()
    ray.shutdown()
    print(f"trained {steps:,} agent-steps in {seconds:.0f} s ({steps / seconds:,.0f} agent-steps/s); module saved "
          f"to {out / 'module'}")
    from train_sb3_ppo import compare

    means = compare(out / "compare", out / "module", args, plugin="train_rllib_ppo", variable=MODEL)
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "6": "proposed + the RLlib policy"}
    for mode in ("0", "4", "6"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
