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

HERE = Path(__file__).resolve().parent
MODEL = "UAVSIM_SB3_MODEL"  # where the compare's plugin finds the model


@hookimpl
def uavsim_policies():
    """The trained model as a policy object: greedy actions on the normalised box observations."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO.load(os.environ.get(MODEL, "trained-ppo/ppo.zip"), device="cpu")
    return [Policy("ppo", lambda obs: model.predict(obs, deterministic=True)[0].astype(np.int64),
                   observation="box", normalize=True, description="PPO trained by examples/train_sb3_ppo.py")]


def compare(out: Path, model: Path, args, plugin: str = "train_sb3_ppo", variable: str = MODEL) -> dict[str, float]:
    """``uavsim compare -p PLUGIN --modes 0,4,6`` into ``out`` (the plugin finds ``model`` in the environment
    variable ``variable``); each mode's mean sum throughput per episode."""
    sys.path.insert(0, str(HERE))
    from train_your_own_agent import mean_throughput

    cmd = [sys.executable, "-m", "uavsim", "compare", *([args.scenario] if args.scenario else []), "-p", plugin,
           "--modes", "0,4,6", "--seed", str(args.seed), "--out", str(out), "--quiet"]
    for option in ("steps", "runs", "episodes"):
        if getattr(args, option) is not None:
            cmd += [f"--{option}", str(getattr(args, option))]
    env = {**os.environ, variable: str(model), "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return mean_throughput(out / "episodes.csv")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=None, help="scenario TOML (default: the default scenario)")
    p.add_argument("--out", default="trained-ppo", help="folder for ppo.zip and the comparison (default: trained-ppo)")
    p.add_argument("--timesteps", type=int, default=300_000, help="agent-steps to train for (default 300,000)")
    p.add_argument("--lanes", type=int, default=16, help="runs stepped together (default 16)")
    p.add_argument("--steps", type=int, default=None, help="slots per episode (default: the scenario's)")
    p.add_argument("--runs", type=int, default=None, help="runs compared (default: the scenario's)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per run compared (default: the scenario's)")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    from uavsim.env.extras import require

    require("train_sb3_ppo.py", "sb3", "torch", "stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    from uavsim.env import vector_env

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    venv = vector_env(args.lanes, args.scenario, observation="box", normalize=True, steps=args.steps).sb3()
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
