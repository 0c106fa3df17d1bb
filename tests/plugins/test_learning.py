"""Learning at each UAV (docs/model.md#learning): actions, Q update, reward, convergence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples
from uavsim.plugin.registry import choose
from uavsim.engine.slotkernels import MobilitySpec
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.physics.ratemap import Radio, lane_maps
from uavsim.physics.rng import MOBILITY, LaneStreams
from uavsim import load
from uavsim.physics.channel import distance
from uavsim.physics.topology import STAY, Regions, action_tables, cell_points, default_nodes, ec_priority, state_of
from uavsim_plugins.qlearning import QLearning, pick
from uavsim_plugins.randomwalk import RandomWalk
from uavsim_plugins.reward import rate_change

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def spec_for(shape, lanes=1, uavs=1):
    available, nxt = action_tables(shape)
    return MobilitySpec(lanes, uavs, shape, available, nxt)


# --------------------------------------------------------------------------- action tables

def expected_tables(r1, r2):
    """The per-cell rule of docs/model.md#learning by plain loops: Up y+1, Down y-1, Left x-1, Right x+1, Stay."""
    s_count = r1 * r2
    avail = np.zeros((s_count, 5), bool)
    nxt = np.zeros((s_count, 5), np.int64)
    for s in range(s_count):
        lx, ly = s // r2, s % r2
        for a, (dx, dy) in enumerate(((0, 1), (0, -1), (-1, 0), (1, 0), (0, 0))):
            x, y = lx + dx, ly + dy
            inside = 0 <= x < r1 and 0 <= y < r2
            avail[s, a] = inside
            nxt[s, a] = x * r2 + y if inside else s
    return avail, nxt


def test_action_tables_hand_values():
    # 2x3 region: s = lx*3 + ly. State 0 = (0,0): Up -> (0,1) = 1, Right -> (1,0) = 3, Down/Left leave.
    avail, nxt = action_tables((2, 3))
    np.testing.assert_array_equal(avail[0], [True, False, False, True, True])
    np.testing.assert_array_equal(nxt[0], [1, 0, 0, 3, 0])
    # state 4 = (1,1): Up 5, Down 3, Left (0,1) = 1, Right leaves
    np.testing.assert_array_equal(avail[4], [True, True, True, False, True])
    np.testing.assert_array_equal(nxt[4], [5, 3, 1, 4, 4])
    # 1x1 region: only Stay
    avail, nxt = action_tables((1, 1))
    np.testing.assert_array_equal(avail, [[False, False, False, False, True]])
    np.testing.assert_array_equal(nxt, [[0, 0, 0, 0, 0]])


@settings(max_examples=examples(60), deadline=None)
@given(r1=st.integers(1, 8), r2=st.integers(1, 8))
def test_action_tables_match_per_cell_rule(r1, r2):
    avail, nxt = action_tables((r1, r2))
    e_avail, e_nxt = expected_tables(r1, r2)
    np.testing.assert_array_equal(avail, e_avail)
    np.testing.assert_array_equal(nxt, e_nxt)
    assert avail[:, STAY].all()


# --------------------------------------------------------------------------- act

class DrawnStreams:
    """Stands in for LaneStreams: every uniform comes from hypothesis (edges 0 and just below 1 included)."""

    def __init__(self, data, lanes):
        self.data, self.lanes = data, lanes

    def uniform(self, *shape, out=None):
        # same layout as LaneStreams.uniform: (lanes, *shape)
        size = self.lanes * int(np.prod(shape))
        unif = st.floats(0.0, 1.0, exclude_max=True, allow_nan=False)
        values = self.data.draw(st.lists(unif, min_size=size, max_size=size))
        return np.array(values, dtype=float).reshape((self.lanes,) + shape)


