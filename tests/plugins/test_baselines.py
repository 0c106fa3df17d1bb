"""The mobility baselines that learn nothing (plugins/baselines.py): the five constant actions and the greedy
hill-climb of the rate map, on hand-made maps, against brute force, and in the engine (fused and unfused)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uavsim
from uavsim.engine import fusion
from uavsim.physics.topology import action_tables, local_cells
from uavsim.plugin.protocol import DOWN, LEFT, RIGHT, STAY, UP, MobilitySpec
from uavsim_plugins.baselines import CONSTANT, Constant, HillClimb, climb_next, constant_next


def spec_for(maps: np.ndarray, shape) -> MobilitySpec:
    """A spec for one lane whose UAVs have the rate maps ``maps`` ``(uavs, S)`` on regions of ``shape``."""
    available, nxt = action_tables(shape)
    rates = np.asarray(maps, dtype=float)[None]
    rates.flags.writeable = False  # as the engine hands it out
    return MobilitySpec(1, rates.shape[1], shape, available, nxt, rates=rates)


def walk(agent, spec, start, slots: int) -> list[int]:
    """The states of UAV 0 from ``start`` over ``slots`` slots of ``agent``'s actions (moves as the engine makes them)."""
    state = np.array([[start]], dtype=np.int64)
    path = [start]
    for t in range(slots):
        a = agent.act(t, state, np.ones_like(state, dtype=bool))
        assert spec.available[state[0, 0], a[0, 0]]  # never an action that leaves the region
        state = spec.next_state[state, a]
        path.append(int(state[0, 0]))
    return path


def manhattan(shape, s: int, b: int) -> int:
    loc = local_cells(shape)
    return int(np.abs(loc[s] - loc[b]).sum())


@pytest.mark.parametrize("shape,peak", [((5, 5), (1, 3)), ((4, 7), (3, 0)), ((1, 6), (0, 5)), ((3, 3), (1, 1))])
def test_hill_climb_on_a_single_peak_reaches_it_in_the_manhattan_distance(shape, peak):
    """r = 10 - |x - px| - |y - py|: from every cell, the best cell in exactly as many slots as its distance,
    then it stays there."""
    loc = local_cells(shape)
    rates = 10.0 - np.abs(loc - np.array(peak)).sum(axis=1)
    spec = spec_for(rates[None], shape)
    best = int(np.argmax(rates))
    agent = HillClimb(spec)
    for start in range(len(rates)):
        d = manhattan(shape, start, best)
        path = walk(agent, spec, start, d + 3)
        assert path[d] == best and all(s != best for s in path[:d]), (start, path)
        assert set(path[d:]) == {best}
        assert all(rates[b] > rates[a] for a, b in zip(path[:d], path[1:d + 1]))  # every move climbs


def test_hill_climb_on_a_monotone_map_and_its_tie_rule():
    """r = x + y rises along both axes: several best neighbours tie, and the first in Up, Down, Left, Right wins."""
    shape = (4, 4)
    loc = local_cells(shape)
    rates = (loc[:, 0] + loc[:, 1]).astype(float)
    spec = spec_for(rates[None], shape)
    agent = HillClimb(spec)
    corner = int(np.argmax(rates))
    # Up is +y and Right +x (the action tables): from (0, 0) both climb by 1, and Up comes first.
    available, nxt = spec.available, spec.next_state
    s0 = 0
    assert rates[nxt[s0, UP]] == rates[nxt[s0, RIGHT]] > rates[s0]
    assert not available[s0, DOWN] and not available[s0, LEFT]
    assert agent.act(0, np.array([[s0]]), np.ones((1, 1), bool))[0, 0] == UP
    path = walk(agent, spec, s0, 8)
    assert path[6] == corner == path[-1] and manhattan(shape, s0, corner) == 6
    # Equal rates everywhere: nothing is higher, every UAV stays.
    flat = HillClimb(spec_for(np.ones((1, 16)), shape))
    assert (flat.act(0, np.zeros((1, 1), dtype=np.int64) + 5, np.ones((1, 1), bool)) == STAY).all()


def local_maximum(rates, available, nxt, s) -> bool:
    """Brute force: no neighbour of ``s`` has a higher rate."""
    return all(rates[nxt[s, a]] <= rates[s] for a in range(4) if available[s, a])


