"""Train PPO (Stable-Baselines3) on uavsim's vector env, one policy shared by every UAV, then compare it with the paper's modes.

    python examples/train_sb3_ppo.py --out trained-ppo

1. ``vector_env(16, observation="box", normalize=True).sb3()``: 16 runs stepped together on the engine's
   lanes, each UAV of each run one index of a Stable-Baselines3 ``VecEnv`` (``uavsim.env.sb3``): truncation at
   the episode's end bootstraps, a terminated UAV stops, ``PPO(..., seed=S)`` seeds the scenario.
2. ``PPO("MlpPolicy", ...)`` learns for ``--timesteps`` agent-steps (one thread), saved as ``OUT/ppo.zip``.
3. ``uavsim compare -p train_sb3_ppo --modes 0,4,6``: this file is also the plugin that registers the model
   as a policy object (``uavsim_policies`` below, a few lines); mode 6 is the proposed allocation with it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from uavsim import Policy, hookimpl
from uavsim.env.extras import install_hint

HERE = Path(__file__).resolve().parent
MODEL = "UAVSIM_SB3_MODEL"  # where the compare's plugin finds the model


@hookimpl
def uavsim_policies():
    """The trained model as a policy object: greedy actions on the normalised box observations."""
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:  # `uavsim compare -p train_sb3_ppo` without the library: the line names the extra
        raise ImportError(f"needs {exc.name} (not installed): {install_hint('sb3')}") from None

    torch.set_num_threads(1)
    model = PPO.load(os.environ.get(MODEL, "trained-ppo/ppo.zip"), device="cpu")
    return [Policy("ppo", lambda obs: model.predict(obs, deterministic=True)[0].astype(np.int64),
                   observation="box", normalize=True, description="PPO trained by examples/train_sb3_ppo.py")]


def compare(out: Path, model: Path, args, plugin: str = "train_sb3_ppo", variable: str = MODEL) -> dict[str, float]:
    """``uavsim compare -p PLUGIN --modes 0,4,6`` into ``out`` (the plugin finds ``model`` in the environment
    variable ``variable``); each mode's mean sum throughput per episode."""
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import mean_throughput, run_compare

    cmd = [sys.executable, "-m", "uavsim", "compare", *([args.scenario] if args.scenario else []), "-p", plugin,
           "--modes", "0,4,6", "--seed", str(args.seed), "--out", str(out), "--quiet"]
    for option in ("steps", "runs", "episodes"):
        if getattr(args, option) is not None:
            cmd += [f"--{option}", str(getattr(args, option))]
    env = {**os.environ, variable: str(model), "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    run_compare(cmd, env=env, stdout=subprocess.DEVNULL)
    return mean_throughput(out / "episodes.csv")


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import Parser, check_scenario, common_arguments, count, make_folder

    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained-ppo")
    p.add_argument("--timesteps", type=count(), default=300_000, help="agent-steps to train for (default 300,000)")
    p.add_argument("--lanes", type=count(1, 4096), default=16, help="runs stepped together (default 16, at most 4,096)")
    args = p.parse_args(argv)
    from uavsim.env.extras import require

    require("train_sb3_ppo.py", "sb3", "torch", "stable_baselines3")
    check_scenario(p, args)
    import torch
    from stable_baselines3 import PPO

    from uavsim import ScenarioError, UsageError
    from uavsim.env import vector_env

    torch.set_num_threads(1)
    try:
        venv = vector_env(args.lanes, args.scenario, observation="box", normalize=True, steps=args.steps).sb3()
    except (ScenarioError, UsageError) as exc:
        p.error(str(exc))
    out = make_folder(p, args.out)
    n_steps = 128
    model = PPO("MlpPolicy", venv, seed=args.seed, n_steps=n_steps, batch_size=n_steps * venv.num_envs // 4, n_epochs=4,
                learning_rate=3e-4,
                gamma=0.95, ent_coef=0.01, device="cpu")
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    seconds = time.perf_counter() - start
    model.save(out / "ppo.zip")
    print(f"trained {model.num_timesteps:,} agent-steps in {seconds:.0f} s ({model.num_timesteps / seconds:,.0f} "
          f"agent-steps/s); model saved to {out / 'ppo.zip'}")
    means = compare(out / "compare", out / "ppo.zip", args)
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "6": "proposed + the PPO policy"}
    for mode in ("0", "4", "6"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