def walk_and_check(agent, spec, start, steps, q=None):
    """Follow the agent's actions from ``start`` and check every one of them."""
    r1, r2 = spec.region_shape
    s_count = r1 * r2
    state = start.copy()
    alive = np.ones(state.shape, bool)
    for t in range(steps):
        action = np.array(agent.act(t, state, alive), copy=True)
        assert action.shape == state.shape
        assert np.all((0 <= action) & (action < 5))
        assert spec.available[state, action].all(), "chose an action that leaves the region"
        new = spec.next_state[state, action]
        assert np.all((0 <= new) & (new < s_count))
        old_xy = np.stack(np.divmod(state, r2), -1)
        new_xy = np.stack(np.divmod(new, r2), -1)
        assert np.all((0 <= new_xy[..., 0]) & (new_xy[..., 0] < r1) & (0 <= new_xy[..., 1]) & (new_xy[..., 1] < r2))
        step = np.abs(new_xy - old_xy).sum(-1)
        # a move changes one coordinate by exactly one cell; Stay changes nothing
        np.testing.assert_array_equal(step, np.where(action == STAY, 0, 1))
        if q is not None:
            # without exploration (epsilon 0) the action has maximal Q among the available ones
            for i in range(state.shape[0]):
                for n in range(state.shape[1]):
                    if agent.epsilon == 0.0:
                        row = q[i, n, state[i, n]]
                        best = max(row[a] for a in range(5) if spec.available[state[i, n], a])
                        assert row[action[i, n]] == best
        state = new
    return state


@settings(max_examples=examples(80), deadline=None)
@given(r1=st.integers(1, 8), r2=st.integers(1, 8), lanes=st.integers(1, 3), uavs=st.integers(1, 4),
       seed=st.integers(0, 2**32 - 1), eps=st.sampled_from([0.0, 0.1, 0.5, 1.0]), ties=st.booleans())
def test_qlearning_acts_inside_the_region(r1, r2, lanes, uavs, seed, eps, ties):
    spec = spec_for((r1, r2), lanes, uavs)
    g = np.random.default_rng(seed)
    agent = QLearning(spec, 0.1, 0.3, eps)
    # arbitrary Q-tables, large values on unavailable actions to tempt a wrong choice
    q = g.integers(-2, 2, agent.q.shape).astype(float) if ties else g.normal(size=agent.q.shape)
    q[:, :, ~spec.available] = 1e9
    agent.q[...] = q
    steps = 30
    agent.begin_episode(0, LaneStreams(seed % 1000, range(lanes), MOBILITY), steps)
    start = g.integers(0, r1 * r2, (lanes, uavs))
    walk_and_check(agent, spec, start, steps, q=q)


@settings(max_examples=examples(60), deadline=None)
@given(r1=st.integers(1, 8), r2=st.integers(1, 8), lanes=st.integers(1, 3), uavs=st.integers(1, 4),
       seed=st.integers(0, 2**32 - 1))
def test_randomwalk_acts_inside_the_region(r1, r2, lanes, uavs, seed):
    spec = spec_for((r1, r2), lanes, uavs)
    agent = RandomWalk(spec)
    steps = 40
    agent.begin_episode(0, LaneStreams(seed % 1000, range(lanes), MOBILITY), steps)
    start = np.random.default_rng(seed).integers(0, r1 * r2, (lanes, uavs))
    walk_and_check(agent, spec, start, steps)


@settings(max_examples=examples(60), deadline=None)
@given(r1=st.integers(1, 8), r2=st.integers(1, 8), data=st.data())
def test_qlearning_act_with_hypothesis_uniforms(r1, r2, data):
    # uniforms straight from hypothesis, including the edges 0 and just below 1
    spec = spec_for((r1, r2), 1, 2)
    agent = QLearning(spec, 0.1, 0.3, data.draw(st.sampled_from([0.0, 0.1, 1.0])))
    steps = 8
    agent.q[...] = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1))).integers(-1, 2, agent.q.shape)
    agent.begin_episode(0, DrawnStreams(data, 1), steps)
    start = np.array([[data.draw(st.integers(0, r1 * r2 - 1)), data.draw(st.integers(0, r1 * r2 - 1))]])
    walk_and_check(agent, spec, start, steps, q=agent.q.copy())


