"""The Python API is as strict as the command line: every refusal, with its type and message.

Nothing is rounded, truncated or read as something else: ``env.step`` with 2.5 is refused, not taken as 2.
Every refusal is a :class:`uavsim.UsageError` (both a ``ValueError`` and a ``TypeError``), :class:`uavsim.InvalidAction`
for ``step``'s actions, or :class:`uavsim.ScenarioError` for an override the scenario schema refuses.
"""

from __future__ import annotations

import numpy as np
import pytest

import uavsim
from uavsim import InvalidAction, ScenarioError, UsageError
from uavsim.env import parallel_env, single_env, vector_env

TINY = {"runs": 1, "episodes": 1, "steps": 3}
ACTION = "is not an integer of Discrete(5) (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY)"


@pytest.fixture(scope="module")
def env():
    e = parallel_env(steps=50)
    e.reset(seed=1)
    return e


def everyone(env, action) -> dict:
    return {a: action for a in env.agents}


STEP = {
    "float": (lambda e: everyone(e, 2.5), InvalidAction, f"step: uav_0: action 2.5 (float) {ACTION}"),
    "numpy-float": (lambda e: everyone(e, np.float64(1.7)), InvalidAction,
                    f"step: uav_0: action np.float64(1.7) (float64) {ACTION}"),
    "integral-float": (lambda e: everyone(e, 2.0), InvalidAction, f"step: uav_0: action 2.0 (float) {ACTION}"),
    "bool": (lambda e: everyone(e, True), InvalidAction, f"step: uav_0: action True (bool) {ACTION}"),
    "numpy-bool": (lambda e: everyone(e, np.bool_(True)), InvalidAction,
                   f"step: uav_0: action np.True_ (bool) {ACTION}"),
    "string": (lambda e: everyone(e, "1"), InvalidAction, f"step: uav_0: action '1' (str) {ACTION}"),
    "none-action": (lambda e: everyone(e, None), InvalidAction, f"step: uav_0: action None (NoneType) {ACTION}"),
    "array-of-one": (lambda e: everyone(e, np.array([1])), InvalidAction,
                     f"step: uav_0: action array([1]) (ndarray) {ACTION}"),
    "negative": (lambda e: everyone(e, -1), InvalidAction,
                 "step: uav_0: action -1 is outside Discrete(5) (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY)"),
    "five": (lambda e: {**everyone(e, 4), "uav_3": 5}, InvalidAction,
             "step: uav_3: action 5 is outside Discrete(5) (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY)"),
    "None": (lambda e: None, InvalidAction, "step: actions must be a dict {agent: action}, got NoneType"),
    "list": (lambda e: [4, 4, 4, 4, 4], InvalidAction, "step: actions must be a dict {agent: action}, got list"),
    "unknown-agent": (lambda e: {**everyone(e, 4), "uav_99": 1}, InvalidAction,
                      "step: unknown agent 'uav_99' (the agents are uav_0 .. uav_4)"),
    "agent-not-a-name": (lambda e: {0: 1}, InvalidAction, "step: unknown agent 0 (the agents are uav_0 .. uav_4)"),
}


@pytest.mark.parametrize("case", list(STEP))
def test_step_refuses_what_is_not_an_action_and_the_episode_goes_on(env, case):
    actions, kind, message = STEP[case]
    before = env.run.t
    with pytest.raises(kind) as info:
        env.step(actions(env))
    assert str(info.value) == message and isinstance(info.value, (ValueError, TypeError))
    assert env.run.t == before  # nothing happened: the slot was not played
    env.step(everyone(env, 4))  # the env is still usable


def test_numpy_integers_are_actions(env):
    obs, rewards, *_ = env.step({a: x for a, x in zip(env.agents, (np.int64(0), np.int8(1), np.array(2), 3, 4))})
    assert set(rewards) == set(env.agents)


