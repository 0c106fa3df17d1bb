"""PPO (Stable-Baselines3) on the vector env, watched: a line per iteration, TensorBoard, a CSV, checkpoints, a PNG.

>>> from uavsim.env.training import train_ppo
>>> result = train_ppo("scenarios/default.toml", seed=1, timesteps=200_000, out="trained-ppo",
...                    eval_seeds=[101, 102], eval_every=20_000)
>>> result.best_model, result.best_score          # the held-out checkpoint with the highest score

:func:`train_ppo` trains one policy shared by every UAV of every lane (``vector_env(lanes).sb3()``,
:mod:`uavsim.env.sb3`) on the reward ``reward`` (default ``throughput``: its episode sum is the score,
docs/model.md#reward). Untrained, then every ``eval_every`` agent-steps or so (before the next rollout) and
after the last update, it evaluates the policy on the held-out scenario seeds ``eval_seeds`` exactly as
``uavsim compare --modes 6 --seed S`` does
(the policy in mode 6, its greedy actions; the score is compare's sum throughput column: a run's mean
over its episodes of the sum over UAVs, averaged over the runs), then the mean over the seeds. It keeps
the checkpoint with the best score.

What it writes into ``out``:

* ``tensorboard/``: Stable-Baselines3's own logger (``tensorboard --logdir OUT/tensorboard``): PPO's losses,
  ``rollout/episode_return`` (a run's return per episode, the sum over its UAVs, mean over the lanes),
  ``eval/score`` and ``eval/score_seed_S``;
* ``learning_curve.csv``: one row per evaluation (:data:`CSV_COLUMNS`, then ``score_seed_S`` per held-out
  seed, the greedy-action counts, the checkpoint, the wall seconds since the start);
* ``checkpoints/ppo-STEPS.zip`` (every evaluated policy), ``best.zip`` (the best of them), ``ppo.zip``
  (the last);
* ``learning_curve.png``: held-out score and training return against agent-steps.

A saved model goes back into ``uavsim compare`` through this module, which is also a plugin:
``UAVSIM_PPO_MODEL=OUT/best.zip uavsim compare -p uavsim.env.training --modes 0,6`` (the policy
``ppo``: greedy actions on the :class:`Features` of the raw box observations).

What PPO learns from. The network sees :class:`Features` of the env's raw box (one-hot region and cell,
role, energy, last rate, action mask): with the fixed nodes of ``world.nodes = "default"`` a region and a cell
fix a UAV's rate map (up to the relay's fading), so this observation is enough to head for each region's best
cell; a node that moves (docs/model.md#dynamics) it notices only through its own rate. The reward is
``reward`` plus potential-based shaping by the last rate, ``k (gamma * r(t) - r(t-1))`` with
``k = 1 / (1 - gamma)`` (:class:`uavsim.env.sb3.FeatureVecEnv`): shaping of this form keeps the optimal
policies, and it pays a move that raised the rate at once rather than spread thinly over the slots after it.
PPO then sees that reward scaled by the running spread of its discounted return (SB3's ``VecNormalize``).
Without the two, the policies measured settled on one action everywhere, ``constant-right`` (97% of the
best-cell bound on the default world, a wide local optimum); docs/howto/train-agent.md#watch has the numbers.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uavsim.env.curve import ACTION_NAMES, CSV_COLUMNS, POLICY_MODE, LearningCurve, evaluate_policy  # noqa: F401
from uavsim.plugin.errors import UsageError, check_integer
from uavsim.plugin.hookspec import hookimpl
from uavsim.plugin.protocol import Policy
from uavsim.scenario.schema import MAX_SEED

try:  # the module is also the plugin that plays a saved model, and imports without the library (then trains nothing)
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError:
    BaseCallback = object

#: The policy's name in uavsim's registry (``--set plugin.plugin-policy.name=ppo`` picks it).
POLICY = "ppo"
#: Where ``uavsim compare -p uavsim.env.training`` finds the saved model.
MODEL_VARIABLE = "UAVSIM_PPO_MODEL"
#: The mode whose strategies the training env keeps (the env's moves replace its mobility): mode 6's allocation.
TRAIN_MODE = 0
#: PPO's settings unless ``ppo=`` says otherwise. ``n_steps`` slots per iteration for every index (lanes x UAVs);
#: gamma 0.99 looks ~100 slots ahead, enough to cross a region of the default scenario (9 x 9 cells).
PPO_DEFAULTS = {"n_steps": 128, "n_epochs": 10, "learning_rate": 3e-4, "gamma": 0.99, "gae_lambda": 0.95,
                "ent_coef": 0.01, "clip_range": 0.2}
#: The observation format the policy is played on: the raw box, turned into :class:`Features` by the policy.
OBSERVATION, NORMALIZE = "box", False
MASK_START = 7  # the box's last five entries are the action mask
#: ``rate`` is shown as ``r / (r + RATE_SCALE)``, as the env's normalised observations show it.
RATE_SCALE = 4.0


def last_rate(obs) -> np.ndarray:
    """The shaping potential of raw box rows ``(K, 12)``: the last rate each shows (0 for a gone UAV's zeros)."""
    return np.asarray(obs, dtype=np.float64)[:, 6]


class Features:
    """What PPO's network sees of a raw box observation (``observation="box"``, ``normalize=False``), in [0, 1]:
    one-hot region (none, 0 .. M-1), one-hot local ``x`` and ``y``, one-hot role, the energy over the largest
    battery, ``r / (r + 4)`` of the last rate, and the action mask.

    One-hot, so that "region m, column x" is an input of its own and a policy that heads for each region's best
    cell is close to a table; scaled reals (the env's ``normalize=True``) would leave the network to carve the
    regions out of one input. ``sizes`` (regions, width, height, largest energy) come from the env's raw
    observation space and are saved with the model, so that the plugin rebuilds the same features.
    """

    def __init__(self, regions: int, width: int, height: int, energy: float) -> None:
        self.sizes = {"regions": int(regions), "width": int(width), "height": int(height), "energy": float(energy)}
        self.regions, self.width, self.height, self.energy = int(regions), int(width), int(height), float(energy)
        self.size = (regions + 1) + width + height + 3 + 2 + 5

    @classmethod
    def of_space(cls, space) -> "Features":
        """The features of an env's raw box space (its ``high``: cell, x, y, role, region, energy, rate, mask)."""
        high = np.asarray(space.high, dtype=np.float64)
        return cls(int(high[4]) + 1, int(high[1]) + 1, int(high[2]) + 1, float(high[5]))

    def space(self):
        from gymnasium import spaces

        return spaces.Box(0.0, 1.0, (self.size,), dtype=np.float32)

    def __call__(self, obs) -> np.ndarray:
        """``(K, 12)`` raw box rows -> ``(K, size)`` float32 features. A gone UAV's zero row stays mostly zero
        (region none, cell (0, 0), Stay only)."""
        obs = np.asarray(obs, dtype=np.float32)
        k = obs.shape[0]
        out = np.zeros((k, self.size), dtype=np.float32)
        rows = np.arange(k)
        at = 0
        region = np.clip(obs[:, 4].astype(np.int64) + 1, 0, self.regions)
        out[rows, at + region] = 1.0
        at += self.regions + 1
        out[rows, at + np.clip(obs[:, 1].astype(np.int64), 0, self.width - 1)] = 1.0
        at += self.width
        out[rows, at + np.clip(obs[:, 2].astype(np.int64), 0, self.height - 1)] = 1.0
        at += self.height
        out[rows, at + np.clip(obs[:, 3].astype(np.int64), 0, 2)] = 1.0
        at += 3
        out[:, at] = obs[:, 5] / self.energy if self.energy > 0 else 0.0
        rate = np.maximum(obs[:, 6], 0.0)
        out[:, at + 1] = rate / (rate + RATE_SCALE)
        at += 2
        out[:, at:at + 5] = obs[:, MASK_START:MASK_START + 5]
        return out


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train_ppo` made and measured."""

    best_model: Path  #: the checkpoint with the highest held-out score (``OUT/best.zip``)
    best_score: float  #: its score: mean over the held-out seeds of compare's sum throughput
    best_agent_steps: int  #: the agent-steps it had trained for
    agent_steps: int  #: agent-steps trained (a multiple of ``lanes x UAVs x n_steps``, at least ``timesteps``)
    seconds: float  #: wall seconds of the whole call, evaluations included
    eval_seconds: float  #: of which spent evaluating
    csv: Path  #: ``OUT/learning_curve.csv``
    tensorboard: Path  #: ``OUT/tensorboard``
    png: Path  #: ``OUT/learning_curve.png``
    final_model: Path  #: ``OUT/ppo.zip``
    best_actions: dict = field(default_factory=dict)  #: the best checkpoint's greedy actions on its evaluation

    @property
    def train_rate(self) -> float:
        """Agent-steps per wall second of training (evaluations excluded)."""
        return self.agent_steps / max(self.seconds - self.eval_seconds, 1e-9)


class GreedyPolicy:
    """A PPO model's greedy action for each row of box observations."""

    def __init__(self, model) -> None:
        self.policy = model.policy
        self.features = Features(**model.uavsim_features)

    def __call__(self, obs):
        import torch

        obs = np.asarray(obs, dtype=np.float32)
        self.policy.set_training_mode(False)  # as predict() does
        with torch.no_grad():  # predict(deterministic=True)'s action, without its checks and copies (half the time)
            actions = self.policy.get_distribution(torch.as_tensor(self.features(obs))).mode().numpy()
        return np.asarray(actions, dtype=np.int64).reshape(-1)


@hookimpl
def uavsim_policies():
    """``ppo``: the model saved at ``$UAVSIM_PPO_MODEL`` (none when it is unset)."""
    path = os.environ.get(MODEL_VARIABLE)
    if not path:
        return []
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:
        from uavsim.env.extras import install_hint

        raise ImportError(f"needs {exc.name} (not installed): {install_hint('sb3')}") from None
    torch.set_num_threads(1)
    return [policy_of(PPO.load(path, device="cpu"), f"PPO loaded from {path}")]


def policy_of(model, description: str = "") -> Policy:
    """``model`` (a Stable-Baselines3 PPO) as uavsim's policy object ``ppo``."""
    return Policy(POLICY, GreedyPolicy(model), observation=OBSERVATION, normalize=NORMALIZE, description=description)


def evaluate(model, scenario, seeds, *, sets: dict | None = None, runs=None, episodes=None, steps=None):
    """``({seed: score}, action counts)``: the greedy policy of ``model`` in mode 6 on each scenario seed, the
    score being the sum throughput ``uavsim compare`` prints (:func:`uavsim.env.curve.evaluate_policy`)."""
    return evaluate_policy(policy_of(model, "the PPO policy being trained"), scenario, seeds, sets=sets, runs=runs,
                           episodes=episodes, steps=steps)


def _checked(seed, timesteps, eval_seeds, eval_every, lanes, out) -> tuple[int, int, list[int], int, int, Path]:
    seed = check_integer("train_ppo: seed", seed, 0, MAX_SEED)
    timesteps = check_integer("train_ppo: timesteps", timesteps, 1)
    eval_every = check_integer("train_ppo: eval_every", eval_every, 1)
    lanes = check_integer("train_ppo: lanes", lanes, 1, 4096)
    if isinstance(eval_seeds, (str, bytes)) or not hasattr(eval_seeds, "__iter__"):
        raise UsageError(f"train_ppo: eval_seeds must be a list of scenario seeds, got {type(eval_seeds).__name__}")
    seeds = [check_integer("train_ppo: eval_seeds", s, 0, MAX_SEED) for s in eval_seeds]
    if not seeds:
        raise UsageError("train_ppo: eval_seeds is empty: give at least one held-out scenario seed")
    if seed in seeds:
        raise UsageError(f"train_ppo: eval_seeds must be held out: {seed} is the training seed")
    if len(set(seeds)) != len(seeds):
        raise UsageError(f"train_ppo: eval_seeds has repeats: {seeds}")
    if out is None:
        raise UsageError("train_ppo: out must be a folder path")
    return seed, timesteps, seeds, eval_every, lanes, Path(out)


def train_ppo(scenario, *, seed: int, timesteps: int, out, eval_seeds, eval_every: int, reward: str = "throughput",
              lanes: int = 16, progress: bool = True, sets: dict | None = None, steps: int | None = None,
              eval_runs: int | None = None, eval_episodes: int | None = None, ppo: dict | None = None,
              normalize_reward: bool = True, shaping: float | None = None,
              references: dict | None = None) -> TrainResult:
    """Train PPO on ``scenario`` (a TOML path, a dict or None: the default) and watch it (see the module doc).

    ``seed``: the training scenario seed (topology and streams) and PPO's seed; ``eval_seeds``: the held-out
    scenario seeds, none equal to ``seed``. ``timesteps``: agent-steps (one UAV, one slot) to train for;
    ``eval_every``: agent-steps between evaluations. ``reward``: the reward strategy trained on
    (``strategies.reward``); ``sets``: further scenario keys (``{"plugin.throughput.move_cost": 0.5}``),
    for training and evaluation alike; ``steps``: slots per episode, for both. ``eval_runs`` and
    ``eval_episodes``: the evaluation's runs and episodes (default: the scenario's). ``lanes``: runs stepped
    together. ``ppo``: PPO settings over :data:`PPO_DEFAULTS`. ``progress``: a line per iteration on stdout.
    ``shaping``: the factor ``k`` of the potential-based shaping of the reward by the last rate
    (:class:`uavsim.env.sb3.FeatureVecEnv`; default ``1 / (1 - gamma)``, 0: none); ``normalize_reward``: PPO
    learns from the (shaped) reward scaled by the running spread of its discounted return (SB3's
    ``VecNormalize``). Both change what PPO learns from, never the score it is judged by. ``references``:
    ``{name: score}`` drawn as horizontal lines on the PNG (baselines of the same evaluation, say).
    Bad arguments raise :class:`uavsim.UsageError` (or :class:`uavsim.ScenarioError` for the scenario's),
    before anything is trained or written. Training runs on one torch thread.
    """
    seed, timesteps, seeds, eval_every, lanes, out = _checked(seed, timesteps, eval_seeds, eval_every, lanes, out)
    from collections.abc import Mapping

    if references is not None and not (isinstance(references, Mapping) and all(
            isinstance(v, (int, float)) and np.isfinite(v) for v in references.values())):
        raise UsageError(f"train_ppo: references must be a dict of names to finite scores, got {references!r}")
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import configure
    except ImportError as exc:
        from uavsim.env.extras import install_hint

        raise ImportError(f"train_ppo needs {exc.name} (not installed): {install_hint('sb3')}") from None

    from uavsim.env.vector import vector_env

    train_sets = {**(sets or {}), "strategies.reward": reward}
    settings = {**PPO_DEFAULTS, **(ppo or {})}
    from uavsim.env.sb3 import FeatureVecEnv

    vector = vector_env(lanes, scenario, TRAIN_MODE, steps=steps, sets=train_sets, observation=OBSERVATION,
                        normalize=NORMALIZE)
    features = Features.of_space(vector.agent_observation_space)
    if shaping is None and not 0 <= settings["gamma"] < 1:
        raise UsageError(f"train_ppo: ppo['gamma'] must be in [0, 1) for the default shaping 1 / (1 - gamma), got "
                         f"{settings['gamma']!r}")
    k = 1.0 / (1.0 - settings["gamma"]) if shaping is None else float(shaping)
    if not (np.isfinite(k) and k >= 0):
        raise UsageError(f"train_ppo: shaping must be a finite number >= 0, got {shaping!r}")
    shown = FeatureVecEnv(vector.sb3(), features, features.space(), potential=last_rate, shaping=k,
                          gamma=settings["gamma"])
    venv = shown
    if normalize_reward:  # the value net learns returns of order 1 instead of r / (1 - gamma), hundreds of bit/s/Hz
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(shown, norm_obs=False, norm_reward=True, gamma=settings["gamma"])
    # The evaluation's scenario is checked now too, so a bad one fails before training.
    from uavsim.api import open_session
    from uavsim.scenario.options import RunOptions

    open_session(scenario, RunOptions.of({"seed": seeds[0], "mode": POLICY_MODE, "steps": steps, "runs": eval_runs,
                                          "episodes": eval_episodes, "sets": sets}), plugins=["uavsim.env.curve"])
    settings.setdefault("batch_size", settings["n_steps"] * venv.num_envs // 4)
    try:
        (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"train_ppo: out: cannot create {out} ({exc.strerror})") from None
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: the same numbers on every machine, and the other core left free
    try:
        model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **settings)
        model.uavsim_features = features.sizes  # saved with the model (SB3 saves its attributes): the plugin's features
        model.set_logger(configure(str(out / "tensorboard"), ["tensorboard"]))
        watch = Watch(out, shown, scenario, seeds, eval_every, lanes, progress, timesteps,
                      dict(sets=sets, runs=eval_runs, episodes=eval_episodes, steps=steps))
        start = time.perf_counter()
        watch.start = start
        model.learn(total_timesteps=timesteps, callback=watch)
        watch.evaluate_now(model)  # the policy after the last update
        model.save(out / "ppo.zip")
        seconds = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
        venv.close()
    watch.write_png(out / "learning_curve.png", references or {})
    best = watch.best
    return TrainResult(best_model=out / "best.zip", best_score=best["score"], best_agent_steps=best["agent_steps"],
                       agent_steps=int(model.num_timesteps), seconds=seconds, eval_seconds=watch.eval_seconds,
                       csv=out / "learning_curve.csv", tensorboard=out / "tensorboard", png=out / "learning_curve.png",
                       final_model=out / "ppo.zip", best_actions={a: best[a] for a in ACTION_NAMES})


class Watch(BaseCallback):
    """The callback of :func:`train_ppo`: training return per episode, the evaluations (a
    :class:`uavsim.env.curve.LearningCurve`), SB3's logger and the lines."""

    def __init__(self, out: Path, shown, scenario, seeds, every: int, lanes: int, progress: bool, timesteps: int,
                 evaluation: dict) -> None:
        super().__init__(verbose=0)
        self.shown = shown  # the FeatureVecEnv: its rewards are the env's, before any normalisation
        self.curve = LearningCurve(out, seeds, scenario, evaluation=evaluation, progress=progress, name="ppo")
        self.every, self.lanes, self.progress, self.timesteps = every, lanes, progress, timesteps
        self.next_eval = 0  # the untrained policy is evaluated first: the curve's start
        self.iteration = 0
        self.episode_sum = 0.0
        self.returns: list[float] = []  # finished episodes' returns since the last evaluation
        self.fresh: list[float] = []  # ... since the last iteration
        self.episodes = 0
        self.last_return = float("nan")

    @property
    def best(self) -> dict:
        return self.curve.best

    @property
    def eval_seconds(self) -> float:
        return self.curve.eval_seconds

    def _on_step(self) -> bool:
        rewards, dones = self.shown.rewards, self.locals["dones"]
        self.episode_sum += float(np.sum(rewards))
        if dones.all():  # every lane's episode ends at the same slot: every index is done then, and only then
            self.returns.append(self.episode_sum / self.lanes)
            self.fresh.append(self.returns[-1])
            self.episode_sum = 0.0
            self.episodes += 1
        return True

    def _on_rollout_start(self) -> None:
        # Before a rollout the policy is the one trained on num_timesteps agent-steps: evaluated and saved as that.
        if self.model.num_timesteps >= self.next_eval:
            self.evaluate_now(self.model)

    def _on_rollout_end(self) -> None:
        self.iteration += 1
        if self.fresh:
            self.last_return = float(np.mean(self.fresh))
            self.logger.record("rollout/episode_return", self.last_return)
            self.fresh = []
        if self.progress:
            steps, last = self.model.num_timesteps, self.curve.rows[-1]
            rate = steps / max(time.perf_counter() - self.curve.start - self.eval_seconds, 1e-9)
            print(f"iteration {self.iteration:>4}  {steps:>10,}/{self.timesteps:,} agent-steps  {rate:>7,.0f}/s  "
                  f"episode return {self.last_return:>10,.1f}  held-out score {last['score']:,.1f} at "
                  f"{last['agent_steps']:,}", flush=True)

    def evaluate_now(self, model) -> None:
        """Evaluate ``model`` on the held-out seeds, save it, and write the row (the CSV, TensorBoard, a line)."""
        steps = int(model.num_timesteps)
        row = self.curve.evaluate(policy_of(model, "the PPO policy being trained"), agent_steps=steps,
                                  iteration=self.iteration, episodes=self.episodes,
                                  episode_return=float(np.mean(self.returns)) if self.returns else float("nan"),
                                  save=model.save, suffix=".zip")
        self.returns = []
        self.logger.record("eval/score", row["score"])
        for s, v in row["scores"].items():
            self.logger.record(f"eval/score_seed_{s}", v)
        self.logger.dump(steps)  # at the agent-steps this policy was trained on
        self.next_eval = steps + self.every

    def write_png(self, path: Path, references: dict) -> None:
        self.curve.write_png(path, references, title="PPO learning curve")
