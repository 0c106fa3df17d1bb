"""The env libraries' own checkers on every env variant uavsim offers: gymnasium.utils.env_checker and
PettingZoo's tests pass for every env variant, normalised observations included.

The variants: ``parallel_env`` with ``observation="dict"`` or ``"box"``, raw or ``normalize=True``, alone or
wrapped by ``black_death`` (SuperSuit's and SB3's fixed set of agents), in every render mode it declares
(``"rgb_array"``, and ``"human"`` where a window can open); ``single_env`` (a ``gymnasium.Env``) and ``vector_env``
(a ``gymnasium.vector.VectorEnv``) with the same four observation variants.

* PettingZoo: ``parallel_api_test`` and ``parallel_seed_test`` on every parallel variant; ``render_test`` (an AEC
  test, run on ``parallel_to_aec`` of the env) on every observation variant, whole: the env declares ``"human"``
  (a Tk window) only where one can open, so a headless machine checks ``"rgb_array"``.
* Gymnasium: ``check_env`` whole on ``single_env``. On the vector env ``check_env`` does not apply (it takes a
  single-agent ``gymnasium.Env`` and raises ``TypeError`` for anything else). What applies to
  a ``VectorEnv`` runs as Gymnasium ships it: the space checks (``check_observation_space``,
  ``check_action_space``, ``check_space_limit``) on the single and the batched spaces, ``check_seed_deprecation``,
  ``check_reset_return_info_deprecation``, ``check_reset_return_type``, ``check_reset_seed_determinism``,
  ``check_reset_options`` and ``env_reset_passive_checker``. Three checks of ``check_env`` assume one env's step
  (a Python ``bool`` for ``terminated``/``truncated``, a scalar reward): ``env_step_passive_checker``,
  ``check_step_determinism`` (``trunc is False``) and ``check_returned_data_not_reused`` (``if terminated or
  truncated``). Their substance runs here on the batched arrays, with Gymnasium's own helpers where it has them:
  ``check_obs`` of every step's observation, ``data_equivalence`` of two seeded trajectories, and that no two
  calls' returns share an object (``_shares_data`` below). The vector env has no render mode (lanes are not drawn),
  so no render check applies.
* Returned data not reused: Gymnasium 1.4 added that check (``check_returned_data_not_reused`` in ``check_env``,
  on its helper ``data_shares_objects``); RLlib pins an older Gymnasium, so the check is this file's own
  ``_shares_data``, run on the vector env's and on ``single_env``'s returns whatever Gymnasium is installed.
* The Stable-Baselines3 view (``vector_env(...).sb3()``, an SB3 ``VecEnv``) and the RLlib env need their
  libraries and torch: they are checked by tests/training/test_recipes.py where those are installed.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import warnings

import numpy as np
import pytest
from gymnasium.utils import env_checker
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.utils.passive_env_checker import (check_action_space, check_obs, check_observation_space,
                                                 env_reset_passive_checker)
from gymnasium.vector.utils import batch_space
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import uavsim
from uavsim.env import black_death, parallel_env, single_env, vector_env

DISPLAY = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and \
    importlib.util.find_spec("tkinter") is not None

OBSERVATIONS = [("dict", False), ("dict", True), ("box", False), ("box", True)]
PARALLEL = [(o, n, bd) for (o, n), bd in itertools.product(OBSERVATIONS, (False, True))]
SHORT = dict(steps=30, episodes=2)


def _name(o, n, bd=False) -> str:
    return f"{o}{'-normalize' if n else ''}{'-black_death' if bd else ''}"


def _parallel(observation, normalize, wrapped, **kw):
    env = parallel_env(observation=observation, normalize=normalize, **SHORT, **kw)
    return black_death(env) if wrapped else env


@pytest.mark.parametrize("observation,normalize,wrapped", PARALLEL, ids=[_name(*v) for v in PARALLEL])
def test_pettingzoo_api_and_seed_tests_pass_for_every_parallel_variant(observation, normalize, wrapped):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        parallel_api_test(_parallel(observation, normalize, wrapped), num_cycles=100)
        parallel_seed_test(lambda: _parallel(observation, normalize, wrapped))
    assert not [str(w.message) for w in seen]


@pytest.mark.parametrize("observation,normalize", OBSERVATIONS, ids=[_name(*v) for v in OBSERVATIONS])
def test_pettingzoo_render_test_passes_for_every_observation_variant(observation, normalize):
    """render_test tries every declared mode: "human" is declared only where a window can open."""
    def make(render_mode=None):
        return parallel_to_aec(parallel_env(observation=observation, normalize=normalize, steps=10, episodes=1,
                                            render_mode=render_mode))

    render_test(make)
    assert parallel_env().metadata["render_modes"] == (["rgb_array", "human"] if DISPLAY else ["rgb_array"])


def test_human_is_declared_only_where_a_window_can_open(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if os.name == "nt":
        pytest.skip("Windows opens a Tk window without DISPLAY")
    for make in (parallel_env, single_env):
        assert make().metadata["render_modes"] == ["rgb_array"]
    # Asked for anyway, "human" stops at the first frame with one line, not deep inside Tk.
    env = parallel_env(steps=5, episodes=1, render_mode="human")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"render_mode='human' needs a display \(DISPLAY is not set\)"):
        env.render()
    monkeypatch.setenv("DISPLAY", ":0")
    tk = importlib.util.find_spec("tkinter") is not None
    for make in (parallel_env, single_env):
        assert make().metadata["render_modes"] == (["rgb_array", "human"] if tk else ["rgb_array"])


def test_black_death_renders_the_wrapped_env():
    env = black_death(parallel_env(steps=10, episodes=1, render_mode="rgb_array"))
    env.reset(seed=1)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8


def _vector(observation, normalize, agents=False, R=3):
    """The vector env (sub-env: a run), or with ``agents`` its view of one sub-env per UAV of each run (what
    ``gymnasium.make_vec`` returns)."""
    venv = vector_env(R, observation=observation, normalize=normalize, **SHORT)
    return venv.agents() if agents else venv


VECTORS = [(o, n, a) for (o, n), a in itertools.product(OBSERVATIONS, (False, True))]
VECTOR_IDS = [_name(o, n) + ("-agents" if a else "") for o, n, a in VECTORS]


@pytest.mark.parametrize("observation,normalize,agents", VECTORS, ids=VECTOR_IDS)
def test_gymnasium_checks_that_apply_to_a_vector_env_pass_for_every_variant(observation, normalize, agents):
    venv = _vector(observation, normalize, agents)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for space in (venv.single_observation_space, venv.observation_space):
            check_observation_space(space)
            env_checker.check_space_limit(space, "observation")
        for space in (venv.single_action_space, venv.action_space):
            check_action_space(space)
            env_checker.check_space_limit(space, "action")
        env_checker.check_seed_deprecation(venv)
        env_checker.check_reset_return_info_deprecation(venv)
        env_checker.check_reset_return_type(venv)
        env_checker.check_reset_seed_determinism(venv)
        env_checker.check_reset_options(venv)
        obs, info = env_reset_passive_checker(venv, seed=7)
    messages = [str(w.message) for w in seen]
    if normalize:  # finite bounds: nothing to warn about
        assert not messages, messages
    else:  # the rate's bound is inf (documented); Gymnasium says so, and nothing else
        assert messages and all("infinity" in m for m in messages), messages
    assert venv.observation_space == batch_space(venv.single_observation_space, venv.num_envs)
    assert venv.action_space == batch_space(venv.single_action_space, venv.num_envs)
    with pytest.raises(TypeError, match="must inherit from the gymnasium.Env class"):
        env_checker.check_env(venv)  # check_env is for a single-agent Env


def _shares_data(a, b) -> bool:
    """Whether two calls' returns share a mutable object (a dict, a list, an array's memory): a caller that keeps
    the first would see it change under the second."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a is b or any(_shares_data(a[k], b[k]) for k in a.keys() & b.keys())
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return (isinstance(a, list) and a is b) or any(_shares_data(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return bool(np.shares_memory(a, b))  # a view of a reused buffer counts too
    return False


def test_the_helper_sees_a_shared_buffer_a_view_and_a_shared_dict():
    buffer = np.zeros(3)
    assert _shares_data(buffer, buffer[1:]) and _shares_data({"o": buffer}, {"o": buffer})
    info = {}
    assert _shares_data((1, info), (2, info))
    assert not _shares_data({"o": buffer}, {"o": buffer.copy()}) and not _shares_data((1, {}), (1, {}))


def _trajectory(venv, seed: int, slots: int) -> list:
    venv.action_space.seed(seed)
    out = [venv.reset(seed=seed)]
    for _ in range(slots):
        out.append(venv.step(venv.action_space.sample()))
    return out


@pytest.mark.parametrize("observation,normalize,agents", VECTORS, ids=VECTOR_IDS)
def test_the_vector_envs_steps_pass_gymnasiums_step_checks_on_batched_data(observation, normalize, agents):
    """env_step_passive_checker, check_step_determinism and check_returned_data_not_reused, on arrays."""
    venv = _vector(observation, normalize, agents)
    slots = 2 * SHORT["steps"] + 3  # two episodes and an autoreset into the next runs
    first = _trajectory(venv, 123, slots)
    shape = (venv.num_envs,) if agents else (venv.num_envs, venv.uavs)
    for obs, rewards, terminations, truncations, info in first[1:]:
        check_obs(obs, venv.observation_space, "step")
        assert rewards.shape == shape and np.issubdtype(rewards.dtype, np.floating) and np.isfinite(rewards).all()
        for flags in (terminations, truncations):
            assert flags.shape == shape and flags.dtype == np.bool_
        assert isinstance(info, dict)
    check_obs(first[0][0], venv.observation_space, "reset")
    assert any(step[3].any() for step in first[1:])  # the episodes' ends were reached
    second = _trajectory(_vector(observation, normalize, agents), 123, slots)
    assert all(data_equivalence(a, b, exact=True) for a, b in zip(first, second))
    third = _trajectory(_vector(observation, normalize, agents), 456, 3)
    assert not data_equivalence(first[1][0], third[1][0])  # another seed, another world
    returned = [(step[0], step[-1]) for step in first]
    for (obs_1, info_1), (obs_2, info_2) in itertools.combinations(returned[:6], 2):
        assert not _shares_data(obs_1, obs_2) and not _shares_data(info_1, info_2)


# ----------------------------------------------------------------------------- the single-agent view
import gymnasium  # noqa: E402
from gymnasium.utils.passive_env_checker import env_render_passive_checker  # noqa: E402

from uavsim.env import ENV_ID  # noqa: E402

NOT_REGISTERED = "Not able to test alternative render modes due to the environment not having a spec"


@pytest.mark.parametrize("observation,normalize", OBSERVATIONS, ids=[_name(*v) for v in OBSERVATIONS])
def test_gymnasium_check_env_passes_for_every_single_agent_variant(observation, normalize):
    """check_env whole, render check included, through gymnasium.make (so that it has a spec and makes the env
    again in every declared render mode) and on the env itself (no spec: Gymnasium says it cannot try the other
    modes, and nothing else)."""
    for env in (gymnasium.make(ENV_ID, observation=observation, normalize=normalize, **SHORT).unwrapped,
                single_env(observation=observation, normalize=normalize, **SHORT)):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            env_checker.check_env(env)
        messages = [str(w.message) for w in seen if env.spec is not None or NOT_REGISTERED not in str(w.message)]
        if normalize:
            assert not messages, messages
        else:
            assert messages and all("infinity" in m for m in messages), messages
        if env.spec is None:
            assert any(NOT_REGISTERED in str(w.message) for w in seen)


@pytest.mark.parametrize("observation,normalize", OBSERVATIONS, ids=[_name(*v) for v in OBSERVATIONS])
def test_the_single_agent_view_returns_new_data_on_every_call(observation, normalize):
    """check_returned_data_not_reused's substance: reset, steps through the episode's end, the next reset."""
    env = single_env(observation=observation, normalize=normalize, steps=3, episodes=2)
    env.action_space.seed(123)
    returned = [env.reset(seed=123)]
    while True:
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        returned.append((obs, info))
        if terminated or truncated:
            break
    returned.append(env.reset())
    assert len(returned) == 5
    for (obs_1, info_1), (obs_2, info_2) in itertools.combinations(returned, 2):
        assert not _shares_data(obs_1, obs_2) and not _shares_data(info_1, info_2)


def test_the_single_agent_view_renders_an_rgb_frame():
    env = single_env(render_mode="rgb_array", steps=10, episodes=1)
    env.reset(seed=2)
    frame = env_render_passive_checker(env)
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8


def test_the_other_uavs_follow_the_modes_strategy_and_the_episode_ends_by_truncation():
    """UAV 0 stays put (action 4) for a whole episode; the others are moved by mode 0's Q-learning."""
    env = single_env(agent=0, steps=30, episodes=2)
    obs, _ = env.reset(seed=5)
    cells = [env.par.obs[0, :, 0].copy()]
    steps, rewards = 0, []
    while True:
        obs, reward, terminated, truncated, info = env.step(4)
        cells.append(env.par.obs[0, :, 0].copy())
        rewards.append(reward)
        steps += 1
        if terminated or truncated:
            break
    cells = np.array(cells)
    assert (steps, terminated, truncated) == (30, False, True)
    assert (cells[1:, 0] == cells[1, 0]).all()  # after its flight to its region, UAV 0 never moves
    assert (cells[1:, 1:] != cells[1, 1:]).any()  # the others do
    assert all(isinstance(r, float) for r in rewards)
    with pytest.raises(uavsim.UsageError, match="episode is over"):
        env.step(4)
    obs, _ = env.reset()  # the next episode of the run
    assert obs in env.observation_space


def test_an_agent_out_of_range_is_refused():
    with pytest.raises(uavsim.UsageError, match="agent"):
        single_env(agent=5)  # the default scenario has UAVs 0..4


def test_stable_baselines3_trains_on_the_single_agent_view_without_supersuit():
    pytest.importorskip("torch", reason="needs torch (pip install \"uavsim-spectrum[sb3]\")")
    sb3 = pytest.importorskip("stable_baselines3", reason="needs Stable-Baselines3 (pip install "
                                                         '"uavsim-spectrum[sb3]")')
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = single_env(observation="box", normalize=True, steps=30, episodes=2)
    sb3_check_env(env)
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0)
    model.learn(128)
