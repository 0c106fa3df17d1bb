"""Train PPO (Stable-Baselines3) on uavsim's vector env, watched, one policy for every UAV; compare it with the paper's modes.

    python examples/train_sb3_ppo.py --out trained-ppo

1. ``uavsim.env.training.train_ppo``: 16 runs stepped together on the engine's lanes, each UAV of each run one
   index of a Stable-Baselines3 ``VecEnv`` (``uavsim.env.sb3``), trained on the reward ``throughput`` (its episode
   sum is the score). A line per iteration; every ``--eval-every`` agent-steps the policy is evaluated in mode 6
   on the held-out scenario seeds ``--eval-seeds`` (the score ``uavsim compare`` prints) and saved. It writes
   ``OUT/tensorboard/`` (``tensorboard --logdir OUT/tensorboard``), ``OUT/learning_curve.csv``,
   ``OUT/learning_curve.png``, ``OUT/checkpoints/``, ``OUT/best.zip`` (the best evaluated policy) and
   ``OUT/ppo.zip`` (the last).
2. ``uavsim compare -p train_sb3_ppo --modes 0,4,6 --seed S`` on the first held-out seed, with ``OUT/best.zip``:
   this file is also the plugin that registers the model as a policy object (``uavsim_policies`` below);
   mode 6 is the proposed allocation with it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from uavsim import hookimpl
from uavsim.env.extras import install_hint

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from train_your_own_agent import (Parser, check_scenario, common_arguments, count, evaluation_arguments,  # noqa: E402
                                  held_out_seeds)

MODEL = "UAVSIM_SB3_MODEL"  # where the compare's plugin finds the model


@hookimpl
def uavsim_policies():
    """The trained model as a policy object ``ppo``: greedy actions on the features of the raw box observations."""
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:  # `uavsim compare -p train_sb3_ppo` without the library: the line names the extra
        raise ImportError(f"needs {exc.name} (not installed): {install_hint('sb3')}") from None

    from uavsim.env.training import policy_of

    torch.set_num_threads(1)
    model = PPO.load(os.environ.get(MODEL, "trained-ppo/best.zip"), device="cpu")
    return [policy_of(model, "PPO trained by examples/train_sb3_ppo.py")]


def compare(out: Path, model: Path, args, plugin: str = "train_sb3_ppo", variable: str = MODEL,
            seed: int | None = None) -> dict[str, float]:
    """``uavsim compare -p PLUGIN --modes 0,4,6 --seed SEED`` (default ``args.seed``) into ``out`` (the plugin finds
    ``model`` in the environment variable ``variable``); each mode's mean sum throughput per episode."""
    from train_your_own_agent import mean_throughput, run_compare

    cmd = [sys.executable, "-m", "uavsim", "compare", *([args.scenario] if args.scenario else []), "-p", plugin,
           "--modes", "0,4,6", "--seed", str(args.seed if seed is None else seed), "--out", str(out), "--quiet"]
    for option in ("steps", "runs", "episodes"):
        if getattr(args, option) is not None:
            cmd += [f"--{option}", str(getattr(args, option))]
    env = {**os.environ, variable: str(model), "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    run_compare(cmd, env=env, stdout=subprocess.DEVNULL)
    return mean_throughput(out / "episodes.csv")


def main(argv=None) -> int:
    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained-ppo")
    p.add_argument("--timesteps", type=count(), default=300_000, help="agent-steps to train for (default 300,000)")
    p.add_argument("--lanes", type=count(1, 4096), default=16, help="runs stepped together (default 16, at most 4,096)")
    evaluation_arguments(p, "policy", 100_000)
    args = p.parse_args(argv)
    seeds = held_out_seeds(p, args)
    from uavsim.env.extras import require

    require("train_sb3_ppo.py", "sb3", "torch", "stable_baselines3")
    check_scenario(p, args)
    from uavsim import ScenarioError, UsageError
    from uavsim.env.training import train_ppo

    out = args.out  # made by train_ppo once every argument and the scenario have been checked
    try:
        result = train_ppo(args.scenario, seed=args.seed, timesteps=args.timesteps, out=out, eval_seeds=seeds,
                           eval_every=args.eval_every, reward=args.reward, lanes=args.lanes, steps=args.steps,
                           eval_runs=args.runs, eval_episodes=args.episodes)
    except (ScenarioError, UsageError) as exc:
        p.error(str(exc))
    print(f"trained {result.agent_steps:,} agent-steps in {result.seconds:.0f} s ({result.train_rate:,.0f} "
          f"agent-steps/s, evaluations aside); best held-out score {result.best_score:,.1f} at "
          f"{result.best_agent_steps:,} agent-steps, saved to {result.best_model}")
    print(f"learning curve: {result.csv} and {result.png}; tensorboard --logdir {result.tensorboard}")
    means = compare(out / "compare", result.best_model, args, seed=seeds[0])
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "6": "proposed + the PPO policy"}
    for mode in ("0", "4", "6"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz "
              f"(held-out seed {seeds[0]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