def test_pick_is_uniform_over_candidates():
    # candidates [F, T, F, T, T]: u in [0, 1/3) -> 1, [1/3, 2/3) -> 3, [2/3, 1) -> 4
    c = np.array([False, True, False, True, True])
    for u, expect in ((0.0, 1), (0.33, 1), (0.34, 3), (0.66, 3), (0.67, 4), (0.999999, 4)):
        assert int(pick(c, u)) == expect
    # a single candidate (Stay in a 1x1 region) whatever u is
    for u in (0.0, 0.5, 0.999999):
        assert int(pick(np.array([False, False, False, False, True]), u)) == STAY


def test_qlearning_breaks_ties_at_random():
    # Fresh Q-tables are all 0: at the centre of a 3x3 region the greedy choice is uniform over
    # all 5 actions (docs/model.md#learning: not the authors' always-"Up").
    spec = spec_for((3, 3), lanes=1, uavs=2000)
    agent = QLearning(spec, 0.1, 0.3, 0.0)
    agent.begin_episode(0, LaneStreams(1, [0], MOBILITY), 1)
    counts = np.bincount(agent.act(0, np.full((1, 2000), 4), np.ones((1, 2000), bool)).ravel(), minlength=5)
    # 400 expected each; 5 sigma is about 90
    assert np.all(np.abs(counts - 400) < 90), counts


# --------------------------------------------------------------------------- Q update

def test_q_update_hand_computation():
    # 2x2 region: s0 (0,0), s1 (0,1), s2 (1,0), s3 (1,1).
    spec = spec_for((2, 2), lanes=1, uavs=3)
    agent = QLearning(spec, alpha=0.1, gamma=0.3, epsilon=0.1)
    # At s1 only Down (-> s0), Right (-> s3) and Stay are available; Up and Left carry bait values.
    agent.q[0, 0, 1] = [100.0, 2.0, 50.0, 3.0, 1.0]
    agent.q[0, 0, 0, UP] = 0.5
    # At s3 only Down (-> s2), Left (-> s1) and Stay are available.
    agent.q[0, 1, 3] = [9.0, -2.0, -0.5, 9.0, -1.0]
    agent.q[0, 1, 2, UP] = -1.0
    agent.q[0, 2, 0, RIGHT] = 0.7
    before = agent.q.copy()
    state = np.array([[0, 2, 0]])
    action = np.array([[UP, UP, RIGHT]])
    nxt = np.array([[1, 3, 2]])
    reward = np.array([[1.0, -1.0, 1.0]])
    mask = np.array([[True, True, False]])
    agent.learn(0, state, action, reward, nxt, mask)
    # UAV 0: 0.9 * 0.5 + 0.1 * (1 + 0.3 * max(2, 3, 1)) = 0.45 + 0.1 * 1.9 = 0.64
    #        (with the unavailable Up counted it would be 0.45 + 0.1 * 31 = 3.55)
    assert agent.q[0, 0, 0, UP] == pytest.approx(0.64, rel=1e-12)
    # UAV 1: 0.9 * (-1) + 0.1 * (-1 + 0.3 * max(-2, -0.5, -1)) = -0.9 + 0.1 * (-1.15) = -1.015
    assert agent.q[0, 1, 2, UP] == pytest.approx(-1.015, rel=1e-12)
    # UAV 2 is masked out: unchanged
    assert agent.q[0, 2, 0, RIGHT] == 0.7
    # nothing else changed
    changed = agent.q != before
    assert changed.sum() == 2 and changed[0, 0, 0, UP] and changed[0, 1, 2, UP]


