"""The benchmark's protocol: train on training seeds, score on held-out seeds, against the oracle.

For every task and training seed ``k`` (``1 .. K``, the scenario seed the learner trains on):

* a learner that learns trains on seed ``k``: Q-learning and team Q-learning for one run of the task's episodes
  (mode 0's reward and parameters), PPO through :func:`uavsim.env.training.train_ppo` (choosing its checkpoint on
  validation seeds of its own, :func:`validation_seeds`, never on the evaluation's);
* then it is played, greedy and no longer learning, on the held-out seeds :func:`eval_seeds` of ``k`` (disjoint
  from every training and validation seed): ``Budget.eval_runs`` runs of ``Task.eval_episodes`` episodes each. Its
  score on
  a seed is ``uavsim compare``'s sum throughput (:func:`uavsim.viz.meantable.mode_means`), its oracle the
  best-cell bound of the same runs (:func:`uavsim.paper.bestcell.best_cell_bound`);
* a learner that learns nothing (random walk, constants, hill-climb) is only played, on the same seeds.

A cell of the table is the mean over ``k`` of the seed-mean score, with the half-width of its Student-t 95%
interval over ``k``, in absolute terms and as a share of the oracle. Q-learning's trained tables are played by the
``policy`` strategy (one table per region, whichever UAV serves it: with the default nodes a region's cells fix its
rate map on every topology; with ``world.nodes = "random"`` they do not, which is what the task ``random-nodes``
measures); team Q-learning's joint table by :mod:`uavsim.benchmark.frozen`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uavsim.api import compare, open_session, simulate
from uavsim.benchmark import frozen
from uavsim.benchmark.tasks import LEARNERS, Learner, Task
from uavsim.extras import install_hint
from uavsim.paper.bestcell import best_cell_bound
from uavsim.plugin.errors import ScenarioError
from uavsim.plugin.protocol import STAY, hookimpl
from uavsim.scenario.options import RunOptions
from uavsim.scenario.schema import Scenario, uav_columns
from uavsim.viz.figures import mean_band, per_episode
from uavsim.viz.meantable import mode_means

#: Held-out evaluation seeds of training seed k: EVAL_BASE + (k - 1) * J + j, j < J.
EVAL_BASE = 1000
#: PPO's validation seeds (its best checkpoint is chosen on them): VALIDATION_BASE + (k - 1) * J + j.
VALIDATION_BASE = 2000
#: The modes the learners are played in: the proposed allocation with a mobility (docs/model.md#modes).
MODE, POLICY_MODE, PLUGIN_POLICY_MODE = 0, 5, 6


def eval_seeds(k: int, per: int) -> list[int]:
    return [EVAL_BASE + (k - 1) * per + j for j in range(per)]


def validation_seeds(k: int, per: int) -> list[int]:
    return [VALIDATION_BASE + (k - 1) * per + j for j in range(per)]


@dataclass(frozen=True)
class Budget:
    """How much of everything: ``--seeds`` and what ``--quick`` shrinks."""

    seeds: int = 5  #: training seeds K
    eval_seeds: int = 2  #: held-out seeds per training seed
    eval_runs: int = 2  #: runs of every held-out evaluation (each its own fading draws and event times)
    eval_episodes: int | None = None  #: None: each task's ``eval_episodes``
    train_episodes: int | None = None  #: the tabular learners' training episodes; None: the scenario's
    ppo_timesteps: int = 100_000  #: PPO's agent-steps per training seed
    ppo_lanes: int = 8  #: runs PPO steps together
    ppo_validation_episodes: int = 3  #: episodes of each validation run (one run per validation seed)


QUICK = Budget(seeds=3, eval_seeds=1, eval_runs=1, eval_episodes=2, train_episodes=20, ppo_timesteps=4_000, ppo_lanes=2,
               ppo_validation_episodes=1)


@dataclass
class Cell:
    """One learner on one task: per training seed, the held-out score and oracle (seed means)."""

    task: str
    learner: str
    scores: list = field(default_factory=list)
    oracles: list = field(default_factory=list)
    agent_steps: int = 0  #: per training seed
    note: str = ""  #: why there are no numbers ("not installed", a refusal), else empty
    train_seconds: list = field(default_factory=list)
    eval_seconds: list = field(default_factory=list)

    def score(self) -> tuple[float, float]:
        return ci(self.scores)

    def share(self) -> tuple[float, float]:
        return ci(100.0 * np.asarray(self.scores) / np.asarray(self.oracles))

    def oracle(self) -> float:
        return float(np.mean(self.oracles))


def ci(values) -> tuple[float, float]:
    """Mean and the half-width of its Student-t 95% interval (0 with one value)."""
    m, h = mean_band(np.asarray(values, dtype=float).reshape(-1, 1))
    return float(m[0]), float(h[0])


def mission(s: Scenario) -> tuple[int, int, int]:
    """``(steps, episodes, UAV columns)`` of a resolved scenario: all the benchmark reads of one."""
    return s.steps, s.episodes, uav_columns(s)


def horizon(path) -> tuple[int, int]:
    """``(slots per episode, training episodes)`` of a task's scenario file."""
    return mission(open_session(path).scenario)[:2]


