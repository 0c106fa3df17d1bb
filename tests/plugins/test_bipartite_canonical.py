"""``bipartite`` in one assignment solve gives the canonical optimum that a k^2-solve reference defines.

``reference_bipartite`` is the canonical optimum computed the plain way: it fixes UAV after UAV to
the lowest region id that still allows the optimum, re-solving the assignment for every (UAV, region)
it tries.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from conftest import examples
from uavsim_plugins.allocation import bipartite


def _optimum(weight: np.ndarray) -> float:
    """Largest total weight of a perfect matching of the square matrix ``weight``."""
    if weight.size == 0:
        return 0.0
    rows, cols = linear_sum_assignment(weight, maximize=True)
    return float(weight[rows, cols].sum())


def reference_bipartite(sit, uavs, regions, weight) -> list[int]:
    k = len(uavs)
    if k == 0:  # a lone relay: nothing to match
        return []
    w = np.asarray(weight, dtype=float)
    g = nx.Graph()
    g.add_nodes_from(range(k), bipartite=0)
    g.add_nodes_from(range(k, 2 * k), bipartite=1)
    g.add_weighted_edges_from((i, k + j, -float(w[i, j])) for i in range(k) for j in range(k))
    match = nx.bipartite.minimum_weight_full_matching(g, top_nodes=range(k), weight="weight")
    best = float(sum(w[i, match[i] - k] for i in range(k)))
    tol = 1e-9 * max(1.0, float(np.abs(w).max()) * k) if k else 0.0
    # Canonical optimum: fix UAV after UAV to the lowest region id that still allows the optimum.
    rows, cols = list(range(k)), list(range(k))
    out = [None] * k
    for i in range(k):
        for j in sorted(cols, key=lambda c: int(regions[c])):
            rest_rows = [r for r in rows if r != i]
            rest_cols = [c for c in cols if c != j]
            if w[i, j] + _optimum(w[np.ix_(rest_rows, rest_cols)]) >= best - tol:
                out[i] = int(regions[j])
                rows.remove(i)
                cols.remove(j)
                best -= w[i, j]
                break
    return out


@st.composite
def tied_instances(draw):
    """E_i - hops * Psi as the emergency centre builds it, on a small grid: integer hops, few distinct
    energies and cells, so that many matchings share the optimal total."""
    k = draw(st.integers(1, 7))
    side = draw(st.integers(1, 6))
    cell = st.tuples(st.integers(0, side - 1), st.integers(0, side - 1))
    uav_cells = np.array(draw(st.lists(cell, min_size=k, max_size=k)))
    region_cells = np.array(draw(st.lists(cell, min_size=k, max_size=k)))
    levels = draw(st.lists(st.sampled_from([4000.0, 4500.0, 4321.123456789, 5000.0 / 3.0]), min_size=k, max_size=k))
    energy = np.array(levels)
    psi = draw(st.sampled_from([10.0, 1.0, 0.1, 7.3, 0.0]))
    hops = np.abs(uav_cells[:, None, :] - region_cells[None, :, :]).sum(axis=2)
    weight = energy[:, None] - hops * psi
    regions = np.array(draw(st.permutations(range(3 * k)))[:k])
    return np.arange(k), regions, weight


@settings(max_examples=examples(400), deadline=None)
@given(tied_instances())
def test_bipartite_equals_the_reference_on_tied_instances(case):
    uavs, regions, weight = case
    assert bipartite(None, uavs, regions, weight) == reference_bipartite(None, uavs, regions, weight)


@settings(max_examples=examples(150), deadline=None)
@given(st.integers(1, 8), st.integers(0, 2**32 - 1), st.sampled_from([0, 1, 3, 1000]))
def test_bipartite_equals_the_reference_on_integer_weights(k, seed, spread):
    # Integer weights from a tiny range: ties everywhere (spread 0: every matching is optimal).
    g = np.random.default_rng(seed)
    weight = g.integers(0, spread + 1, (k, k)).astype(float) * 10.0 + 4000.0
    regions = g.permutation(20)[:k]
    assert bipartite(None, np.arange(k), regions, weight) == reference_bipartite(None, np.arange(k), regions, weight)


def test_bipartite_at_scale_is_optimal_and_canonical():
    # 300 UAVs all starting from one cell: every matching has the same total, so the canonical one
    # gives the i-th UAV the i-th lowest region id; and a random instance is optimal.
    k = 300
    regions = np.random.default_rng(1).permutation(1000)[:k]
    got = bipartite(None, np.arange(k), regions, np.full((k, k), 4500.0))
    assert got == sorted(int(r) for r in regions)
    g = np.random.default_rng(2)
    hops = g.integers(0, 40, (k, k))
    weight = g.uniform(4000, 5000, k)[:, None] - hops * 10.0
    got = bipartite(None, np.arange(k), regions, weight)
    col = {int(r): j for j, r in enumerate(regions)}
    rows, cols = linear_sum_assignment(weight, maximize=True)
    assert sum(weight[i, col[r]] for i, r in enumerate(got)) == pytest.approx(weight[rows, cols].sum(), rel=1e-12)


def reference_preference(sit, uavs, regions, weight) -> list[int]:
    """``preference`` the plain way (Python sorts and a list as the queue), the reference of the fast one."""
    k = len(uavs)
    energy = np.asarray(sit.energy)[np.asarray(uavs)]
    ids = np.asarray(regions)
    prefs = [sorted(range(k), key=lambda j: (-weight[i, j], int(ids[j]))) for i in range(k)]

    def better(i, j, r):  # does region r prefer UAV i to UAV j?
        return (weight[i, r], energy[i], -i) > (weight[j, r], energy[j], -j)

    holder = [None] * k
    nxt = [0] * k
    free = list(range(k))
    while free:
        i = free.pop(0)
        r = prefs[i][nxt[i]]
        nxt[i] += 1
        j = holder[r]
        if j is None:
            holder[r] = i
        elif better(i, j, r):
            holder[r] = i
            free.append(j)
        else:
            free.append(i)
    out = [None] * k
    for r, i in enumerate(holder):
        out[i] = int(regions[r])
    return out


@settings(max_examples=examples(300), deadline=None)
@given(tied_instances())
def test_preference_equals_the_reference_on_tied_instances(case):
    from types import SimpleNamespace

    from uavsim_plugins.allocation import preference

    uavs, regions, weight = case
    sit = SimpleNamespace(energy=weight.max(axis=1).round(-2))  # equal energies too: the second tie-break
    assert preference(sit, uavs, regions, weight) == reference_preference(sit, uavs, regions, weight)


@st.composite
def centre_weights(draw):
    """The emergency centre's weights (:class:`AllocationWeights`) on a small grid, so that many regions
    tie for a UAV, and a preference-list prefix length from 1 (a refill at every proposal) up."""
    from uavsim import AllocationWeights

    k = draw(st.integers(1, 40))
    side = draw(st.integers(1, 8))
    g = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    energy = g.choice([4000.0, 4500.0, 4321.123456789, 5000.0 / 3.0], k)
    psi = draw(st.sampled_from([10.0, 1.0, 7.3, 0.0]))
    weight = AllocationWeights(energy, g.integers(0, side, (k, 2)), g.integers(0, side, (k, 2)), psi)
    regions = g.permutation(3 * k)[:k]
    return regions, weight, draw(st.sampled_from([1, 2, 3, 5, 32]))


@settings(max_examples=examples(300), deadline=None)
@given(centre_weights())
def test_preference_built_a_prefix_at_a_time_equals_the_full_sort(case):
    """Preference lists built lazily (a prefix per UAV, refilled when used up; rows from the weights'
    parts, never the k x k matrix) give the matching of the full sort, from the matrix or the parts."""
    from types import SimpleNamespace

    import uavsim_plugins.allocation as allocation

    regions, weight, chunk = case
    k = len(regions)
    matrix = np.asarray(weight)
    sit = SimpleNamespace(energy=weight.energy)
    want = reference_preference(sit, np.arange(k), regions, matrix)
    saved = allocation.PREFERENCE_CHUNK
    try:
        allocation.PREFERENCE_CHUNK = chunk
        assert allocation.preference(sit, np.arange(k), regions, weight) == want
        assert allocation.preference(sit, np.arange(k), regions, matrix) == want
        assert weight._matrix is None  # the lazy path read rows from the parts, not the cached matrix
    finally:
        allocation.PREFERENCE_CHUNK = saved


def test_preference_reads_rows_not_the_matrix_from_the_centres_weights(monkeypatch):
    """At k = 600 the matrix is never built: ``AllocationWeights.matrix`` is not called."""
    from types import SimpleNamespace

    import uavsim_plugins.allocation as allocation
    from uavsim import AllocationWeights

    g = np.random.default_rng(7)
    k = 600
    weight = AllocationWeights(g.uniform(3000, 5000, k), g.integers(0, 60, (k, 2)), g.integers(0, 60, (k, 2)), 5.0)
    sit = SimpleNamespace(energy=weight.energy)
    want = reference_preference(sit, np.arange(k), np.arange(k), np.asarray(weight))

    def refuse(self):
        raise AssertionError("the k x k matrix was built")

    monkeypatch.setattr(AllocationWeights, "matrix", refuse)
    assert allocation.preference(sit, np.arange(k), np.arange(k), weight) == want
