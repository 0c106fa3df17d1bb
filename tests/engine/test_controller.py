"""The emergency centre: region choice, relay choice, sensing allocation, allocate()
(docs/model.md#emergency-centre)."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from uavsim.engine.emergency_centre import StrategyError, allocate
from uavsim.engine.batch import build_world
from uavsim.plugin.registry import choose
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.physics.ratemap import Radio, RateModel
from uavsim.plugin.protocol import Situation
from uavsim import load
from uavsim.physics.topology import Regions, default_nodes, ec_priority
from uavsim_plugins.allocation import bipartite, preference, random_assignment
from uavsim_plugins.regions import by_priority, nearest_receiver, random_primary, random_sensing
from uavsim_plugins.relay import max_residual_energy, random_relay

PSI = 10.0


@pytest.fixture(scope="module")
def registry():
    return build_registry(make_plugin_manager())


def situation(grid=(12, 12), split=(3, 3), n=5, seed=0, energy=None, positions=None, alive=None,
              priority=None, pr=None, integer_energy=False, rng_seed=0, flight_cost=PSI):
    """A Situation on a small grid with random UAV cells and energies from ``seed``."""
    g = np.random.default_rng(seed)
    regions = Regions(grid, split)
    h = 10.0
    nodes = default_nodes(grid, h)
    if positions is None:
        positions = np.stack([g.integers(0, grid[0], n), g.integers(0, grid[1], n)], axis=1)
    if energy is None:
        energy = (g.integers(40, 50, n) * 100.0) if integer_energy else g.uniform(4000, 5000, n)
    return Situation(
        region_centres=regions.centres(), region_shape=regions.shape,
        priority=ec_priority(regions, nodes["ec"], h) if priority is None else np.asarray(priority, float),
        positions=np.asarray(positions, dtype=np.int64), energy=np.asarray(energy, float),
        alive=np.ones(n, bool) if alive is None else np.asarray(alive, bool),
        pt=nodes["pt"], pr=nodes["pr"] if pr is None else np.asarray(pr, float), ec=nodes["ec"], h_uav=h,
        flight_cost=flight_cost, rng=np.random.default_rng(rng_seed),
        rates=RateModel(Radio.from_scenario(load({})), nodes["pt"], nodes["pr"] if pr is None else np.asarray(pr, float),
                        nodes["ec"]),
    )


def manhattan(a, b):
    return abs(int(a[0]) - int(b[0])) + abs(int(a[1]) - int(b[1]))


def weight_matrix(sit, uavs, regions):
    """``E_i - hops_i(r) * Psi`` by plain loops."""
    return np.array([[sit.energy[u] - manhattan(sit.positions[u], sit.region_centres[r]) * sit.flight_cost
                      for r in regions] for u in uavs])


# --------------------------------------------------------------------------- primary region

def test_nearest_receiver_hand_value():
    # 12x12 in 3x3 regions of 4x4: centres (2+4i, 2+4j). Default PR (3*12/4, 12/2, 0) = (9, 6, 0).
    # Centre (10, 6) at h=10: 1 + 0 + 100 = 101, the nearest ((6, 6): 9 + 0 + 100; (10, 2): 1 + 16 + 100)
    sit = situation()
    centres = sit.region_centres
    # region index m = i*3 + j: (10, 6) is i=2, j=1 -> 7
    assert tuple(centres[7]) == (10, 6)
    assert nearest_receiver(sit) == 7
    # PR on an equidistant point between regions 0 (2,2) and 3 (6,2): (4, 2, 0) -> the lower index, 0
    assert nearest_receiver(situation(pr=[4.0, 2.0, 0.0])) == 0


def test_nearest_receiver_brute_force():
    g = np.random.default_rng(11)
    for k in range(200):
        split = (int(g.integers(1, 5)), int(g.integers(1, 5)))
        grid = (split[0] * int(g.integers(1, 5)), split[1] * int(g.integers(1, 5)))
        pr = [float(g.uniform(-3, grid[0] + 3)), float(g.uniform(-3, grid[1] + 3)), float(g.uniform(0, 12))]
        if k % 3 == 0:  # integer points make ties likely
            pr = [float(g.integers(0, grid[0])), float(g.integers(0, grid[1])), 0.0]
        sit = situation(grid=grid, split=split, n=2, seed=k, pr=pr)
        best, best_d = None, math.inf
        for m, (cx, cy) in enumerate(sit.region_centres):
            d = math.sqrt((cx - pr[0]) ** 2 + (cy - pr[1]) ** 2 + (sit.h_uav - pr[2]) ** 2)
            if d < best_d:  # strict: ties stay with the lower index
                best, best_d = m, d
        assert nearest_receiver(sit) == best


# --------------------------------------------------------------------------- sensing regions

def test_by_priority_hand_value():
    # priorities of 6 regions; 0.9 at 1, 2, 4 (tie -> lower index first), then 0.5 at 0, then 0.3 at 5
    sit = situation(grid=(6, 4), split=(3, 2), n=4, priority=[0.5, 0.9, 0.9, 0.1, 0.9, 0.3])
    # primary 2 is left out: 1, 4, then 0
    assert by_priority(sit, 2, 3) == [1, 4, 0]
    assert by_priority(sit, 3, 3) == [1, 2, 4]
    assert by_priority(sit, 1, 5) == [2, 4, 0, 5, 3]


def test_by_priority_brute_force():
    g = np.random.default_rng(5)
    for k in range(200):
        m = 9
        p = g.integers(0, 4, m).astype(float) if k % 2 else g.uniform(0, 1, m)
        primary = int(g.integers(0, m))
        count = int(g.integers(1, m))
        sit = situation(n=2, priority=p)
        expect = sorted((r for r in range(m) if r != primary), key=lambda r: (-p[r], r))[:count]
        assert by_priority(sit, primary, count) == expect


# --------------------------------------------------------------------------- relay

def test_relay_hand_value():
    # Primary region 7, centre (10, 6). UAV 0 at (10, 6) with 4000 J -> 4000;
    # UAV 1 at (0, 0) with 4150 J: 10 + 6 = 16 hops -> 4150 - 160 = 3990; UAV 2 at (9, 6), 4015 J -> 4005.
    sit = situation(n=3, positions=[[10, 6], [0, 0], [9, 6]], energy=[4000.0, 4150.0, 4015.0])
    assert max_residual_energy(sit, 7) == 2
    # a dead UAV is never the relay
    sit = situation(n=3, positions=[[10, 6], [0, 0], [9, 6]], energy=[4000.0, 4150.0, 4015.0],
                    alive=[True, True, False])
    assert max_residual_energy(sit, 7) == 0
    # a tie (4000 vs 4010 - 10) goes to the lower index
    sit = situation(n=3, positions=[[0, 0], [10, 6], [9, 6]], energy=[4000.0, 4000.0, 4010.0])
    assert max_residual_energy(sit, 7) == 1


def test_relay_equals_brute_force_argmax():
    g = np.random.default_rng(3)
    for k in range(400):
        n = int(g.integers(2, 8))
        alive = g.random(n) < 0.8
        alive[g.integers(0, n)] = True
        sit = situation(n=n, seed=k, integer_energy=bool(k % 2), alive=alive)
        primary = int(g.integers(0, 9))
        c = sit.region_centres[primary]
        best, best_w = None, -math.inf
        for u in range(n):
            if not alive[u]:
                continue
            w = sit.energy[u] - manhattan(sit.positions[u], c) * PSI
            if w > best_w:
                best, best_w = u, w
        assert max_residual_energy(sit, primary) == best


# --------------------------------------------------------------------------- sensing allocation

def allocation_instance(g, k, ties):
    n = k + 1
    sit = situation(grid=(6, 6), split=(3, 3), n=n, seed=int(g.integers(1 << 30)), integer_energy=ties)
    uavs = np.array(sorted(g.choice(n, size=k, replace=False)))
    regions = np.array(g.choice(9, size=k, replace=False))
    weight = weight_matrix(sit, uavs, regions)
    return sit, uavs, regions, weight


def total(weight, regions, assigned):
    col = {int(r): j for j, r in enumerate(regions)}
    return sum(weight[i, col[r]] for i, r in enumerate(assigned))


def test_bipartite_hand_value():
    # weights [[10, 2], [11, 9]]: 0->a, 1->b totals 19; 0->b, 1->a totals 13 -> [a, b]
    regions = np.array([7, 3])
    w = np.array([[10.0, 2.0], [11.0, 9.0]])
    assert bipartite(SimpleNamespace(energy=np.array([10.0, 11.0])), np.array([0, 1]), regions, w) == [7, 3]


@pytest.mark.parametrize("k", [2, 3, 4, 5])
def test_bipartite_is_optimal(k):
    g = np.random.default_rng(100 + k)
    for trial in range(40):
        sit, uavs, regions, weight = allocation_instance(g, k, ties=bool(trial % 2))
        got = bipartite(sit, uavs, regions, weight)
        assert sorted(got) == sorted(int(r) for r in regions)
        best = max(sum(weight[i, p[i]] for i in range(k)) for p in itertools.permutations(range(k)))
        rows, cols = linear_sum_assignment(weight, maximize=True)
        assert total(weight, regions, got) == pytest.approx(best, rel=1e-12)
        assert weight[rows, cols].sum() == pytest.approx(best, rel=1e-12)


def test_allocations_are_reproducible():
    # ties break deterministically (docs/model.md#sensing-allocation), so the same input gives the same assignment
    g = np.random.default_rng(9)
    for trial in range(20):
        sit, uavs, regions, weight = allocation_instance(g, 5, ties=True)
        weight = np.round(weight / 100.0) * 100.0  # many equal totals
        assert bipartite(sit, uavs, regions, weight) == bipartite(sit, uavs, regions, weight.copy())
        assert preference(sit, uavs, regions, weight) == preference(sit, uavs, regions, weight.copy())


# The assignment bipartite returns among equal-total optima comes from networkx.max_weight_matching, whose
# search order follows Python's set/dict order of the graph's nodes ("u", i) / ("r", j): string hashing is
# salted per process (PYTHONHASHSEED). Ties in the total are common (hops are integers), so the same
# scenario and seed can allocate differently from one process to the next. These two tests run the
# plugin in fresh interpreters with fixed hash seeds, so their outcome is deterministic.

_HASH_SEED_SCRIPT = r"""
import json
import numpy as np
from uavsim.engine.emergency_centre import allocate
from uavsim.engine.batch import build_world
from uavsim.plugin.registry import choose
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.plugin.protocol import Situation
from uavsim.physics.ratemap import RateModel
from uavsim import load
from uavsim_plugins.allocation import bipartite

