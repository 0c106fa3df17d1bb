"""uavsim's envs as Gymnasium and PettingZoo name them: ``uavsim/SingleUav-v0`` in Gymnasium's registry (``make``
with the scenario's episode length in its spec, ``make_vec`` on the lane vector env), the PettingZoo module
``uavsim_parallel_v0``, and the optional extras of the training libraries."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.wrappers.vector import RecordEpisodeStatistics
from pettingzoo.test import api_test, parallel_api_test

import uavsim
from uavsim.env import ENV_ID, AgentVectorEnv, single_env, uavsim_parallel_v0, vector_env

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
# UAVs that run out of energy within an episode (as in tests/env/test_training_api.py).
DEPLETING = dict(uavs=4, grid=12, regions=4, sets={"uav.energy_min": 10.0, "uav.energy_max": 40.0,
                                                   "energy.flight_j": 0.5})


@pytest.mark.slow
def test_a_fresh_interpreter_makes_both_envs_by_the_id_alone():
    """``gym.make("uavsim.env:uavsim/SingleUav-v0")``: Gymnasium imports the package that registers it."""
    code = """
import sys
import gymnasium as gym
assert "uavsim" not in sys.modules
env = gym.make("uavsim.env:uavsim/SingleUav-v0", steps=10, episodes=1)
obs, info = env.reset(seed=1)
assert obs in env.observation_space
envs = gym.make_vec("uavsim.env:uavsim/SingleUav-v0", num_envs=10, steps=10, episodes=1)
print(env.spec.max_episode_steps, type(envs).__name__, isinstance(envs, gym.vector.VectorEnv), envs.num_envs)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["10", "AgentVectorEnv", "True", "10"]


@pytest.mark.parametrize("kwargs,steps", [({}, 600), ({"steps": 37}, 37),
                                          ({"scenario": str(SCENARIOS / "dynamic-wildfire.toml")}, None)])
def test_the_made_envs_spec_has_the_scenarios_episode_length(kwargs, steps):
    env = gymnasium.make(ENV_ID, **kwargs)
    expected = env.unwrapped.par.scenario.steps
    assert steps is None or expected == steps
    assert env.spec.max_episode_steps == expected
    assert gymnasium.spec(ENV_ID).max_episode_steps is None  # no one number fits every scenario
    assert env.spec.kwargs == kwargs


def test_an_episode_of_the_made_env_lasts_its_steps_and_is_truncated_then():
    env = gymnasium.make(ENV_ID, steps=23, episodes=2)
    env.reset(seed=4)
    for t in range(1, 24):
        obs, reward, terminated, truncated, info = env.step(4)
        assert not terminated and truncated == (t == 23)
    env.reset()  # the next episode of the run
    assert sum(env.step(4)[3] for _ in range(23)) == 1


@pytest.mark.parametrize("observation,normalize", [("dict", False), ("box", True)])
def test_make_vec_is_the_lane_vector_env_with_one_sub_env_per_uav(observation, normalize):
    envs = gymnasium.make_vec(ENV_ID, num_envs=15, observation=observation, normalize=normalize, steps=20)
    assert isinstance(envs, AgentVectorEnv) and isinstance(envs, gymnasium.vector.VectorEnv)
    assert (envs.num_envs, envs.lanes, envs.uavs) == (15, 3, 5)
    one = single_env(observation=observation, normalize=normalize)
    assert envs.single_observation_space == one.observation_space
    assert envs.single_action_space == one.action_space == gymnasium.spaces.Discrete(5)
    assert envs.spec.id == ENV_ID and envs.spec.kwargs["num_envs"] == 15
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    obs, info = envs.reset(seed=3)
    assert obs in envs.observation_space and info["active"].shape == (15,)
    obs, rewards, term, trunc, info = envs.step(np.full(15, 4))
    assert obs in envs.observation_space
    assert rewards.shape == term.shape == trunc.shape == (15,) and np.issubdtype(rewards.dtype, np.floating)