CALLS = {
    "reset-seed-float": (lambda e: e.reset(seed=1.9), UsageError, "reset: seed must be an integer, got float 1.9"),
    "reset-seed-bool": (lambda e: e.reset(seed=True), UsageError, "reset: seed must be an integer, got bool True"),
    "reset-seed-string": (lambda e: e.reset(seed="3"), UsageError, "reset: seed must be an integer, got str '3'"),
    "reset-seed-negative": (lambda e: e.reset(seed=-1), UsageError,
                            "reset: seed must be 0..18446744073709551615, got -1"),
    "reset-seed-huge": (lambda e: e.reset(seed=2**64), UsageError,
                        "reset: seed must be 0..18446744073709551615, got 18446744073709551616"),
    "reset-options": (lambda e: e.reset(options=5), UsageError, "reset: options must be a dict or None, got int"),
    "single-reset-seed-float": (lambda e: single_env(steps=5).reset(seed=1.9), UsageError,
                                "reset: seed must be an integer, got float 1.9"),
    "single-reset-seed-negative": (lambda e: single_env(steps=5).reset(seed=-1), UsageError,
                                   "reset: seed must be 0..18446744073709551615, got -1"),
    "vector-reset-seed-float": (lambda e: vector_env(num_envs=2, steps=5).reset(seed=1.9), UsageError,
                                "reset: seed must be an integer, got float 1.9"),
    "env-sets-5": (lambda e: parallel_env(sets=5), UsageError,
                   "sets must be a dict of dotted keys to values, like {'learning.alpha': 0.2}, got int 5"),
    "env-sets-list": (lambda e: parallel_env(sets=[("steps", 3)]), UsageError,
                      "sets must be a dict of dotted keys to values, like {'learning.alpha': 0.2}, got list "
                      "[('steps', 3)]"),
    "env-plugins-string": (lambda e: parallel_env(plugins="my_plugin"), UsageError,
                           "plugins must be a list of module names, got str 'my_plugin'"),
    "env-steps-float": (lambda e: parallel_env(steps=2.5), ScenarioError,
                        "<command line>: steps: must be an integer, got float 2.5"),
    "env-mode-string": (lambda e: parallel_env(mode="x"), ScenarioError,
                        "<command line>: mode: must be an integer, got str 'x'"),
    "simulate-sets-5": (lambda e: uavsim.simulate(None, sets=5, **TINY), UsageError,
                        "sets must be a dict of dotted keys to values, like {'learning.alpha': 0.2}, got int 5"),
    "simulate-jobs-0": (lambda e: uavsim.simulate(None, jobs=0, **TINY), UsageError, "jobs must be >= 1, got 0"),
    "simulate-jobs-float": (lambda e: uavsim.simulate(None, jobs=2.5, **TINY), UsageError,
                            "jobs must be an integer, got float 2.5"),
    "simulate-batch-0": (lambda e: uavsim.simulate(None, batch_size=0, **TINY), UsageError,
                         "batch_size must be >= 1, got 0"),
    "compare-modes-5": (lambda e: uavsim.compare(None, modes=5, **TINY), UsageError,
                        "modes must be a list of integer modes, got int 5"),
    "compare-modes-string": (lambda e: uavsim.compare(None, modes="04", **TINY), UsageError,
                             "modes must be a list of integer modes, got str '04'"),
    "compare-modes-floats": (lambda e: uavsim.compare(None, modes=[0, 4.5], **TINY), UsageError,
                             "modes must be a list of integer modes, got list [0, 4.5]"),
    "compare-modes-empty": (lambda e: uavsim.compare(None, modes=[], **TINY), UsageError,
                            "modes must name at least one mode, got []"),
    "compare-modes-twice": (lambda e: uavsim.compare(None, modes=[0, 4, 0], **TINY), UsageError,
                            "modes must be distinct, got mode 0 twice in [0, 4, 0]"),
}


def test_run_into_with_no_mode_is_refused_before_the_folder_is_made(tmp_path):
    with pytest.raises(UsageError) as info:
        uavsim.run_into(tmp_path / "out", None, modes=[], options=uavsim.RunOptions(**TINY))
    assert type(info.value) is UsageError and str(info.value) == "modes must name at least one mode, got []"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", list(CALLS))
def test_every_api_refusal_has_its_type_and_message(env, case):
    call, kind, message = CALLS[case]
    with pytest.raises(kind) as info:
        call(env)
    assert type(info.value) is kind and str(info.value) == message


def test_usage_errors_are_value_and_type_errors():
    assert issubclass(UsageError, ValueError) and issubclass(UsageError, TypeError)
    assert issubclass(InvalidAction, UsageError)


def test_an_integer_seed_of_numpy_is_a_seed(env):
    a, _ = env.reset(seed=np.uint64(7))
    b, _ = env.reset(seed=7)
    assert all((a[k]["observation"] == b[k]["observation"]).all() for k in a)