def brute_force_action(rates, available, nxt, s) -> int:
    """The climb's rule written out: the highest neighbour, the lowest action index among equals, if higher."""
    moves = [(rates[nxt[s, a]], a) for a in range(4) if available[s, a]]
    top = max((r for r, _ in moves), default=-np.inf)
    if top <= rates[s]:
        return STAY
    return min(a for r, a in moves if r == top)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.data())
def test_hill_climb_against_brute_force_on_small_maps(r1, r2, data):
    """Any map (whole numbers, so that ties happen): every action is the written-out rule's, every walk stops
    within S slots at a local maximum (brute force over the neighbours), and never comes back to a cell."""
    shape, S = (r1, r2), r1 * r2
    maps = np.array(data.draw(st.lists(st.lists(st.integers(0, 4), min_size=S, max_size=S), min_size=1,
                                       max_size=3)), dtype=float)
    spec = spec_for(maps, shape)
    agent = HillClimb(spec)
    states = np.array([data.draw(st.lists(st.integers(0, S - 1), min_size=len(maps), max_size=len(maps)))])
    alive = np.ones_like(states, dtype=bool)
    seen = [states.copy()]
    for t in range(S):
        actions = agent.act(t, states, alive).copy()
        for n, rates in enumerate(maps):
            assert actions[0, n] == brute_force_action(rates, spec.available, spec.next_state, states[0, n])
        # The compiled fast path (learn, then act on the next states) chooses the same.
        assert (climb_next(*agent.kernel().args, t, states, actions, np.zeros(states.shape), states, alive, alive)
                == actions).all()
        states = spec.next_state[states, actions]
        seen.append(states.copy())
    final = seen[-1]
    for n, rates in enumerate(maps):
        assert local_maximum(rates, spec.available, spec.next_state, final[0, n])
        path = [int(x[0, n]) for x in seen]
        stop = next(i for i in range(len(path)) if i == len(path) - 1 or path[i + 1] == path[i])
        assert len(set(path[:stop + 1])) == stop + 1  # strictly climbing: no cell twice
        assert set(path[stop:]) == {path[stop]}
    assert (agent.greedy(final) == STAY).all()


@pytest.mark.parametrize("name", list(CONSTANT))
def test_a_constant_strategy_goes_its_way_to_the_edge_and_waits(name):
    shape = (5, 4)
    action = CONSTANT[name]
    spec = spec_for(np.zeros((20, 20)), shape)  # 20 UAVs: one per cell, for the batched call below
    agent = Constant(spec, action)
    for start in range(20):
        path = walk(agent, spec, start, 7)
        edge = start
        while spec.available[edge, action] and action != STAY:
            edge = spec.next_state[edge, action]
        distance = manhattan(shape, start, edge)
        expected = [start]
        for _ in range(7):
            expected.append(int(spec.next_state[expected[-1], action]) if spec.available[expected[-1], action]
                            else expected[-1])
        assert path == expected and path[-1] == edge and distance <= 4
    states = np.arange(20).reshape(1, 20)
    fast = constant_next(*agent.kernel().args, 0, states, states, np.zeros((1, 20)), states, states > -1, states > -1)
    assert (fast == agent.greedy(states)).all()
    assert set(fast[0].tolist()) <= {action, STAY}


SHORT = {"runs": 2, "episodes": 2, "steps": 60, "world": {"grid": 15, "regions": 9}}


@pytest.mark.parametrize("name", [*CONSTANT, "hill-climb"])
def test_the_baselines_run_in_the_engine_fused_and_unfused_alike(name, monkeypatch):
    s = {**SHORT, "strategies": {"mobility": name}}
    fused = uavsim.simulate(s)
    monkeypatch.setattr(fusion, "ENABLED", False)
    plain = uavsim.simulate(s)
    assert fused.rows == plain.rows
    moves = fused.column("moves")
    if name == "constant-stay":
        assert (moves == 0).all()
    elif name.startswith("constant-"):
        # From the region's centre (5 x 5 cells) to its edge: 2 moves, then Stay, in every episode.
        assert (moves[fused.column("transmissions") > 2] == 2).all()


