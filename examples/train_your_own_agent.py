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
import os
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from uavsim import ScenarioError, UsageError
from uavsim.env import FIELDS, parallel_env

CELL, REGION = FIELDS.index("cell"), FIELDS.index("region")

# -- the command line of the recipes in examples/ (each imports these from here) ------------------------------
#: The most env steps, agent-steps or episodes a recipe is asked to train for: far beyond what one machine
#: trains in a day, and small enough that every count stays exact where a library turns it into a float.
MOST = 10**12


class Parser(argparse.ArgumentParser):
    """A bad argument ends in one line ``PROG: error: argument --X: REASON`` and exit 2, without the usage."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def count(low: int = 1, high: int = MOST):
    """An argparse type: an integer in ``low..high``, written in ASCII digits (int() would also take 1_000)."""

    def parse(text: str) -> int:
        if not re.fullmatch(r"[+-]?[0-9]{1,20}", text.strip(), re.ASCII) or not low <= int(text) <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in {low}..{high:,}, got {text[:40]!r}")
        return int(text)

    parse.__name__ = "count"
    return parse


def scenario_file(text: str) -> str:
    """An argparse type: an existing scenario file."""
    path = Path(text)
    try:
        ok = path.is_file()
    except (OSError, ValueError):
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"{text[:200]!r}: " + ("is a directory, not a scenario file" if
                                         os.path.isdir(text) else "no such file"))
    return text


def out_folder(text: str) -> Path:
    """An argparse type: a folder this process can create or write into (it is not created here)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise argparse.ArgumentTypeError(f"{text[:200]!r} is not UTF-8 text") from None
    path = Path(text)
    try:
        for parent in [path, *path.absolute().parents]:
            if parent.exists():
                if not parent.is_dir():
                    raise argparse.ArgumentTypeError(f"{text[:200]!r}: {parent} is a file, not a folder")
                if not os.access(parent, os.W_OK | os.X_OK):
                    raise argparse.ArgumentTypeError(f"{text[:200]!r}: cannot write into {parent}")
                break
    except (OSError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"{text[:200]!r}: not a folder name ({exc})") from None
    return path


def make_folder(parser: argparse.ArgumentParser, path: Path) -> Path:
    """Create ``path`` (its parents too), or end in one line."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"argument --out: cannot create {path} ({exc.strerror})")
    return path


def common_arguments(p: argparse.ArgumentParser, out: str) -> None:
    """The options every recipe shares: the scenario, the folder, and the comparison's size and seed."""
    p.add_argument("--scenario", type=scenario_file, default=None,
                   help="scenario TOML (default: the default scenario)")
    p.add_argument("--out", type=out_folder, default=Path(out), help=f"folder for what it writes (default: {out})")
    p.add_argument("--steps", type=count(), default=None, help="slots per episode (default: the scenario's)")
    p.add_argument("--runs", type=count(), default=None, help="runs compared (default: the scenario's)")
    p.add_argument("--episodes", type=count(), default=None,
                   help="episodes per run compared (default: the scenario's)")
    p.add_argument("--seed", type=count(0, 2**64 - 1), default=1,
                   help="the seed of training and comparison (default 1; 0 to 2^64 - 1, as a scenario's seed)")


def seed_list(text: str) -> list[int]:
    """``--eval-seeds``: comma-separated scenario seeds, each 0 .. 2^64-1, no repeats."""
    parse = count(0, 2**64 - 1)
    seeds = [parse(x) for x in text.split(",")]
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"repeated seeds in {text!r}")
    return seeds


def evaluation_arguments(p: argparse.ArgumentParser, what: str, every: int, unit: str = "agent-steps") -> None:
    """The options of a watched recipe: the held-out seeds its ``what`` is evaluated on, how often, and the reward."""
    p.add_argument("--eval-seeds", type=seed_list, default=None,
                   help=f"held-out scenario seeds the {what} is evaluated on, comma-separated (default: SEED+1000,"
                        "SEED+1001)")
    p.add_argument("--eval-every", type=count(), default=every,
                   help=f"{unit} between evaluations (default {every:,})")
    p.add_argument("--reward", default="throughput",
                   help="the reward strategy trained on (default throughput: the score; see uavsim plugins)")