# -- playing a mobility on one seed ------------------------------------------------------------------------------

def score(path, seed: int, *, runs: int, episodes: int, mode: int, sets: dict, plugins=()) -> float:
    """Mean sum throughput per episode of ``mode`` on scenario seed ``seed`` (compare's number)."""
    sess = open_session(path, RunOptions.of({"seed": seed, "runs": runs, "episodes": episodes, "sets": sets}), list(plugins),
                        modes=[mode])
    res = compare(session=sess, modes=[mode])
    return mode_means(res, res.labels[0])["throughput"][0]


def oracle(path, seed: int, *, runs: int, episodes: int) -> float:
    """The mean best-cell bound per episode of the same runs (the allocations of mode 0, whatever the mobility:
    the tasks' allocations never depend on the moves, tests/benchmark checks it for the dynamic one)."""
    sess = open_session(path, RunOptions.of({"seed": seed, "runs": runs, "episodes": episodes,
                                             "sets": {"strategies.mobility": "constant-stay"}}), modes=[MODE])
    return float(next(iter(best_cell_bound(sess, [MODE]).values())).mean())


# -- training -----------------------------------------------------------------------------------------------------

class LastGreedy:
    """An observer: the mobility agent's greedy policy and the regions at the last episode's end."""

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        self.greedy, self.region = batch.greedy, batch.region.copy()
        self.states, self.regions = batch.next_state.shape[0], batch.priority.shape[1]


def train_tabular(path, seed: int, mobility: str, episodes: int | None) -> tuple[LastGreedy, int]:
    """One training run of ``mobility`` on seed ``seed``; the observer holding its greedy policy, and the agent-steps
    (UAV-slots) it learnt from."""
    sess = open_session(path, RunOptions.of({"seed": seed, "runs": 1, "episodes": episodes, "mode": MODE,
                                             "sets": {"strategies.mobility": mobility}}))
    last = LastGreedy()
    sess.pm.register(last, name="uavsim.benchmark.last-greedy")
    simulate(session=sess)
    steps, eps, uavs = mission(sess.scenario)
    return last, steps * eps * uavs


def region_tables(last: LastGreedy) -> np.ndarray:
    """int ``(regions, S)``: the greedy action of every cell of every region a UAV served (Stay elsewhere)."""
    lanes, uavs = last.region.shape
    acts = np.stack([np.asarray(last.greedy(np.full((lanes, uavs), s, dtype=np.int64))) for s in range(last.states)])
    tables = np.full((last.regions, last.states), STAY, dtype=np.int64)
    for u in range(uavs):
        if last.region[0, u] >= 0:
            tables[last.region[0, u]] = acts[:, 0, u]
    return tables


def _ppo_installed() -> bool:
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


# -- one cell -----------------------------------------------------------------------------------------------------