def test_sub_env_k_is_uav_u_of_run_i_of_the_vector_env():
    """Every array of the sub-envs is the vector env's, flattened (i * N + u), through two episodes and a run change."""
    kw = dict(steps=15, episodes=2, observation="box", normalize=True, **DEPLETING)
    envs, venv = vector_env(3, **kw).agents(), vector_env(3, **kw)
    N = venv.uavs
    a, b = envs.reset(seed=8), venv.reset(seed=8)
    assert (a[0] == b[0].reshape(-1, 12)).all() and (a[1]["active"] == b[1]["active"].ravel()).all()
    plan = np.random.default_rng(1).integers(0, 5, size=(40, 3 * N))
    terminated_alone = False
    for actions in plan:
        a, b = envs.step(actions), venv.step(actions.reshape(3, N))
        assert (a[0] == b[0].reshape(-1, 12)).all()
        for x, y in zip(a[1:4], b[1:4]):
            assert (x == y.ravel()).all()
        assert (a[4]["learns"] == b[4]["learns"].ravel()).all()
        done = a[2] | a[3]
        assert ("final_obs" in a[4]) == bool(done.any())
        if "final_obs" in a[4]:
            assert (a[4]["_final_obs"] == done).all()
            last = b[4].get("final_obs", b[0]).reshape(-1, 12)
            for k in range(3 * N):
                assert (a[4]["final_obs"][k] is None) == (not done[k])
                if done[k]:
                    assert (a[4]["final_obs"][k] == last[k]).all()
            terminated_alone |= "final_obs" not in b[4]
    assert terminated_alone  # a UAV ran out of energy before the episode's end: its own end
    assert envs.results().rows == venv.results().rows


def test_record_episode_statistics_records_each_uavs_episode():
    """After an episode every sub-env's return is the sum of its rewards and its length the episode's slots."""
    envs = RecordEpisodeStatistics(gymnasium.make_vec(ENV_ID, num_envs=10, steps=12, episodes=2))
    envs.reset(seed=2)
    total = np.zeros(10)
    for t in range(12):
        _, rewards, term, trunc, info = envs.step(envs.action_space.sample())
        total += rewards
        assert ("episode" in info) == (t == 11)
    assert trunc.all() and not term.any()
    assert (info["_episode"] == True).all()  # noqa: E712
    np.testing.assert_allclose(info["episode"]["r"], total)
    assert (info["episode"]["l"] == 12).all()
    assert len(envs.return_queue) == 10


def test_make_vec_refuses_what_it_cannot_give():
    with pytest.raises(uavsim.UsageError, match=r"num_envs=64 is no whole number of runs of 5 UAVs .*: use 60 or 65"):
        gymnasium.make_vec(ENV_ID, num_envs=64)
    with pytest.raises(uavsim.UsageError, match="agent= is for gymnasium.make"):
        gymnasium.make_vec(ENV_ID, num_envs=5, agent=1)
    with pytest.raises(uavsim.UsageError, match="render_mode must be None"):
        gymnasium.make_vec(ENV_ID, num_envs=5, render_mode="rgb_array")
    with pytest.raises(uavsim.UsageError, match="max_episode_steps=30, but the episodes have 20 steps"):
        gymnasium.make_vec(ENV_ID, num_envs=5, steps=20, max_episode_steps=30)
    assert gymnasium.make_vec(ENV_ID, num_envs=5, max_episode_steps=30).venv.scenario.steps == 30
    with pytest.raises(uavsim.UsageError, match="unknown argument 'runs'"):
        gymnasium.make_vec(ENV_ID, num_envs=5, runs=3)
    with pytest.raises(uavsim.InvalidAction, match=r"shape \(num_envs,\) = \(5,\)"):
        envs = gymnasium.make_vec(ENV_ID, num_envs=5)
        envs.reset(seed=0)
        envs.step(np.full((1, 5), 4))


def test_the_pettingzoo_module_is_named_and_versioned_as_pettingzoos():
    par = uavsim_parallel_v0.parallel_env(steps=30, episodes=2)
    assert par.metadata["name"] == "uavsim_parallel_v0" == uavsim_parallel_v0.__name__.rsplit(".", 1)[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the rate's infinite bound (documented), as in test_env_checkers
        parallel_api_test(par, num_cycles=50)
        api_test(uavsim_parallel_v0.env(steps=30, episodes=2), num_cycles=50)


def test_each_training_library_has_its_extra_and_train_is_their_union():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    names = {"sb3": {"stable-baselines3", "tensorboard", "supersuit"},
             "torchrl": {"torchrl", "tensordict", "tensorboard"}, "rllib": {"ray", "torch", "tensorboardX"}}
    for extra, libraries in names.items():
        reqs = extras[extra]
        assert "uavsim-spectrum[rl]" in reqs
        assert {r.split("[")[0].split(">")[0].split("=")[0] for r in reqs} - {"uavsim-spectrum"} == libraries, extra
    assert extras["train"] == ["uavsim-spectrum[sb3,torchrl,rllib]"]