def held_out_seeds(p: argparse.ArgumentParser, args) -> list[int]:
    """``--eval-seeds`` (default ``SEED+1000, SEED+1001``); the training ``--seed`` among them is refused."""
    seeds = args.eval_seeds or [(args.seed + 1000 + k) % 2**64 for k in range(2)]
    if args.seed in seeds:
        p.error(f"argument --eval-seeds: {args.seed} is the training --seed: evaluation seeds must be held out")
    return seeds


def check_scenario(parser: argparse.ArgumentParser, args, sets: dict | None = None) -> None:
    """The scenario with the comparison's options (and the training's ``sets``, a reward say), as ``uavsim compare``
    will check it: a refusal is one line, before anything is trained or written."""
    from uavsim.api import check_budget, open_session
    from uavsim.scenario.options import RunOptions

    options = {k: getattr(args, k) for k in ("steps", "runs", "episodes", "seed") if getattr(args, k) is not None}
    try:
        sess = open_session(args.scenario, RunOptions.of({**options, "sets": sets}), modes=[0, 4])
        check_budget(sess, modes=3, out=args.out / "compare")  # the comparison's three modes, in memory and on disk
    except (ScenarioError, UsageError) as exc:
        parser.error(str(exc))


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string (what ``--set KEY=VALUE`` reads): quoted, with ``"``, ``\\`` and every control
    character escaped, so that a path such as ``"t" #`` is the value, not a string and a comment."""
    named = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
    out = []
    for ch in text:
        if ch in named:
            out.append(named[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        elif 0xD800 <= ord(ch) <= 0xDFFF:
            raise ValueError(f"{text[:200]!r} is not UTF-8 text: TOML cannot hold it")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def run_compare(cmd: list[str], **kwargs) -> None:
    """``uavsim compare``; its refusal is its own one line (on stderr), and this script ends with its exit code."""
    done = subprocess.run(cmd, **kwargs)
    if done.returncode != 0:
        raise SystemExit(done.returncode)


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
    p = Parser(description=__doc__.splitlines()[0])
    common_arguments(p, "trained")
    p.add_argument("--train-episodes", type=count(), default=40, help="env episodes to train for (default 40)")
    args = p.parse_args(argv)
    check_scenario(p, args)
    try:
        env = parallel_env(args.scenario, mode=0, steps=args.steps, episodes=args.train_episodes)
    except (ScenarioError, UsageError) as exc:
        p.error(str(exc))
    out = make_folder(p, args.out)
    learning = env.scenario.learning
    q = train(env, args.train_episodes, learning.alpha, learning.gamma, learning.epsilon, args.seed)
    policy = out / "policy.npz"
    np.savez(policy, index=np.array("region"), q=q)
    print(f"trained {args.train_episodes} episodes; policy saved to {policy}")

    # --set reads its value as TOML: the path goes in quoted, whatever characters the folder's name holds.
    cmd = [sys.executable, "-m", "uavsim", "compare", *([args.scenario] if args.scenario else []),
           "--modes", "0,4,5", "--set", f"plugin.policy.path={toml_string(str(policy))}", "--seed", str(args.seed),
           "--out", str(out / "compare"), "--quiet"]
    for option in ("steps", "runs", "episodes"):
        if getattr(args, option) is not None:
            cmd += [f"--{option}", str(getattr(args, option))]
    run_compare(cmd)
    means = mean_throughput(out / "compare" / "episodes.csv")
    names = {"0": "proposed + Q-learning", "4": "proposed + random walk", "5": "proposed + trained policy"}
    for mode in ("0", "4", "5"):
        print(f"mode {mode} ({names[mode]}): mean sum throughput per episode {means[mode]:.1f} bit/s/Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