def test_q_update_sequence_from_zero():
    # 1x2 region: s0 (0,0), s1 (0,1); Up from s0 reaches s1, Down from s1 reaches s0.
    spec = spec_for((1, 2))
    agent = QLearning(spec, alpha=0.5, gamma=0.5, epsilon=0.0)

    def step(s, a, r, s2):
        agent.learn(0, np.array([[s]]), np.array([[a]]), np.array([[r]]), np.array([[s2]]), np.array([[True]]))

    step(0, UP, 1.0, 1)    # Q(0,Up) = 0.5*0 + 0.5*(1 + 0.5*0) = 0.5
    assert agent.q[0, 0, 0, UP] == pytest.approx(0.5)
    step(1, DOWN, -1.0, 0)  # Q(1,Down) = 0.5*(-1 + 0.5*max(Q(0,Up)=0.5, Q(0,Stay)=0)) = -0.375
    assert agent.q[0, 0, 1, DOWN] == pytest.approx(-0.375)
    step(0, UP, 1.0, 1)    # Q(0,Up) = 0.25 + 0.5*(1 + 0.5*max(-0.375, 0 (Stay))) = 0.75
    assert agent.q[0, 0, 0, UP] == pytest.approx(0.75)
    step(1, STAY, 0.0, 1)  # Q(1,Stay) = 0.5*(0 + 0.5*max(-0.375, 0)) = 0
    assert agent.q[0, 0, 1, STAY] == 0.0
    # greedy: s0 -> Up (0.75 > 0); s1 -> Stay (0 > -0.375)
    np.testing.assert_array_equal(agent.greedy(np.array([[0]])), [[UP]])
    np.testing.assert_array_equal(agent.greedy(np.array([[1]])), [[STAY]])


@settings(max_examples=examples(40), deadline=None)
@given(r1=st.integers(1, 6), r2=st.integers(1, 6), lanes=st.integers(1, 3), uavs=st.integers(1, 4),
       seed=st.integers(0, 2**32 - 1))
def test_learn_act_fast_path_equals_learn_then_act(r1, r2, lanes, uavs, seed):
    # The engine runs QLearning's declared kernel instead: it must be learn(t) followed by act(t + 1).
    spec = spec_for((r1, r2), lanes, uavs)
    fast, slow = QLearning(spec, 0.1, 0.3, 0.1), QLearning(spec, 0.1, 0.3, 0.1)
    g = np.random.default_rng(seed)
    steps = 12
    fast.begin_episode(0, LaneStreams(seed % 997, range(lanes), MOBILITY), steps)
    slow.begin_episode(0, LaneStreams(seed % 997, range(lanes), MOBILITY), steps)
    state = g.integers(0, r1 * r2, (lanes, uavs))
    alive = np.ones((lanes, uavs), bool)
    # like the engine, hand the agent's own returned action array back to it (it may be a reused buffer)
    buf = fast.act(0, state, alive)
    a_fast = np.array(buf, copy=True)
    a_slow = np.array(slow.act(0, state, alive), copy=True)
    np.testing.assert_array_equal(a_fast, a_slow)
    for t in range(steps - 1):
        nxt = spec.next_state[state, a_fast]
        reward = g.choice([-1.0, 0.0, 1.0], (lanes, uavs))
        mask = g.random((lanes, uavs)) < 0.9
        buf = fast.kernel()(t, state, buf, reward, nxt, mask, alive)
        a_fast = np.array(buf, copy=True)
        slow.learn(t, state, a_slow.copy(), reward, nxt, mask)
        a_slow = np.array(slow.act(t + 1, nxt, alive), copy=True)
        np.testing.assert_array_equal(fast.q, slow.q)
        np.testing.assert_array_equal(a_fast, a_slow)
        assert spec.available[nxt, a_fast].all()
        state = nxt


# --------------------------------------------------------------------------- reward

def test_reward_table():
    b1, b2, b3 = 2.0, 0.5, -3.0  # distinct values so that a mix-up shows
    f = rate_change(b1, b2, b3)
    prev = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]])
    rate = np.array([[2.0, 1.0, 0.5, 2.0, 1.0, 0.5]])
    moved = np.array([[True, True, True, False, False, False]])
    # moved: rose -> b1, equal -> b3, fell -> b3; stayed: b2 whatever the rate did
    np.testing.assert_array_equal(f(rate, prev, moved), [[2.0, -3.0, -3.0, 0.5, 0.5, 0.5]])