def run_cell(task: Task, learner: Learner, path: Path, budget: Budget, out: Path, *, oracles: dict,
             progress=None) -> Cell:
    """``learner`` on ``task``: every training seed, trained (if it learns) and played on its held-out seeds."""
    cell = Cell(task.name, learner.name)
    episodes = budget.eval_episodes or task.eval_episodes
    if learner.kind == "ppo" and not _ppo_installed():
        cell.note = f"not installed ({install_hint('sb3')})"
        return cell
    if learner.kind == "team-q":
        try:
            open_session(path, RunOptions.of({"runs": 1, "sets": {"strategies.mobility": learner.mobility}}))
        except ScenarioError as exc:
            cell.note = f"refused: {exc.reason}"
            return cell
    for k in range(1, budget.seeds + 1):
        t0 = time.perf_counter()
        mode, sets, plugins, env, key = MODE, {"strategies.mobility": learner.mobility}, (), {}, None
        if learner.kind == "q":
            last, cell.agent_steps = train_tabular(path, k, learner.mobility, budget.train_episodes)
            policy = out / "policies" / f"{task.name}-q-learning-seed{k}.npz"
            policy.parent.mkdir(parents=True, exist_ok=True)
            np.savez(policy, index=np.array("region"), actions=region_tables(last))
            mode, sets = POLICY_MODE, {"plugin.policy.path": str(policy)}
        elif learner.kind == "team-q":
            last, cell.agent_steps = train_tabular(path, k, learner.mobility, budget.train_episodes)
            key = f"{task.name}-{k}"
            frozen.keep(key, last.greedy.__self__)
            sets = {"strategies.mobility": frozen.NAME, f"plugin.{frozen.NAME}.key": key}
            plugins = ("uavsim.benchmark.frozen",)
        elif learner.kind == "ppo":
            from uavsim.env.training import MODEL_VARIABLE, POLICY, train_ppo

            timesteps = budget.ppo_timesteps * task.ppo_factor
            result = train_ppo(path, seed=k, timesteps=timesteps, out=out / "ppo" / f"{task.name}-seed{k}",
                               eval_seeds=validation_seeds(k, budget.eval_seeds),
                               eval_every=max(1, timesteps // 4), reward=task.reward,
                               lanes=budget.ppo_lanes, progress=False, eval_runs=1,
                               eval_episodes=budget.ppo_validation_episodes)
            cell.agent_steps = int(result.agent_steps)
            mode, sets, plugins = PLUGIN_POLICY_MODE, {"plugin.plugin-policy.name": POLICY}, ("uavsim.env.training",)
            env = {MODEL_VARIABLE: str(result.best_model)}
        t_trained = time.perf_counter()
        seeds = eval_seeds(k, budget.eval_seeds)
        for s in seeds:  # once per task and seed, shared by every learner (and kept out of their timings)
            if (task.name, s) not in oracles:
                oracles[(task.name, s)] = oracle(path, s, runs=budget.eval_runs, episodes=episodes)
        t1 = time.perf_counter()
        saved = {name: os.environ.get(name) for name in env}
        os.environ.update(env)  # where uavsim.env.training's plugin finds the model to play
        try:
            values = [score(path, s, runs=budget.eval_runs, episodes=episodes, mode=mode, sets=sets, plugins=plugins)
                      for s in seeds]
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
            if key is not None:
                frozen.forget(key)
        cell.scores.append(float(np.mean(values)))
        cell.oracles.append(float(np.mean([oracles[(task.name, s)] for s in seeds])))
        cell.train_seconds.append(t_trained - t0)
        cell.eval_seconds.append(time.perf_counter() - t1)
        if progress:
            progress(f"{task.name}: {learner.name}, seed {k}: {cell.scores[-1]:.1f} "
                     f"({100 * cell.scores[-1] / cell.oracles[-1]:.1f}% of the oracle)")
    return cell


def run_benchmark(tasks, folder: Path, budget: Budget, out: Path, learners=LEARNERS, progress=None) -> list[Cell]:
    """Every learner on every task (see the module doc); the cells in the order task, learner."""
    cells, oracles = [], {}
    for task in tasks:
        path = folder / task.file
        for learner in learners:
            cells.append(run_cell(task, learner, path, budget, out, oracles=oracles, progress=progress))
    return cells


# -- the gap of mode 0 to the oracle ------------------------------------------------------------------------------

def gap(path) -> dict:
    """Mode 0 on a scenario as it is: the oracle minus its sum throughput per episode, with the 95% interval over
    the runs (of each run's mean over its episodes), and mode 0's share of the oracle."""
    sess = open_session(path, modes=[MODE])
    res = compare(session=sess, modes=[MODE])
    label = res.labels[0]
    got = per_episode(res, label, "throughput")
    bound = best_cell_bound(sess, [MODE])[label]
    mean, half = ci((bound - got).mean(axis=1))
    steps, episodes, uavs = mission(sess.scenario)
    return {"scenario": str(path), "runs": got.shape[0], "episodes": episodes, "steps": steps,
            "mode0": float(got.mean()), "oracle": float(bound.mean()), "gap": mean, "half": half,
            "share": 100.0 * float(got.mean()) / float(bound.mean())}
