"""``bipartite`` on candidate lists gives exactly what the dense solve gives.

The dense solve (``dense_canonical``: one assignment solve, a dual, the lowest-index walk on the
tight edges) is itself checked against a k^2-solve reference in
tests/plugins/test_bipartite_canonical.py. Here the candidate-list solver (``SPARSE_FROM`` lowered so that
it runs on small fleets) must give the same matching on tie-rich instances, on instances whose
optimum needs pairs far beyond the first candidates, and the same bytes for whole dynamic runs
whose UAVs fail and join.
"""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples
from uavsim import AllocationWeights
from uavsim.cli import main
from uavsim_plugins import allocation
from uavsim_plugins.allocation import bipartite, dense_canonical
from uavsim_plugins.matching import canonical_matching


def _both(weights: AllocationWeights, regions) -> tuple[list[int], list[int]]:
    uavs = np.arange(len(weights))
    with mock.patch.object(allocation, "SPARSE_FROM", 1):
        assert allocation._hops_decide(weights)  # the candidate lists really run
        sparse = bipartite(None, uavs, regions, weights)
    dense = bipartite(None, uavs, regions, np.asarray(weights))
    return sparse, dense


@st.composite
def tied_fleets(draw):
    """The emergency centre's weights on a tiny grid: UAVs stacked on few cells, few energy levels,
    integer hops: many matchings share the optimal total."""
    k = draw(st.integers(1, 30))
    side = draw(st.integers(1, 8))
    cell = st.tuples(st.integers(0, side - 1), st.integers(0, side - 1))
    uav_cells = draw(st.lists(cell, min_size=k, max_size=k))
    region_cells = draw(st.lists(st.tuples(st.integers(0, 3 * side), st.integers(0, 3 * side)),
                                 min_size=k, max_size=k, unique=True))
    energy = draw(st.lists(st.sampled_from([4000.0, 4500.0, 4321.123456789, 5000.0 / 3.0]), min_size=k, max_size=k))
    psi = draw(st.sampled_from([10.0, 1.0, 7.3, 0.1]))
    regions = draw(st.permutations(range(3 * k)))[:k]
    return AllocationWeights(energy, uav_cells, region_cells, psi), np.array(regions)


@settings(max_examples=examples(250), deadline=None)
@given(tied_fleets())
def test_candidate_lists_give_the_dense_matching_on_tied_instances(case):
    weights, regions = case
    sparse, dense = _both(weights, regions)
    assert sparse == dense


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["uniform", "corner", "line"]))
def test_candidate_lists_give_the_dense_matching_where_the_optimum_flies_far(seed, layout):
    # 400 UAVs to a 20 x 20 lattice of region centres: spread over the grid, or crowded into a corner or
    # onto one row (then most optimal pairs lie far beyond each UAV's 32 nearest regions).
    g = np.random.default_rng(seed)
    k = 400
    lattice = np.array([(10 * a + 5, 10 * b + 5) for a in range(21) for b in range(21)])
    region_cells = lattice[g.permutation(len(lattice))[:k]]
    if layout == "uniform":
        uav_cells = g.integers(0, 210, (k, 2))
    elif layout == "corner":
        uav_cells = g.integers(0, 30, (k, 2))
    else:
        uav_cells = np.stack([g.integers(0, 210, k), np.full(k, 100)], axis=1)
    weights = AllocationWeights(g.uniform(4000, 5000, k).round(g.integers(0, 3)), uav_cells, region_cells, 10.0)
    sparse, dense = _both(weights, g.permutation(5 * k)[:k])
    assert sparse == dense


def test_canonical_matching_is_the_lowest_index_minimum_of_total_hops():
    # Four UAVs on one cell, four regions at hops 1, 1, 1, 3: every matching costs 6 hops, so the lowest
    # index rule gives UAV i column i; moving the far region changes nothing in the rule.
    uavs = [(5, 5)] * 4
    regions = [(5, 6), (6, 5), (4, 5), (8, 5)]
    assert canonical_matching(uavs, regions).tolist() == [0, 1, 2, 3]
    # Two UAVs, two regions: (0 -> 1, 1 -> 0) costs 2 hops, the other way 8: the optimum wins over the index.
    assert canonical_matching([(0, 0), (4, 0)], [(4, 1), (0, 1)]).tolist() == [1, 0]


def test_the_weights_are_the_dense_matrix_of_residual_energies():
    g = np.random.default_rng(5)
    energy, cells, centres = g.uniform(0, 5000, 7), g.integers(0, 50, (7, 2)), g.integers(0, 50, (7, 2))
    w = AllocationWeights(energy, cells, centres, 7.3)
    hops = np.abs(cells[:, None, :] - centres[None, :, :]).sum(axis=2)
    dense = energy[:, None] - hops.astype(float) * 7.3
    assert np.array_equal(np.asarray(w), dense) and np.array_equal(np.array(w, dtype=float), dense)
    assert w.shape == (7, 7) and w[2, 3] == dense[2, 3] and np.array_equal(w[1], dense[1])
    assert np.array_equal(w.pairs([0, 6], [3, 1]), dense[[0, 6], [3, 1]])
    mine = np.asarray(w)
    mine[0, 0] = 0.0  # a strategy owns the matrix it asked for
    assert np.asarray(w)[0, 0] == dense[0, 0]


DYNAMIC = """
name = "failures-and-joins"
seed = 3
mode = 0
runs = 2
episodes = 5
steps = 12

[world]
grid = 80
regions = 64

[uav]
count = 60

[dynamics]
tau = 0.0

[[events]]
kind = "uav_failure"
time = 14
uav = "relay"

[[events]]
kind = "uav_failure"
rate = 0.05
uav = "random"

[[events]]
kind = "uav_join"
time = 30

[[events]]
kind = "uav_join"
time = 40
cell = [3, 77]
energy = 4500.0
"""


def test_whole_dynamic_runs_are_byte_identical_with_either_solver(tmp_path):
    # Re-allocations after failures and joins: UAVs inside their regions, fewer UAVs than regions,
    # newcomers at their own cells. The candidate lists from 1 UAV on, against the dense solve always.
    scenario = tmp_path / "dynamic.toml"
    scenario.write_text(DYNAMIC)
    outs = {}
    for name, start in (("sparse", 1), ("dense", 10**9)):
        with mock.patch.object(allocation, "SPARSE_FROM", start):
            assert main(["run", str(scenario), "--out", str(tmp_path / name), "--quiet"]) == 0
        outs[name] = tmp_path / name
    allocations = (outs["dense"] / "allocations.csv").read_text().splitlines()
    assert len({line.split(",")[1] for line in allocations[1:]}) > 2  # re-allocated several times
    for file in ("episodes.csv", "allocations.csv", "events.csv"):
        assert (outs["sparse"] / file).read_bytes() == (outs["dense"] / file).read_bytes(), file
    assert Path(outs["sparse"] / "manifest.json").is_file()
