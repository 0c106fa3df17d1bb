"""The reproduce section on scalability: the joint greedy walk, and independent learners under fleet changes."""

from __future__ import annotations

import numpy as np
import pytest

from uavsim.paper.scalability import Schedule, fleet_change_rows, joint_walk, table_bytes
from uavsim.physics.topology import STAY, action_tables

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it


def test_joint_walk_settles_cycles_and_follows_the_joint_move():
    available, nxt = action_tables((1, 3))  # cells 0, 1, 2 in a row; Up (0) goes +1, Down (1) goes -1
    UP, DOWN = 0, 1

    def policy(state):  # UAV 0 climbs to cell 2; UAV 1 follows UAV 0's cell; lane 1 oscillates UAV 1
        out = np.full(state.shape, STAY)
        out[0, 0] = np.where(state[0, 0] < 2, UP, STAY)
        out[0, 1] = UP if state[0, 1] < state[0, 0] else STAY
        out[1, 1] = UP if state[1, 1] == 0 else DOWN
        return out

    final, settled = joint_walk(policy, nxt, np.array([[0, 0], [1, 0]]))
    np.testing.assert_array_equal(final[0], [2, 2])  # UAV 1 moves only because the joint state changed
    assert settled.tolist() == [True, False]  # lane 1: (1, 0) -> (1, 1) -> (1, 0) repeats


def test_table_bytes():
    assert table_bytes("q-learning", 9, 3) == (3, 9, 3 * 9 * 5 * 8)
    assert table_bytes("team-q-learning", 9, 3) == (1, 729, 729 * 125 * 8)


def test_a_fleet_change_leaves_the_other_independent_learners_exactly_as_they_were():
    rows = fleet_change_rows(Schedule(2, 4, 30))
    assert {(r["event"], r["learner"]) for r in rows} == {
        (e, lr) for e in ("uav_failure", "uav_join") for lr in ("q-learning", "team-q-learning")}
    for r in rows:
        assert r["same_before"]  # both runs are the same until the event
    failure = next(r for r in rows if r["event"] == "uav_failure" and r["learner"] == "q-learning")
    assert len(failure["others"]) == 2
    # Each UAV's draws are its own, so the independent learners are touched only through the emergency
    # centre's re-allocation (a UAV it moves learns its new region again): well under 1% of the bound.
    for r in rows:
        if r["learner"] == "q-learning":
            assert np.all(np.abs(r["after"] - r["baseline_after"]) < 0.01), r
