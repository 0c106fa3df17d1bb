"""``uavsim.env.training.train_ppo``: PPO trained on the vector env, watched.

* a tiny training writes the TensorBoard event file, the learning-curve CSV with its columns, the PNG, a
  checkpoint per evaluation and the best one; the CSV counts the episodes and agent-steps the schedule implies;
* the CSV's score of a checkpoint is the sum throughput ``uavsim compare --modes 6`` prints for it on that
  held-out seed (and the mean of ``episodes.csv`` to the last digit); the greedy-action counts are those of
  every slot where a UAV could move;
* the features are the documented one-hot encoding, and the shaping ``k (gamma phi(s') - phi(s))``, by hand
  (truncation, termination, a new episode);
* bad arguments are refused before anything is trained or written.

Needs Stable-Baselines3 and torch (the ``sb3`` extra); skipped without them.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from conftest import run_cli  # noqa: E402
from uavsim import UsageError  # noqa: E402
from uavsim.env.training import ACTION_NAMES, CSV_COLUMNS, MODEL_VARIABLE, Features, train_ppo  # noqa: E402

# 2 lanes x 5 UAVs x 128 slots = 1,280 agent-steps per iteration; 50-slot episodes.
LANES, UAVS, N_STEPS, STEPS = 2, 5, 128, 50
EVAL = dict(eval_runs=2, eval_episodes=2)
HELD_OUT = 7


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    result = train_ppo(None, seed=1, timesteps=3000, out=out, eval_seeds=[HELD_OUT], eval_every=2000, lanes=LANES,
                       steps=STEPS, progress=True, **EVAL)
    rows = list(csv.DictReader(open(result.csv, newline="")))
    return out, result, rows


def test_a_tiny_training_writes_tensorboard_csv_png_and_checkpoints(trained):
    out, result, rows = trained
    assert list(out.glob("tensorboard/events.out.tfevents.*"))
    assert result.png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = next(csv.reader(open(result.csv, newline="")))
    assert header == [*CSV_COLUMNS, f"score_seed_{HELD_OUT}", *ACTION_NAMES, "checkpoint", "wall_seconds"]
    # 3,000 agent-steps are 3 iterations (3,840): evaluated untrained (0), before the first rollout at least
    # 2,000 agent-steps later (2,560), and after the last update (3,840).
    assert result.agent_steps == 3 * LANES * UAVS * N_STEPS
    assert [int(r["agent_steps"]) for r in rows] == [0, 2560, 3840]
    # An episode is 50 slots: 256 slots hold 5 of them, 384 hold 7; the untrained policy has seen none.
    assert [int(r["episodes"]) for r in rows] == [0, 5, 7]
    assert rows[0]["episode_return"] == "" and all(float(r["episode_return"]) > 0 for r in rows[1:])
    for r in rows:
        assert (out / r["checkpoint"]).is_file()
    best = max(rows, key=lambda r: float(r["score"]))
    assert result.best_score == float(best["score"]) and result.best_agent_steps == int(best["agent_steps"])
    assert result.best_model.read_bytes() == (out / best["checkpoint"]).read_bytes()
    assert result.final_model.is_file()


def test_the_tensorboard_log_holds_the_evaluations_and_the_episode_return(trained):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, _, rows = trained
    acc = EventAccumulator(str(out / "tensorboard"))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert {"eval/score", f"eval/score_seed_{HELD_OUT}", "rollout/episode_return"} <= set(tags)
    scores = {e.step: e.value for e in acc.Scalars("eval/score")}
    assert scores == pytest.approx({int(r["agent_steps"]): float(r["score"]) for r in rows}, rel=1e-6)


def test_the_csv_score_is_what_compare_prints_for_that_checkpoint(trained, tmp_path):
    out, _, rows = trained
    row = rows[-1]
    r = run_cli("compare", "-p", "uavsim.env.training", "--modes", "6", "--seed", HELD_OUT, "--steps", STEPS,
                "--runs", EVAL["eval_runs"], "--episodes", EVAL["eval_episodes"], "--out", tmp_path / "c",
                env_extra={MODEL_VARIABLE: str(out / row["checkpoint"])})
    assert r.returncode == 0, r.stderr
    line = next(x for x in r.stdout.splitlines() if x.strip().startswith("6 "))
    printed = re.search(r"\s([\d,]+(?:\.\d+)?) ±", line).group(1)
    score = float(row["score"])
    assert printed == f"{score:,.0f}" if score >= 1000 else printed == f"{score:.4g}"
    with open(tmp_path / "c" / "episodes.csv", newline="") as f:
        episodes = list(csv.DictReader(f))
    per_run = {}
    for e in episodes:
        per_run.setdefault(e["run"], {}).setdefault(e["episode"], 0.0)
        per_run[e["run"]][e["episode"]] += float(e["throughput"])
    mean = np.mean([np.mean(list(v.values())) for v in per_run.values()])
    assert float(row[f"score_seed_{HELD_OUT}"]) == pytest.approx(mean, rel=1e-12)
    # the greedy-action counts cover every slot where a UAV could move (all of them, in this short a run)
    counts = sum(int(row[a]) for a in ACTION_NAMES)
    assert counts == EVAL["eval_runs"] * EVAL["eval_episodes"] * STEPS * UAVS


def test_features_are_the_one_hot_encoding_by_hand():
    f = Features(regions=4, width=3, height=2, energy=10.0)
    #            cell x  y  role region energy rate | mask U D L R S
    row = np.array([[5, 2, 1, 1, 3, 5.0, 4.0, 0, 1, 1, 0, 1],
                    [0, 0, 0, 2, -1, 0.0, 0.0, 0, 0, 0, 0, 1]], dtype=np.float32)
    got = f(row)
    assert got.shape == (2, (4 + 1) + 3 + 2 + 3 + 2 + 5) == (2, f.size)
    assert got[0].tolist() == [0, 0, 0, 0, 1,  0, 0, 1,  0, 1,  0, 1, 0,  0.5, 0.5,  0, 1, 1, 0, 1]
    assert got[1].tolist() == [1, 0, 0, 0, 0,  1, 0, 0,  1, 0,  0, 0, 1,  0.0, 0.0,  0, 0, 0, 0, 1]


@pytest.mark.parametrize("given, reason", [
    (dict(eval_seeds=[1]), "train_ppo: eval_seeds must be held out: 1 is the training seed"),
    (dict(eval_seeds=[]), "train_ppo: eval_seeds is empty: give at least one held-out scenario seed"),
    (dict(eval_seeds=[3, 3]), "train_ppo: eval_seeds has repeats: [3, 3]"),
    (dict(eval_seeds="3"), "train_ppo: eval_seeds must be a list of scenario seeds, got str"),
    (dict(timesteps=0), "train_ppo: timesteps"),
    (dict(lanes=0), "train_ppo: lanes"),
    (dict(eval_every=-1), "train_ppo: eval_every"),
])
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, given, reason):
    args = {**dict(seed=1, timesteps=100, out=tmp_path / "out", eval_seeds=[2], eval_every=100), **given}
    with pytest.raises(UsageError) as exc:
        train_ppo(None, **args)
    assert str(exc.value).startswith(reason)
    assert not (tmp_path / "out").exists()


def test_a_bad_scenario_key_is_refused_before_anything_is_written(tmp_path):
    from uavsim import ScenarioError

    with pytest.raises(ScenarioError):
        train_ppo(None, seed=1, timesteps=100, out=tmp_path / "out", eval_seeds=[2], eval_every=100,
                  sets={"plugin.throughput.move_cost": -1.0})
    assert not (tmp_path / "out").exists()


def test_the_plugin_without_a_model_registers_no_policy(monkeypatch):
    from uavsim.env import training

    monkeypatch.delenv(MODEL_VARIABLE, raising=False)
    assert training.uavsim_policies() == []


def test_progress_prints_a_line_per_iteration(trained, capsys):
    # the fixture ran with progress=True before capsys existed: train a second, shorter run here
    out = Path(trained[0]).parent / "progress"
    train_ppo(None, seed=1, timesteps=1000, out=out, eval_seeds=[HELD_OUT], eval_every=10**6, lanes=LANES,
              steps=STEPS, **EVAL)
    lines = capsys.readouterr().out.splitlines()
    # the untrained policy's evaluation, the one iteration (1,280 agent-steps), the trained policy's evaluation
    assert [x.split(":")[0] for x in lines] == ["evaluation at 0 agent-steps", lines[1].split(":")[0],
                                                 "evaluation at 1,280 agent-steps"]
    assert lines[1].startswith("iteration    1       1,280/1,000 agent-steps")
    assert all("held-out score" in x for x in lines)


class Scripted:
    """A VecEnv of two indices that replays given steps: ``(rates, rewards, dones, infos)``; raw box rows whose
    only non-zero entry is the rate (index 6)."""

    def __init__(self, first, steps):
        from gymnasium import spaces
        from stable_baselines3.common.vec_env import VecEnv

        class Env(VecEnv):
            def __init__(env):
                super().__init__(2, spaces.Box(-np.inf, np.inf, (12,), np.float32), spaces.Discrete(5))
                env.steps = list(steps)

            def reset(env):
                return rows(first)

            def step_async(env, actions):
                pass

            def step_wait(env):
                rates, rewards, dones, infos = env.steps.pop(0)
                return rows(rates), np.array(rewards, float), np.array(dones), infos

            def close(env): pass
            def get_attr(env, name, indices=None): return [None, None]
            def set_attr(env, name, value, indices=None): pass
            def env_method(env, name, *a, indices=None, **k): return [None, None]
            def env_is_wrapped(env, cls, indices=None): return [False, False]
            def seed(env, seed=None): return [seed, seed]

        self.env = Env()


def rows(rates):
    out = np.zeros((len(rates), 12), np.float32)
    out[:, 6] = rates
    return out


def test_the_shaping_is_k_times_gamma_phi_next_minus_phi_by_hand():
    from gymnasium import spaces

    from uavsim.env.sb3 import FeatureVecEnv
    from uavsim.env.training import last_rate

    steps = [([3, 0], [1, 1], [False, True], [{}, {"terminal_observation": rows([5])[0], "TimeLimit.truncated": True}]),
             ([3, 4], [0, 0], [True, False],
              [{"terminal_observation": rows([7])[0], "TimeLimit.truncated": False}, {}])]
    env = FeatureVecEnv(Scripted([1, 2], steps).env, lambda o: np.asarray(o), spaces.Box(-1, 1, (12,)),
                        potential=last_rate, shaping=2.0, gamma=0.5)
    env.reset()
    env.step_async(np.zeros(2, int))
    _, shaped, _, infos = env.step_wait()
    # index 0: 1 + 2 (0.5 * 3 - 1) = 2; index 1 truncated, phi(terminal) = 5: 1 + 2 (0.5 * 5 - 2) = 2
    assert shaped.tolist() == [2.0, 2.0] and env.rewards.tolist() == [1.0, 1.0]
    assert infos[1]["terminal_observation"][6] == 5  # passed through the features
    env.step_async(np.zeros(2, int))
    _, shaped, _, _ = env.step_wait()
    # index 0 terminated: phi = 0, 0 + 2 (0 - 3) = -6; index 1 began anew at rate 0: 0 + 2 (0.5 * 4 - 0) = 4
    assert shaped.tolist() == [-6.0, 4.0] and env.rewards.tolist() == [0.0, 0.0]


def test_without_shaping_the_rewards_pass_unchanged():
    from gymnasium import spaces

    from uavsim.env.sb3 import FeatureVecEnv

    steps = [([3, 0], [1.5, -2], [False, False], [{}, {}])]
    env = FeatureVecEnv(Scripted([1, 2], steps).env, lambda o: np.asarray(o), spaces.Box(-1, 1, (12,)))
    env.reset()
    env.step_async(np.zeros(2, int))
    assert env.step_wait()[1].tolist() == [1.5, -2.0]


@pytest.mark.parametrize("given, reason", [
    (dict(shaping=-1.0), "train_ppo: shaping must be a finite number >= 0, got -1.0"),
    (dict(shaping=float("nan")), "train_ppo: shaping must be a finite number >= 0, got nan"),
    (dict(ppo={"gamma": 1.0}), "train_ppo: ppo['gamma'] must be in [0, 1) for the default shaping"),
])
def test_a_bad_shaping_is_refused_before_anything_is_written(tmp_path, given, reason):
    with pytest.raises(UsageError) as exc:
        train_ppo(None, seed=1, timesteps=100, out=tmp_path / "out", eval_seeds=[2], eval_every=100, **given)
    assert str(exc.value).startswith(reason)
    assert not (tmp_path / "out").exists()


def test_the_same_call_gives_the_same_learning_curve(trained, tmp_path):
    """One torch thread and seeded streams: every column but the wall seconds is the same, and so is the model."""
    out, _, rows = trained
    again = train_ppo(None, seed=1, timesteps=3000, out=tmp_path / "again", eval_seeds=[HELD_OUT], eval_every=2000,
                      lanes=LANES, steps=STEPS, progress=False, **EVAL)
    rows2 = list(csv.DictReader(open(again.csv, newline="")))
    drop = lambda rs: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rs]  # noqa: E731
    assert drop(rows2) == drop(rows)
    import torch
    from stable_baselines3 import PPO

    a = PPO.load(out / "ppo.zip", device="cpu").policy.state_dict()
    b = PPO.load(again.final_model, device="cpu").policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


RECIPE = Path(__file__).resolve().parents[2] / "examples" / "train_sb3_ppo.py"


@pytest.mark.parametrize("args, line", [
    (["--reward", "nosuch"], "<command line>: strategies.reward: no strategy named 'nosuch' (available: best-so-far, "
                             "rate-change, throughput)"),
    (["--seed", "5", "--eval-seeds", "5,6"], "argument --eval-seeds: 5 is the training --seed: evaluation seeds must "
                                             "be held out"),
    (["--eval-seeds", "5,5"], "argument --eval-seeds: repeated seeds in '5,5'"),
    (["--eval-every", "0"], "argument --eval-every: expected an integer in 1..1,000,000,000,000, got '0'"),
])
def test_the_recipe_refuses_a_bad_argument_in_one_line_and_writes_nothing(tmp_path, args, line):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(RECIPE), "--out", "o", *args], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert (r.returncode, r.stdout, r.stderr) == (2, "", f"train_sb3_ppo.py: error: {line}\n")
    assert not list(tmp_path.iterdir())
