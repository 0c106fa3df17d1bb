"""A learning curve any training loop can keep: held-out evaluations, the best checkpoint, a CSV, a PNG, a line each.

Every recipe (Stable-Baselines3 through :func:`uavsim.env.training.train_ppo`, TorchRL and RLlib in
``examples/``) evaluates its policy the same way and writes the same files; only its library's own logger
(TensorBoard) and its checkpoint format differ.

>>> curve = LearningCurve(out, seeds=[101, 102], scenario="scenarios/default.toml")
>>> row = curve.evaluate(policy, agent_steps=0, iteration=0, episodes=0, episode_return=float("nan"),
...                      save=lambda path: torch.save(net.state_dict(), path), suffix=".pt")
>>> curve.write_png(out / "learning_curve.png", title="TorchRL PPO learning curve")

:meth:`LearningCurve.evaluate` plays a :class:`uavsim.Policy` in mode 6 on each held-out scenario seed exactly as
``uavsim compare --modes 6 --seed S`` does (its greedy actions; the score is compare's sum throughput column,
computed by the same function), saves the checkpoint, appends the row to ``learning_curve.csv`` (:data:`CSV_COLUMNS`,
``score_seed_S`` per seed, the greedy-action counts where a UAV could move, the checkpoint and the wall seconds), keeps
``best`` + suffix as a copy of the best checkpoint so far (a file, or a folder such as RLlib's module), and prints
one line.
"""

from __future__ import annotations

import csv
import shutil
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

from uavsim.plugin.hookspec import hookimpl
from uavsim.plugin.protocol import Policy

ACTION_NAMES = ("up", "down", "left", "right", "stay")
#: The learning curve's first columns; ``score_seed_S`` per held-out seed, then :data:`ACTION_NAMES`,
#: ``checkpoint`` and ``wall_seconds`` follow.
CSV_COLUMNS = ("agent_steps", "iteration", "episodes", "episode_return", "score")
#: The mode that plays a registered policy with the proposed allocation (docs/model.md#modes).
POLICY_MODE = 6
#: The box observation's last five entries are the action mask (``uavsim.env``'s ``"box"`` format).
BOX_MASK_START = 7

#: The policies the hook hands out while :func:`evaluate_policy` runs in this process (none otherwise).
_evaluated: list[Policy] = []


@hookimpl
def uavsim_policies():
    """The policy :func:`evaluate_policy` is playing, while it plays (this module is the plugin that offers it)."""
    return list(_evaluated)


class CountedActions:
    """``act`` that also counts the actions it returns where the UAV could move (its mask allows more than Stay):
    the histogram that tells a policy from a constant."""

    def __init__(self, act: Callable, observation: str) -> None:
        self.act, self.observation = act, observation
        self.counts = np.zeros(len(ACTION_NAMES), dtype=np.int64)

    def __call__(self, obs):
        actions = np.asarray(self.act(obs), dtype=np.int64).reshape(-1)
        mask = obs["action_mask"] if self.observation == "dict" else np.asarray(obs)[:, BOX_MASK_START:]
        movable = np.asarray(mask, dtype=np.float64).sum(axis=1) > 1.5
        self.counts += np.bincount(actions[movable], minlength=len(ACTION_NAMES))
        return actions


def evaluate_policy(policy: Policy, scenario, seeds, *, sets: dict | None = None, runs=None, episodes=None,
                    steps=None) -> tuple[dict, dict]:
    """``({seed: score}, action counts)``: ``policy`` in mode 6 on each scenario seed, scored as ``uavsim compare``
    scores it (a run's mean over its episodes of the sum throughput, averaged over the runs)."""
    from uavsim.api import compare
    from uavsim.viz.meantable import mode_means

    counted = CountedActions(policy.act, policy.observation)
    played = replace(policy, act=counted, plugin="")
    scores = {}
    _evaluated[:] = [played]
    try:
        for s in seeds:
            res = compare(scenario, modes=[POLICY_MODE], seed=s, runs=runs, episodes=episodes, steps=steps,
                          sets={**(sets or {}), "plugin.plugin-policy.name": policy.name}, plugins=[__name__])
            scores[s] = mode_means(res, res.labels[0])["throughput"][0]
    finally:
        _evaluated.clear()
    return scores, dict(zip(ACTION_NAMES, counted.counts.tolist()))