def test_reward_equality_is_relative_1e_12():
    f = rate_change(1.0, 0.0, -1.0)
    prev = np.array([1.0, 1.0, 1e6, 1e6, 1e-9, 1e-9, 0.0, 0.0])
    rate = np.array([1.0 + 1e-13,  # within 1e-12 relative: equal -> beta3
                     1.0 + 1e-10,  # rose
                     1e6 * (1 + 5e-13),  # equal
                     1e6 * (1 + 5e-12),  # rose
                     1e-9 * (1 + 5e-13),  # equal (relative, not absolute)
                     1e-9 * (1 + 1e-9),  # rose although the absolute change is 1e-18
                     0.0,  # 0 -> 0: equal
                     1e-300])  # 0 -> tiny: rose
    moved = np.ones(8, bool)
    # rewards take (lanes, uavs) arrays: 2 lanes of 4 UAVs
    got = f(rate.reshape(2, 4), prev.reshape(2, 4), moved.reshape(2, 4))
    np.testing.assert_array_equal(got, [[-1, 1, -1, 1], [-1, 1, -1, 1]])


def test_default_reward_and_learning_parameters():
    registry = build_registry(make_plugin_manager())
    s = load({})
    chosen = choose(registry, s)
    # the defaults (docs/model.md#reward, #learning): beta1 1, beta2 0, beta3 -1; alpha 0.1, gamma 0.3, epsilon 0.1
    r = chosen.reward(np.array([[2.0, 1.0, 1.0]]), np.array([[1.0, 1.0, 2.0]]), np.array([[True, True, False]]))
    np.testing.assert_array_equal(r, [[1.0, -1.0, 0.0]])
    agent = chosen.mobility(spec_for((3, 3)))
    assert isinstance(agent, QLearning)
    assert (agent.alpha, agent.gamma, agent.epsilon) == (0.1, 0.3, 0.1)
    assert not agent.q.any()  # Q-tables start at 0


# --------------------------------------------------------------------------- convergence

def rate_at(maps, state):
    """maps (lanes, uavs, S) at each UAV's state (lanes, uavs)."""
    lanes, uavs = state.shape
    return np.array([[maps[i, n, state[i, n]] for n in range(uavs)] for i in range(lanes)])