ties = {k: bipartite(None, np.arange(k), np.arange(k), np.full((k, k), 4500.0)) for k in (2, 3, 4, 5)}
registry = build_registry(make_plugin_manager())
alloc = []
for seed in range(1, 13):
    s = load({"seed": seed, "mode": 0})
    w = build_world(s)
    sit = Situation(region_centres=w.regions.centres(), region_shape=w.regions.shape, priority=w.priority,
                    positions=w.cells, energy=w.energy, alive=np.ones(5, bool), pt=w.nodes["pt"],
                    pr=w.nodes["pr"], ec=w.nodes["ec"], h_uav=w.radio.h_uav, flight_cost=10.0,
                    rng=np.random.default_rng(0), rates=RateModel(w.radio, w.nodes["pt"], w.nodes["pr"], w.nodes["ec"]))
    alloc.append([int(r) for r in allocate(sit, choose(registry, s)).region])
print(json.dumps({"ties": {str(k): v for k, v in ties.items()}, "alloc": alloc}))
"""


@pytest.fixture(scope="module")
def under_hash_seeds():
    import json
    import os
    import subprocess
    import sys

    out = {}
    for hs in ("0", "1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=hs)
        proc = subprocess.run([sys.executable, "-c", _HASH_SEED_SCRIPT], env=env, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        out[hs] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


@pytest.mark.slow
def test_mode0_allocation_is_the_same_in_every_process(under_hash_seeds):
    runs = list(under_hash_seeds.values())
    assert all(r["alloc"] == runs[0]["alloc"] for r in runs)


def test_bipartite_ties_break_to_the_lower_index(under_hash_seeds):
    # With equal weights every assignment has the same total; by lower index UAV i gets regions[i].
    for r in under_hash_seeds.values():
        for k, got in r["ties"].items():
            assert got == list(range(int(k)))


def test_bipartite_negative_weights():
    # residual energies may be negative (a long flight); the optimum is still the maximum total.
    # [[-50, -10], [-20, -100]]: 0->a,1->b = -150; 0->b,1->a = -30 -> [b, a]
    w = np.array([[-50.0, -10.0], [-20.0, -100.0]])
    assert bipartite(SimpleNamespace(energy=np.zeros(2)), np.array([0, 1]), np.array([4, 5]), w) == [5, 4]


def test_preference_hand_values():
    regions = np.array([7, 3])
    # both UAVs rank region 7 first (10 > 2, 11 > 9); region 7 keeps the higher weight, UAV 1;
    # UAV 0 moves on to region 3 -> [3, 7] (total 13, not bipartite's 19: the two rules differ)
    w = np.array([[10.0, 2.0], [11.0, 9.0]])
    assert preference(SimpleNamespace(energy=np.array([10.0, 11.0])), np.array([0, 1]), regions, w) == [3, 7]
    # equal weights at region 7: the higher energy wins it (UAV 1, 200 J)
    w = np.array([[5.0, 0.0], [5.0, 0.0]])
    assert preference(SimpleNamespace(energy=np.array([100.0, 200.0])), np.array([0, 1]), regions, w) == [3, 7]
    assert preference(SimpleNamespace(energy=np.array([300.0, 200.0])), np.array([0, 1]), regions, w) == [7, 3]
    # `uavs` indexes sit.energy: UAVs 2 and 4 of a fleet of 5
    sit = SimpleNamespace(energy=np.array([0.0, 0.0, 100.0, 0.0, 200.0]))
    assert preference(sit, np.array([2, 4]), regions, w) == [3, 7]


def blocking_pairs(sit, uavs, regions, weight, assigned):
    col = {int(r): j for j, r in enumerate(regions)}
    own = [col[int(r)] for r in assigned]
    holder = {c: i for i, c in enumerate(own)}
    energy = np.asarray(sit.energy)[uavs]
    out = []
    for i in range(len(uavs)):
        for r in range(len(regions)):
            if r == own[i] or not weight[i, r] > weight[i, own[i]]:
                continue  # i does not strictly prefer r to its own region
            j = holder[r]
            if (weight[i, r], energy[i]) > (weight[j, r], energy[j]):  # r strictly prefers i to j
                out.append((i, r))
    return out


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6])
def test_preference_is_stable(k):
    g = np.random.default_rng(200 + k)
    for trial in range(60):
        sit, uavs, regions, weight = allocation_instance(g, k, ties=bool(trial % 2))
        if trial % 5 == 0:  # heavy ties: weights from {0, 1}
            weight = g.integers(0, 2, (k, k)).astype(float)
        got = preference(sit, uavs, regions, weight)
        assert sorted(got) == sorted(int(r) for r in regions)
        assert blocking_pairs(sit, uavs, regions, weight, got) == []


def test_preference_equals_bipartite_when_preferences_agree():
    # every UAV ranks the regions the same way and the matrix is "sorted": the greedy/stable outcome is optimal
    # weights: UAV i, region j -> 100*(3-i) + 10*(3-j) ... rows 0, 1, 2 all prefer region a, then b, then c.
    # Stable: UAV 0 (strongest everywhere) gets a, UAV 1 b, UAV 2 c.
    w = np.array([[330.0, 320.0, 310.0], [230.0, 220.0, 210.0], [130.0, 120.0, 110.0]])
    sit = SimpleNamespace(energy=np.zeros(3))
    assert preference(sit, np.arange(3), np.array([0, 1, 2]), w) == [0, 1, 2]


# --------------------------------------------------------------------------- random strategies

def _random_calls():
    return {
        "random_primary": lambda sit: random_primary(sit),
        "random_sensing": lambda sit: random_sensing(sit, 4, 4),
        "random_relay": lambda sit: random_relay(sit, 4),
        "random_assignment": lambda sit: random_assignment(sit, np.array([0, 1, 2, 3]), np.array([1, 3, 5, 8]),
                                                           np.zeros((4, 4))),
    }


@pytest.mark.parametrize("name", list(_random_calls()))
def test_random_strategies_use_the_runs_stream(name):
    call = _random_calls()[name]

    def run(rng_seed, global_seed):
        np.random.seed(global_seed)  # the global numpy state must not matter
        return call(situation(n=5, seed=1, rng_seed=rng_seed))

    # same Generator seed -> same result, whatever the global random state
    for s in range(5):
        assert run(s, 0) == run(s, 12345)
    # different seeds -> different results over several tries
    results = {repr(run(s, 0)) for s in range(20)}
    assert len(results) > 1
    # it draws from sit.rng: the stream has advanced
    sit = situation(n=5, seed=1, rng_seed=42)
    call(sit)
    assert sit.rng.random() != np.random.default_rng(42).random()


def test_random_strategies_return_valid_choices():
    seen_primary, seen_relay, seen_sensing = set(), set(), set()
    for s in range(300):
        sit = situation(n=5, seed=1, rng_seed=s, alive=[True, False, True, True, False])
        seen_primary.add(random_primary(sit))
        seen_relay.add(random_relay(sit, 4))
        sens = random_sensing(sit, 4, 4)
        assert len(sens) == 4 and len(set(sens)) == 4 and 4 not in sens and all(0 <= r < 9 for r in sens)
        seen_sensing.update(sens)
        perm = random_assignment(sit, np.array([0, 1, 2]), np.array([2, 6, 7]), np.zeros((3, 3)))
        assert sorted(perm) == [2, 6, 7]
    # every region can be the primary; only live UAVs (0, 2, 3) relay, each of them sometimes
    assert seen_primary == set(range(9))
    assert seen_relay == {0, 2, 3}
    assert seen_sensing == set(range(9)) - {4}


# --------------------------------------------------------------------------- allocate()

def _check_allocation(sit, a, n):
    c = sit.region_centres
    assert a.region[a.relay] == a.primary
    assert len(set(int(r) for r in a.region)) == n
    np.testing.assert_array_equal(a.energy_before, sit.energy)
    for u in range(n):
        h = manhattan(sit.positions[u], c[a.region[u]])
        assert a.hops[u] == (h if a.alive[u] else 0)  # hops flown; none if it could not pay
        if a.alive[u]:
            assert tuple(a.cells[u]) == tuple(c[a.region[u]])
            assert a.energy_after[u] == pytest.approx(sit.energy[u] - h * sit.flight_cost, rel=1e-14)
        else:  # could not pay for the whole flight: never arrives, dead where it stands
            assert tuple(a.cells[u]) == tuple(sit.positions[u])
            assert sit.energy[u] - h * sit.flight_cost < 0


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_allocate_invariants(registry, mode):
    chosen = choose(registry, load({"mode": mode}))
    for k in range(30):
        sit = situation(grid=(27, 27), split=(3, 3), n=5, seed=k, rng_seed=k)
        a = allocate(sit, chosen)
        _check_allocation(sit, a, 5)
        assert a.alive.all()


def test_allocate_mode0_is_the_proposed_scheme(registry):
    chosen = choose(registry, load({"mode": 0}))
    for k in range(30):
        sit = situation(grid=(27, 27), split=(3, 3), n=5, seed=k)
        a = allocate(sit, chosen)
        # primary: best unfaded R_PU at the centres (docs/model.md#primary-region; test_primary_region
        # checks it by hand):
        # with PT (0, 13.5, 0) and PR (20.25, 13.5, 0) it is region 1, centre (4, 13), beside PT
        assert a.primary == 1
        # relay: brute-force argmax of E - hops * Psi to (4, 13)
        w = [sit.energy[u] - manhattan(sit.positions[u], (4, 13)) * PSI for u in range(5)]
        assert a.relay == int(np.argmax(w))
        sensing = [u for u in range(5) if u != a.relay]
        # sensing regions: the 4 of highest priority other than 1
        p = sit.priority
        top = sorted((r for r in range(9) if r != 1), key=lambda r: (-p[r], r))[:4]
        assert sorted(a.region[sensing]) == sorted(top)
        # sensing allocation: maximum total residual energy over all 24 assignments
        wm = weight_matrix(sit, sensing, top)
        best = max(sum(wm[i, q[i]] for i in range(4)) for q in itertools.permutations(range(4)))
        got = sum(sit.energy[u] - manhattan(sit.positions[u], sit.region_centres[a.region[u]]) * PSI
                  for u in sensing)
        assert got == pytest.approx(best, rel=1e-12)


def test_allocate_with_preference_is_stable(registry):
    chosen = choose(registry, load({"mode": 0, "strategies": {"sensing_allocation": "preference"}}))
    assert chosen.names["sensing_allocation"] == "preference"
    for k in range(30):
        sit = situation(grid=(27, 27), split=(3, 3), n=5, seed=k, integer_energy=bool(k % 2))
        a = allocate(sit, chosen)
        _check_allocation(sit, a, 5)
        sensing = np.array([u for u in range(5) if u != a.relay])
        regions = np.array(sorted(a.region[sensing]))
        w = weight_matrix(sit, sensing, regions)
        assert blocking_pairs(sit, sensing, regions, w, list(a.region[sensing])) == []


def test_allocate_world_from_scenario(registry):
    s = load({"mode": 0})
    world = build_world(s)
    sit = Situation(region_centres=world.regions.centres(), region_shape=world.regions.shape,
                    priority=world.priority, positions=world.cells, energy=world.energy,
                    alive=np.ones(5, bool), pt=world.nodes["pt"], pr=world.nodes["pr"], ec=world.nodes["ec"],
                    h_uav=world.radio.h_uav, flight_cost=s.energy.flight_j, rng=np.random.default_rng(0),
                    rates=RateModel(world.radio, world.nodes["pt"], world.nodes["pr"], world.nodes["ec"]))
    a = allocate(sit, choose(registry, s))
    _check_allocation(sit, a, 5)
    np.testing.assert_allclose(a.energy_after, world.energy - a.hops * 10.0)


def test_allocate_uav_that_cannot_pay_for_the_flight(registry):
    chosen = choose(registry, load({"mode": 0}))
    # Primary 7 (22, 13); relay UAV 0 (3 hops, 4470 J left). Sensing regions 8, 6, 4, 5 (closest to the EC),
    # centres (22,22), (22,4), (13,13), (13,22): from (0, 0) at least 26 hops = 260 J. UAV 4 has 30 J:
    # it cannot pay for any of them and dies where it is.
    energy = [4500.0, 4400.0, 4300.0, 4200.0, 30.0]
    pos = [[20, 12], [20, 20], [20, 4], [12, 12], [0, 0]]
    sit = situation(grid=(27, 27), split=(3, 3), n=5, positions=pos, energy=energy)
    a = allocate(sit, chosen)
    assert not a.alive[4] and a.alive[:4].all()
    assert tuple(a.cells[4]) == (0, 0)
    assert a.energy_after[4] == 30.0
    _check_allocation(sit, a, 5)


def _fake_chosen(primary=0, relay=0, sensing=(1, 2), assign=None):
    return SimpleNamespace(
        names={p: "fake" for p in ("primary_region", "relay", "sensing_regions", "sensing_allocation")},
        plugins={p: "fakes" for p in ("primary_region", "relay", "sensing_regions", "sensing_allocation")},
        primary_region=lambda sit: primary,
        relay=lambda sit, p: relay,
        sensing_regions=lambda sit, p, count: list(sensing),
        sensing_allocation=lambda sit, uavs, regions, w: list(regions) if assign is None else assign,
    )


@pytest.mark.parametrize("kwargs", [
    {"primary": 9},  # no such region (M = 9)
    {"primary": 1.5},  # not an integer
    {"relay": 3},  # no such UAV (N = 3)
    {"sensing": (1, 1)},  # not distinct
    {"sensing": (0, 2)},  # includes the primary
    {"sensing": (1,)},  # too few
    {"assign": [1, 1]},  # not a permutation of the sensing regions
    {"assign": [1, 5]},
])
def test_allocate_rejects_faulty_strategies(kwargs):
    sit = situation(n=3)
    with pytest.raises(StrategyError):
        allocate(sit, _fake_chosen(**kwargs))


def test_allocate_fake_strategies_hand_value():
    # 12x12, centres (2+4i, 2+4j); primary 0 (2,2), relay UAV 1, sensing regions [4, 8] in that order
    # assigned to UAVs 0, 2 -> UAV 0: region 4 (6,6), UAV 2: region 8 (10,10)
    pos = [[0, 0], [2, 3], [11, 11]]
    sit = situation(n=3, positions=pos, energy=[100.0, 100.0, 100.0])
    a = allocate(sit, _fake_chosen(primary=0, relay=1, sensing=(4, 8)))
    np.testing.assert_array_equal(a.region, [4, 0, 8])
    # hops: (0,0)->(6,6) = 12, (2,3)->(2,2) = 1, (11,11)->(10,10) = 2; UAV 0 cannot pay and flies none
    np.testing.assert_array_equal(a.hops, [0, 1, 2])
    # UAV 0 would need 120 J and has 100 J: dead where it stands, energy untouched;
    # UAV 1: 100 - 10 = 90, UAV 2: 100 - 20 = 80
    np.testing.assert_array_equal(a.alive, [False, True, True])
    np.testing.assert_array_equal(a.cells, [[0, 0], [2, 2], [10, 10]])
    np.testing.assert_allclose(a.energy_after, [100.0, 90.0, 80.0])
    np.testing.assert_array_equal(a.is_relay, [False, True, False])