class LearningCurve:
    """The rows of one training's evaluations, written as they come (see the module doc)."""

    def __init__(self, out, seeds, scenario, *, evaluation: dict | None = None, progress: bool = True,
                 name: str = "policy") -> None:
        self.out, self.seeds, self.scenario = Path(out), list(seeds), scenario
        self.evaluation, self.progress, self.name = dict(evaluation or {}), progress, name
        self.rows: list[dict] = []
        self.best: dict = {}
        self.eval_seconds = 0.0
        self.start = time.perf_counter()
        self.columns = [*CSV_COLUMNS, *(f"score_seed_{s}" for s in self.seeds), *ACTION_NAMES, "checkpoint",
                        "wall_seconds"]
        (self.out / "checkpoints").mkdir(parents=True, exist_ok=True)
        with open(self.csv, "w", newline="") as f:
            csv.writer(f).writerow(self.columns)

    @property
    def csv(self) -> Path:
        return self.out / "learning_curve.csv"

    def evaluate(self, policy: Policy, *, agent_steps: int, iteration: int, episodes: int, episode_return: float,
                 save: Callable[[Path], None], suffix: str) -> dict:
        """Evaluate ``policy`` (trained for ``agent_steps``) on the held-out seeds, save it with ``save(path)`` as
        ``checkpoints/NAME-STEPS`` + ``suffix`` (a file or a folder), append its row and return it (``row["best"]``:
        it is the best)."""
        began = time.perf_counter()
        scores, actions = evaluate_policy(policy, self.scenario, self.seeds, **self.evaluation)
        self.eval_seconds += time.perf_counter() - began
        name = Path("checkpoints") / f"{self.name}-{agent_steps}{suffix}"
        save(self.out / name)
        score = float(np.mean(list(scores.values())))
        row = {"agent_steps": int(agent_steps), "iteration": iteration, "episodes": episodes,
               "episode_return": float(episode_return), "score": score,
               **{f"score_seed_{s}": v for s, v in scores.items()}, **actions, "checkpoint": name.as_posix(),
               "wall_seconds": round(time.perf_counter() - self.start, 3)}
        self.rows.append(row)
        with open(self.csv, "a", newline="") as f:
            csv.writer(f).writerow([_cell(row[c]) for c in self.columns])
        best = not self.best or score > self.best["score"]
        if best:
            self.best = row
            _copy(self.out / name, self.out / f"best{suffix}")
        if self.progress:
            moves = ", ".join(f"{a} {actions[a]:,}" for a in ACTION_NAMES)
            print(f"evaluation at {agent_steps:,} agent-steps: held-out score {score:,.1f} (best "
                  f"{self.best['score']:,.1f} at {self.best['agent_steps']:,}); greedy actions: {moves}", flush=True)
        return {**row, "best": best, "scores": scores}

    def write_png(self, path, references: dict | None = None, title: str = "learning curve") -> None:
        """Held-out score (each seed, when several, and their mean), the training return per episode, and
        ``references`` ``{name: score}`` as horizontal lines."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker

        x = [r["agent_steps"] for r in self.rows]
        fig, ax = plt.subplots(figsize=(7, 4.2), dpi=100)
        if len(self.seeds) > 1:
            for s in self.seeds:
                ax.plot(x, [r[f"score_seed_{s}"] for r in self.rows], lw=0.8, alpha=0.5, label=f"held-out seed {s}")
        ax.plot(x, [r["score"] for r in self.rows], lw=2, color="black", marker="o", ms=3,
                label="held-out score" + (" (mean over seeds)" if len(self.seeds) > 1 else f" (seed {self.seeds[0]})"))
        ax.plot(x, [r["episode_return"] for r in self.rows], lw=1.2, ls="--", color="tab:red",
                label="training return per episode (unshaped)")
        for k, (name, value) in enumerate(sorted((references or {}).items(), key=lambda kv: -kv[1])):
            ax.axhline(float(value), lw=0.9, ls=":", color=f"C{(k + 2) % 10}", label=name)
        if self.best:
            b = self.best
            ax.scatter([b["agent_steps"]], [b["score"]], s=60, facecolor="none", edgecolor="black", zorder=5,
                       label="best checkpoint")
        ax.set_xlabel("agent-steps (one UAV, one slot)")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:,.0f}"))
        ax.set_ylabel("sum throughput per episode (bit/s/Hz)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def _copy(source: Path, target: Path) -> None:
    """``source`` to ``target``, a folder whole: the previous best folder goes first, so that none of its files stay."""
    if source.is_dir():
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(source, target)
    else:
        shutil.copyfile(source, target)


def _cell(x) -> str:
    if isinstance(x, float):
        return "" if np.isnan(x) else repr(x)
    return str(x)