def train(seed, episodes=40, steps=200):
    """Drive the real strategies like uavsim/engine.py slot(): act -> move -> rate -> reward -> learn.

    15x15 grid in 3x3 regions of 5x5 cells, 5 UAVs, default radio, energy and learning parameters,
    no fading (so the best cell of each map is fixed). UAV 0 relays in the primary region, the
    others sense in the four regions of highest priority, all starting from their region's centre.
    """
    s = load({"seed": seed, "world": {"grid": 15, "regions": 9}, "steps": steps, "episodes": episodes,
              "radio": {"fading": "none"}})
    chosen = choose(build_registry(make_plugin_manager()), s)
    regions = Regions((15, 15), (3, 3))
    radio = Radio.from_scenario(s)
    nodes = default_nodes((15, 15), radio.h_uav)
    priority = ec_priority(regions, nodes["ec"], radio.h_uav)
    primary = int(np.argmin(distance(cell_points(regions.centres(), radio.h_uav), nodes["pr"])))
    sensing = [int(r) for r in np.argsort(-priority, kind="stable") if r != primary][:4]
    region = np.array([primary] + sensing)
    maps = lane_maps(regions, radio, nodes, priority, region, 0, (1.0, 1.0))[None]  # (1 lane, 5, 25)

    n, shape = 5, regions.shape
    available, next_state = action_tables(shape)
    agent = chosen.mobility(MobilitySpec(1, n, shape, available, next_state))
    agent.allocate(region[None].copy())
    streams = LaneStreams(seed, [0], MOBILITY)
    start = np.full((1, n), int(state_of(np.array([2, 2]), shape)))  # centre of a 5x5 region: state 12
    move_cost, tx_cost = s.energy.move_j, s.energy.tx_j
    for e in range(episodes):
        state, energy, alive = start.copy(), np.full((1, n), 4500.0), np.ones((1, n), bool)
        agent.begin_episode(e, streams, steps)
        prev = rate_at(maps, state)  # r(t-1) of the first slot: the rate at the start cell
        for t in range(steps):
            before = state.copy()
            action = np.array(agent.act(t, state, alive), copy=True)
            assert available[state, action].all()
            # the slot's physics (docs/model.md#energy, #time), written out here: a move costs Psi_move, then each UAV
            # pays psi_tx and gets the rate of its cell (the batteries never run low in this test)
            moved = action != STAY
            state = next_state[state, action]
            energy = energy - move_cost * moved
            sent = alive & (energy >= tx_cost)
            energy = energy - tx_cost * sent
            assert sent.all()
            rate = rate_at(maps, state)
            reward = np.array(chosen.reward(rate, prev, moved), copy=True)
            agent.learn(t, before, action, reward, state, alive)
            prev = rate
    return agent, maps[0], start[0], next_state


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_greedy_policy_reaches_best_cell(seed):
    agent, maps, start, next_state = train(seed)
    n, s_count = maps.shape
    for u in range(n):
        best = maps[u].max()  # brute force over the 25 cells
        s = int(start[u])
        path = [s]
        for _ in range(s_count):
            state = np.zeros((1, n), np.int64)
            state[0, u] = s
            a = int(agent.greedy(state)[0, u])
            if a == STAY:
                break
            s = int(next_state[s, a])
            path.append(s)
        else:
            pytest.fail(f"seed {seed}, UAV {u}: greedy policy does not settle: {path}")
        # the greedy policy ends on a cell of maximal rate (ties: e.g. the two rows equidistant from the EC)
        assert maps[u, s] >= best * (1 - 1e-12), (
            f"seed {seed}, UAV {u}: greedy path {path} ends at rate {maps[u, s]}, best {best} "
            f"at {np.flatnonzero(maps[u] >= best * (1 - 1e-12)).tolist()}")


def test_best_cells_of_the_convergence_maps_are_where_expected():
    # A hand check of the maps the convergence test uses: the EC is at (16, 7.5, 10), so a sensing
    # UAV's best cell is its region's column nearest the EC (lx = 4) and the row nearest y = 7.5.
    _, maps, _, _ = train(1, episodes=1, steps=1)
    regions = Regions((15, 15), (3, 3))
    nodes = default_nodes((15, 15), 10.0)
    priority = ec_priority(regions, nodes["ec"], 10.0)
    # centres (2+5i, 2+5j); region 7 (12, 7) is nearest PR (11.25, 7.5, 0) -> primary.
    # Squared distances of the centres to the EC: 7: 16 + 0.25, 8 (12,12): 16 + 20.25, 6 (12,2): 16 + 30.25,
    # 4 (7,7): 81 + 0.25, 5 (7,12): 81 + 20.25, 3 (7,2): 81 + 30.25 -> without 7: 8, 6, 4, 5
    sensing = [int(r) for r in np.argsort(-priority, kind="stable") if r != 7][:4]
    assert sensing == [8, 6, 4, 5]
    # region 8 (y 10..14): best (lx, ly) = (4, 0), state 20; region 6 (y 0..4): (4, 4), state 24;
    # region 4 (y 5..9): (4, 2) and (4, 3) tie (y = 7 and 8 are both 0.5 from 7.5), states 22 and 23
    assert int(np.argmax(maps[1])) == 20
    assert int(np.argmax(maps[2])) == 24
    assert maps[3, 22] == pytest.approx(maps[3, 23], rel=1e-15) and maps[3].max() == maps[3, 22]
