"""Exploration schedule (docs/model.md#learning): epsilon_e = max(epsilon_min, epsilon * epsilon_decay^e)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import uavsim
from conftest import run_cli
from uavsim.engine import fusion
from uavsim_plugins.qlearning import epsilon_schedule

SMALL = {"runs": 2, "episodes": 4, "steps": 120}


def rows(res, episode):
    """The rows of one episode (every run and UAV), without the mode label."""
    return [r[1:] for r in res.sorted_rows() if r[2] == episode]


def test_schedule_hand_values():
    assert epsilon_schedule(0.1, 0.9, 0.01, 0) == 0.1
    assert epsilon_schedule(0.1, 0.9, 0.01, 1) == pytest.approx(0.09, rel=1e-15)
    assert epsilon_schedule(0.1, 0.9, 0.01, 10) == pytest.approx(0.1 * 0.3486784401, rel=1e-12)
    assert epsilon_schedule(0.1, 0.9, 0.01, 22) == 0.01  # 0.1 * 0.9^22 = 0.00985 is below the floor
    assert epsilon_schedule(0.1, 0.9, 0.01, 21) == pytest.approx(0.010941898913151, rel=1e-12)
    assert epsilon_schedule(0.1, 0.9, 0.0, 400) == pytest.approx(0.1 * 0.9 ** 400)
    # decay off: exactly epsilon in every episode (the bytes of a constant-epsilon run)
    for eps in (0.0, 0.1, 0.37, 1.0):
        assert all(epsilon_schedule(eps, 1.0, 0.0, e) == eps for e in range(200))


@numba.njit
def bound_epsilon(bundle):
    return bundle.epsilon


def test_the_agent_uses_the_episode_epsilon():
    from uavsim.engine.slotkernels import MobilitySpec
    from uavsim.physics.rng import LaneStreams
    from uavsim.physics.topology import action_tables
    from uavsim_plugins.qlearning import make

    available, nxt = action_tables((3, 3))
    agent = make({"alpha": 0.1, "gamma": 0.3, "epsilon": 0.2, "epsilon_decay": 0.5, "epsilon_min": 0.03})(
        MobilitySpec(2, 3, (3, 3), available, nxt))
    streams = LaneStreams(1, [0, 1], 2)
    for e, want in enumerate((0.2, 0.1, 0.05, 0.03, 0.03)):
        agent.begin_episode(e, streams, 10)
        assert agent.epsilon == want
        (bundle,) = agent.kernel().args  # the fast path gets it, in the kernel's one bundle
        assert bound_epsilon(bundle) == want


def test_episode_zero_unchanged_later_episodes_explore_less():
    const = uavsim.simulate(None, **SMALL)
    decay = uavsim.simulate(None, sets={"learning.epsilon_decay": 0.5}, **SMALL)
    assert rows(decay, 0) == rows(const, 0)  # epsilon_0 = epsilon
    assert rows(decay, 1) != rows(const, 1)
    # A floor equal to epsilon keeps epsilon constant, whatever the decay: the same bytes as no decay.
    floor = uavsim.simulate(None, sets={"learning.epsilon_decay": 0.5, "learning.epsilon_min": 0.1}, **SMALL)
    assert floor.csv_text() == const.csv_text()


def test_fused_and_unfused_paths_agree_with_decay():
    sets = {"learning.epsilon_decay": 0.7, "learning.epsilon_min": 0.02, "learning.epsilon": 0.3}
    fused = uavsim.simulate(None, sets=sets, **SMALL).csv_text()
    fusion.ENABLED = False
    try:
        unfused = uavsim.simulate(None, sets=sets, **SMALL).csv_text()
    finally:
        fusion.ENABLED = True
    assert fused == unfused


def test_decay_lowers_the_moves():
    # Default 27x27 world, 40 episodes: with epsilon 0.1 -> 0.01 the UAVs that have settled stop exploring.
    sched = {"runs": 2, "episodes": 40, "steps": 600}
    const = uavsim.simulate(None, **sched).column("moves")
    decay = uavsim.simulate(None, sets={"learning.epsilon_decay": 0.9, "learning.epsilon_min": 0.01},
                            **sched).column("moves")
    np.testing.assert_array_equal(decay[:, 0], const[:, 0])
    assert decay[:, -5:].mean() < 0.5 * const[:, -5:].mean()


@pytest.mark.slow
def test_validate_accepts_and_refuses():
    r = run_cli("validate", "--set", "learning.epsilon_decay=0.9", "--set", "learning.epsilon_min=0.01")
    assert r.returncode == 0 and r.stdout.startswith("ok: "), r.stderr
    for arg, msg in (("learning.epsilon_decay=1.5", "learning.epsilon_decay: must be in (0, 1], got 1.5"),
                     ("learning.epsilon_decay=0", "learning.epsilon_decay: must be in (0, 1], got 0"),
                     ("learning.epsilon_min=0.5", "learning.epsilon_min: must not exceed learning.epsilon (0.1), "
                                                  "got 0.5")):
        r = run_cli("validate", "--set", arg)
        assert r.returncode == 2 and r.stdout == ""
        assert r.stderr == f"uavsim: error: <command line>: {msg}\n"