class EpisodeEnds:
    """An observer: at every episode's end, each UAV's cell, its rate map and whether it is alive."""

    def __init__(self) -> None:
        self.seen = []

    @uavsim.hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        self.seen.append((batch.state.copy(), batch.maps.copy(), batch.alive.copy(), batch.available.copy(),
                          batch.next_state.copy()))


def test_in_the_engine_hill_climb_ends_every_episode_at_a_local_maximum_of_the_live_map():
    """The rates the climb reads are the slots' own: after enough slots every live UAV, the relay (with the
    episode's fading draw) included, is at a local maximum of the map the engine has at the episode's end."""
    sess = uavsim.open_session({**SHORT, "strategies": {"mobility": "hill-climb"}})
    ends = EpisodeEnds()
    sess.pm.register(ends, name="test-episode-ends")
    uavsim.simulate(session=sess)
    assert len(ends.seen) == 2  # one batch of 2 lanes, 2 episodes
    checked = 0
    for state, maps, alive, available, nxt in ends.seen:
        for i, n in zip(*np.nonzero(alive)):
            assert local_maximum(maps[i, n], available, nxt, state[i, n]), (i, n)
            checked += 1
    assert checked >= 16


# ----------------------------------------------------------------------------- the best-cell bound of compare
from uavsim.paper.bestcell import BestCellObserver, best_cell_bound, maps_hold_through_episodes  # noqa: E402
from uavsim.viz.figures import per_episode  # noqa: E402

SCENARIOS = __import__("pathlib").Path(__file__).resolve().parents[2] / "scenarios"


def test_the_best_cell_bound_is_the_whole_simulations_bound_and_no_mode_beats_it():
    """One slot per episode gives the bound T x sum_i max_s map_i(s) of every (mode, run, episode) exactly as the
    full simulation's rate maps do (BestCellObserver), and every episode's sum throughput is at most it."""
    modes = [0, 2, 4]
    s = {"runs": 3, "episodes": 3, "steps": 50, "world": {"grid": 15, "regions": 9}}
    sess = uavsim.open_session(s, modes=modes)
    bound = best_cell_bound(sess, modes)
    assert [p for p, _ in sess.pm.list_name_plugin() if "bestcell" in p] == []  # the session's plugins untouched
    full = BestCellObserver()
    sess.pm.register(full, name="test-best-cell")
    res = uavsim.compare(session=sess, modes=modes)
    assert sorted(bound) == sorted(res.labels)
    for label in res.labels:
        assert bound[label].shape == (3, 3)
        np.testing.assert_array_equal(bound[label], 50 * full.array(label, "best_rate").sum(axis=2))
        assert (per_episode(res, label, "throughput") <= bound[label] * (1 + 1e-12)).all()
    hill = uavsim.open_session({**s, "strategies": {"mobility": "hill-climb"}}, modes=[0])
    res = uavsim.compare(session=hill, modes=[0])
    (label,) = res.labels
    assert (per_episode(res, label, "throughput") <= best_cell_bound(hill, [0])[label] * (1 + 1e-12)).all()


@pytest.mark.parametrize("scenario,sets", [(None, {"radio": {"coherence_slots": 10}}),
                                           (SCENARIOS / "dynamic-wildfire.toml", {}),
                                           (SCENARIOS / "dynamic-relay-failure.toml", {})])
def test_a_bound_slot_by_slot_where_the_maps_change_within_an_episode(scenario, sets):
    """Fading draws shorter than an episode, a disaster model, events: the maps move within an episode, and the
    bound sums every slot's (tests/paper/test_bestcell_dynamic.py checks it by hand); no episode beats it."""
    sess = uavsim.open_session(scenario, {**sets, "runs": 2}, modes=[0])
    assert not maps_hold_through_episodes(sess.scenario)
    bound = best_cell_bound(sess, [0])
    res = uavsim.compare(session=sess, modes=[0])
    (label,) = res.labels
    assert bound[label].shape == (2, sess.scenario.episodes)
    assert (per_episode(res, label, "throughput") <= bound[label] * (1 + 1e-12)).all()


def test_one_fading_draw_per_episode_or_longer_keeps_the_bound():
    for k in (0, 600, 1000):
        assert maps_hold_through_episodes(uavsim.open_session(None, {"radio": {"coherence_slots": k}}).scenario)
