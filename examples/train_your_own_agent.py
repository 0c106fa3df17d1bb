"""Train your own agents outside uavsim, then bring the policy back and compare it with the paper's modes.

    python examples/train_your_own_agent.py --out trained

1. Trains a tabular learner (numpy only) through :func:`uavsim.env.parallel_env`: one Q-table per
   region, shared by the UAVs that serve it (the relay learns in the primary region's table),
   epsilon-greedy over each agent's action mask, updated only from the steps the env marks
   ``learns`` (not from a slot the UAV spent flying, or dead).
2. Saves the greedy policy as a policy file: ``OUT/policy.npz`` with ``index = "region"`` and ``q``.
3. Runs ``uavsim compare --modes 0,4,5 --set plugin.policy.path=OUT/policy.npz``: mode 0 (the
   proposed allocation with Q-learning at every UAV), mode 4 (random walk) and mode 5 (the proposed
   allocation with the trained policy), on the same scenario and seed, into ``OUT/compare``, and
   prints each mode's mean sum throughput per episode.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from uavsim.env import FIELDS, parallel_env

CELL, REGION = FIELDS.index("cell"), FIELDS.index("region")


def train(env, episodes: int, alpha: float, gamma: float, epsilon: float, seed: int) -> np.ndarray:
    """Q-tables ``(regions, states, 5)`` learnt over ``episodes`` env episodes."""
    space = env.observation_space(env.possible_agents[0])["observation"]
    regions, states = int(space.high[REGION]) + 1, int(space.high[CELL]) + 1
    q = np.zeros((regions, states, 5))
    g = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(episodes):
        while env.agents:
            actions = {}
            for a in env.agents:
                o, mask = obs[a]["observation"], obs[a]["action_mask"].astype(bool)
                if g.random() < epsilon or o[REGION] < 0:
                    actions[a] = int(g.choice(np.flatnonzero(mask)))
                else:
                    row = np.where(mask, q[int(o[REGION]), int(o[CELL])], -np.inf)
                    actions[a] = int(g.choice(np.flatnonzero(row == row.max())))
            after, rewards, _, _, infos = env.step(actions)
            for a, action in actions.items():
                if not infos[a]["learns"]:
                    continue
                o, o2 = obs[a]["observation"], after[a]["observation"]
                r, s, s2 = int(o[REGION]), int(o[CELL]), int(o2[CELL])
                best = np.where(after[a]["action_mask"].astype(bool), q[r, s2], -np.inf).max()
                q[r, s, action] += alpha * (rewards[a] + gamma * best - q[r, s, action])
            obs = after
        obs, _ = env.reset()
    return q


def mean_throughput(episodes_csv: Path) -> dict[str, float]:
    """Each mode's sum throughput over its UAVs, averaged over runs and episodes."""
    sums = defaultdict(float)
    count = defaultdict(set)
    with open(episodes_csv, newline="") as f:
        for row in csv.DictReader(f):
            sums[row["mode"]] += float(row["throughput"])
            count[row["mode"]].add((row["run"], row["episode"]))
    return {mode: sums[mode] / len(count[mode]) for mode in sums}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=None, help="scenario TOML (default: the default scenario)")
    p.add_argument("--out", default="trained", help="folder for policy.npz and the comparison (default: trained)")
    p.add_argument("--train-episodes", type=int, default=40, help="env episodes to train for (default 40)")
    p.add_argument("--steps", type=int, default=None, help="slots per episode (default: the scenario's)")
    p.add_argument("--runs", type=int, default=None, help="runs compared (default: the scenario's)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per run compared (default: the scenario's)")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    env = parallel_env(args.scenario, mode=0, steps=args.steps, episodes=args.train_episodes)
    learning = env.scenario["learning"]
    q = train(env, args.train_episodes, learning["alpha"], learning["gamma"], learning["epsilon"], args.seed)
    policy = out / "policy.npz"
    np.savez(policy, index=np.array("region"), q=q)
    print(f"trained {args.train_episodes} episodes; policy saved to {policy}")

    cmd = [sys.executable, "-m", "uavsim", "compare", *([args.scenario] if args.scenario else []),
           "--modes", "0,4,5", "--set", f"plugin.policy.path={policy}", "--seed", str(args.seed),
           "--out", str(out / "compare"), "--quiet"]
    for option in ("steps", "runs", "episodes"):
        if getattr(args, option) is not None:
            cmd += [f"--{option}", str(getattr(args, option))]
    subprocess.run(cmd, check=True)
    means = mean_throughput(out / "compare" / "episodes.csv")
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "5": "proposed + trained policy"}
    for mode in ("0", "4", "5"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
