"""team-q-learning: one learner over the joint cell and joint move of all UAVs, checked by brute force."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples, run_cli
from uavsim.engine.slotkernels import MobilitySpec
from uavsim.physics.topology import STAY, action_tables
from uavsim_plugins.teamq import TeamQLearning, table_size


def spec_for(shape, lanes, uavs):
    available, nxt = action_tables(shape)
    return MobilitySpec(lanes, uavs, shape, available, nxt)


def joint_moves(available, local):
    """Every available joint move in joint cell ``local`` as ``(code, per-UAV actions)``, by brute force,
    in odometer order (UAV 0's action varies fastest)."""
    per_uav = [[a for a in range(5) if available[s, a]] for s in local]
    out = []
    for combo in itertools.product(*reversed(per_uav)):
        acts = tuple(reversed(combo))
        out.append((sum(a * 5**n for n, a in enumerate(acts)), acts))
    return out


def expected_choice(q_row, moves, x, epsilon):
    """eq:epsgreedy with one uniform, as q-learning does it: ``x < eps`` explores among all moves with
    ``x / eps``, otherwise ``(x - eps) / (1 - eps)`` picks among the greedy ones."""
    if x < epsilon:
        cands, y = moves, x / epsilon
    else:
        best = max(q_row[c] for c, _ in moves)
        cands, y = [m for m in moves if q_row[m[0]] == best], (x - epsilon) / (1.0 - epsilon)
    return cands[min(int(y * len(cands)), len(cands) - 1)][1]


def test_table_size_hand_values():
    # 2 UAVs in 2x2 regions: 4^2 = 16 joint cells, 5^2 = 25 joint moves, 8 bytes each
    assert table_size(4, 2) == (16, 25, 3200)
    # 5 UAVs in 3x3 regions: 9^5 = 59,049 x 5^5 = 3,125 -> 1,476,225,000 bytes (1,407.8 MiB)
    assert table_size(9, 5) == (59049, 3125, 1476225000)


@settings(max_examples=examples(80), deadline=None)
@given(r1=st.integers(1, 3), r2=st.integers(1, 3), lanes=st.integers(1, 2), uavs=st.integers(1, 3),
       seed=st.integers(0, 2**32 - 1), eps=st.sampled_from([0.0, 0.1, 0.5, 1.0]), ties=st.booleans())
def test_team_act_is_epsilon_greedy_over_the_joint_moves(r1, r2, lanes, uavs, seed, eps, ties):
    spec = spec_for((r1, r2), lanes, uavs)
    agent = TeamQLearning(spec, 0.1, 0.3, eps, 1024)
    g = np.random.default_rng(seed)
    agent.q[...] = g.integers(-1, 2, agent.q.shape) if ties else g.normal(size=agent.q.shape)
    steps = 6
    agent.u = g.random((lanes, steps, 1))
    cells = r1 * r2
    for t in range(steps):
        state = g.integers(0, cells, (lanes, uavs))
        got = np.array(agent.act(t, state, np.ones_like(state, bool)), copy=True)
        for i in range(lanes):
            s = sum(int(c) * cells**n for n, c in enumerate(state[i]))
            moves = joint_moves(spec.available, state[i])
            assert tuple(got[i]) == expected_choice(agent.q[i, s], moves, agent.u[i, t, 0], eps)
            assert spec.available[state[i], got[i]].all()


def test_team_update_hand_computation():
    # 2 UAVs in 1x2 regions (cells 0, 1): Up (0) from cell 0 reaches cell 1, Down (1) from 1 reaches 0.
    spec = spec_for((1, 2), 1, 2)
    agent = TeamQLearning(spec, 0.5, 0.9, 0.0, 1024)
    s, s2 = 0 + 0 * 2, 1 + 0 * 2  # UAV 0: 0 -> 1, UAV 1 stays at 0
    a = 0 + STAY * 5  # UAV 0 Up, UAV 1 Stay
    agent.q[0, s2, :] = -5.0
    agent.q[0, s2, 1 + 0 * 5] = 2.0  # UAV 0 Down, UAV 1 Up: available in (1, 0)
    agent.q[0, s2, 3 + 0 * 5] = 99.0  # UAV 0 Right leaves its 1x2 region: never counted
    agent.q[0, s, a] = 1.0
    reward = np.array([[1.0, 0.5]])
    agent.learn(0, np.array([[0, 0]]), np.array([[0, STAY]]), reward, np.array([[1, 0]]), np.ones((1, 2), bool))
    # Q <- (1 - 0.5) * 1 + 0.5 * ((1 + 0.5) + 0.9 * 2) = 0.5 + 1.65
    assert agent.q[0, s, a] == pytest.approx(2.15, abs=1e-15)
    # only UAV 1 learns: the reward is its own (0.5); nobody learns: no update
    agent.learn(0, np.array([[0, 0]]), np.array([[0, STAY]]), reward, np.array([[1, 0]]), np.array([[False, True]]))
    assert agent.q[0, s, a] == pytest.approx(0.5 * 2.15 + 0.5 * (0.5 + 1.8), abs=1e-15)
    before = agent.q.copy()
    agent.learn(0, np.array([[0, 0]]), np.array([[0, STAY]]), reward, np.array([[1, 0]]), np.zeros((1, 2), bool))
    np.testing.assert_array_equal(agent.q, before)


def test_team_greedy_finds_the_joint_optimum_of_a_tiny_problem():
    # 2 UAVs in 2x2 regions with a known reward: the team's greedy policy after learning must walk both
    # UAVs to their best cells (brute force over the 16 joint cells), from every joint start cell.
    shape = (2, 2)
    spec = spec_for(shape, 1, 2)
    # rates rise towards the best cell (the rate-change reward has no other optimum): UAV 0 best at 3, UAV 1 at 0
    rate = np.array([[0.0, 1.0, 2.0, 3.0], [3.0, 2.0, 2.0, 1.0]])
    agent = TeamQLearning(spec, 0.5, 0.5, 0.3, 1024)
    g = np.random.default_rng(0)
    state = np.zeros((1, 2), np.int64)
    for episode in range(200):
        steps = 40
        agent.u = g.random((1, steps, 1))
        state = g.integers(0, 4, (1, 2))
        action = np.array(agent.act(0, state, np.ones((1, 2), bool)), copy=True)
        for t in range(steps - 1):
            nxt = spec.next_state[state, action]
            reward = np.where(action == STAY, 0.0, np.where(rate[[0, 1], nxt[0]] > rate[[0, 1], state[0]], 1.0, -1.0))
            action = np.array(agent.kernel()(t, state, action, reward, nxt, np.ones((1, 2), bool), None), copy=True)
            state = nxt
    best = rate.argmax(axis=1)
    for start in itertools.product(range(4), repeat=2):
        s = np.array([start], np.int64)
        for _ in range(16):
            a = agent.greedy(s)
            if (a == STAY).all():
                break
            s = spec.next_state[s, a]
        np.testing.assert_array_equal(s[0], best, err_msg=f"from {start}")


@pytest.mark.slow
def test_team_q_learning_runs_through_the_cli_and_is_reproducible(tmp_path):
    args = ("run", "--grid", "6", "--regions", "4", "--uavs", "2", "--runs", "2", "--episodes", "3", "--steps", "50",
            "--set", "strategies.mobility=team-q-learning", "--quiet")
    a, b = run_cli(*args, "--out", tmp_path / "a"), run_cli(*args, "--batch", "1", "--out", tmp_path / "b")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert (tmp_path / "a" / "episodes.csv").read_bytes() == (tmp_path / "b" / "episodes.csv").read_bytes()
    man = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert man["modes"][0]["strategies"]["mobility"] == {"name": "team-q-learning", "plugin": "uavsim_plugins.teamq"}


@pytest.mark.slow
def test_an_oversized_team_table_is_refused_before_anything_runs(tmp_path):
    # 3 UAVs in 3x3 regions: 9^3 x 5^3 x 8 bytes = 0.7 MiB; a cap of 0.5 MiB refuses it, 1 MiB allows it
    base = ("--grid", "9", "--regions", "9", "--uavs", "3", "--set", "strategies.mobility=team-q-learning")
    for cmd in ("validate", "run"):
        r = run_cli(cmd, *base, "--set", "plugin.team-q-learning.max_table_mb=0.5", *(
            ("--out", tmp_path / "out") if cmd == "run" else ()))
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and r.stderr.startswith("uavsim: error: ")
        assert "plugin.team-q-learning.max_table_mb: team-q-learning needs a Q-table of 729 joint states x 125 " \
               "joint moves = 0.7 MiB per run" in r.stderr
        assert not (tmp_path / "out").exists()
    assert run_cli("validate", *base, "--set", "plugin.team-q-learning.max_table_mb=1").returncode == 0


def test_team_q_learning_parameters_are_checked():
    import uavsim

    # the default cap (1024 MiB) refuses the paper's 5 UAVs in 3x3 regions (1,407.8 MiB)
    with pytest.raises(uavsim.ScenarioError, match=r"1,407\.8 MiB per run, more than max_table_mb = 1024"):
        uavsim.open_session({"world": {"grid": 9, "regions": 9}}, {"strategies": {"mobility": "team-q-learning"}})
    # a UAV that joins later is a column of the joint state too: 3 + 1 UAVs in 2x2 regions = 4^4 x 5^4 x 8 B
    join = {"world": {"grid": 4, "regions": 4}, "uav": {"count": 3}, "strategies": {"mobility": "team-q-learning"},
            "plugin": {"team-q-learning": {"max_table_mb": 1.2}}, "events": [{"kind": "uav_join", "time": 5}]}
    with pytest.raises(uavsim.ScenarioError, match="256 joint states x 625 joint moves = 1.2 MiB"):
        uavsim.open_session(join)
    for bad, reason in ((0, "must be > 0, got 0"), (-1, "must be > 0, got -1"), ("big", "must be a number, got str"),
                        (True, "must be a number, got bool"), (float("nan"), "must be finite, got nan")):
        with pytest.raises(uavsim.ScenarioError, match=reason) as exc:
            uavsim.open_session({"plugin": {"team-q-learning": {"max_table_mb": bad}}})
        assert exc.value.key == "plugin.team-q-learning.max_table_mb"
    with pytest.raises(uavsim.ScenarioError, match="unknown key") as exc:
        uavsim.open_session({"plugin": {"team-q-learning": {"max_tabel_mb": 1}}})
    assert exc.value.key == "plugin.team-q-learning.max_tabel_mb"
