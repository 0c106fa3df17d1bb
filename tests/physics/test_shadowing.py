"""Terrain shadowing (docs/model.md#shadowing): the field's statistics, its seed, and what it does to the rates."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from uavsim import load
from uavsim.physics.ratemap import Radio, RateModel, lane_maps
from uavsim.physics.shadowing import shadowing_db, shadowing_gain
from uavsim.physics.topology import Regions, default_nodes, local_cells

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_no_shadowing_is_no_field():
    assert shadowing_gain((27, 27), 0.0, 2.0, 5) is None
    assert Radio.from_scenario(load({})).shadow is None


@pytest.mark.parametrize("grid,sigma,corr", [((27, 27), 8.0, 1.5), ((81, 81), 3.0, 0.0), ((5, 40), 12.0, 4.0)])
def test_field_has_the_asked_mean_and_spread(grid, sigma, corr):
    s = shadowing_db(grid, sigma, corr, seed=7)
    assert s.shape == grid
    assert abs(s.mean()) < 1e-12
    assert s.std() == pytest.approx(sigma, rel=1e-12)


def test_two_cells_are_plus_and_minus_sigma():
    # Two independent cells, centred and scaled to a spread of 10 dB: one is +10 dB and the other -10 dB, so
    # their gains are exactly 10 and 0.1 (which is which depends on the draw).
    gain = shadowing_gain((1, 2), 10.0, 0.0, seed=3)
    assert sorted(gain.ravel()) == pytest.approx([0.1, 10.0], rel=1e-12)


def test_correlation_length():
    # White noise smoothed by a Gaussian kernel of standard deviation l has a Gaussian autocorrelation of
    # standard deviation l*sqrt(2): rho(1 cell) = exp(-1 / (4 l^2)) = exp(-1/16) = 0.9394 for l = 2.
    s = shadowing_db((400, 400), 6.0, 2.0, seed=11)
    rho = np.corrcoef(s[:-1].ravel(), s[1:].ravel())[0, 1]
    assert rho == pytest.approx(math.exp(-1 / 16), abs=0.02)
    white = shadowing_db((400, 400), 6.0, 0.0, seed=11)
    assert abs(np.corrcoef(white[:-1].ravel(), white[1:].ravel())[0, 1]) < 0.02


def test_the_terrain_has_its_own_seed():
    """The field depends on radio.shadowing_seed only: every scenario seed flies over the same terrain."""
    a = Radio.from_scenario(load({"seed": 1, "radio": {"shadowing_db": 8.0}})).shadow
    b = Radio.from_scenario(load({"seed": 99, "radio": {"shadowing_db": 8.0}})).shadow
    c = Radio.from_scenario(load({"seed": 1, "radio": {"shadowing_db": 8.0, "shadowing_seed": 1}})).shadow
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_a_shadowed_cell_is_free_space_with_the_gain_on_every_link():
    # A UAV over a cell of gain G has every |h|^2 times G: its sensing rate is the free-space one with P_U * G,
    # and its relay SNRs are the free-space ones times G, on both links.
    s = load({"radio": {"shadowing_db": 8.0, "shadowing_cells": 1.5}})
    shadowed = Radio.from_scenario(s)
    nodes = default_nodes((27, 27), 10.0)
    cells = np.array([[3, 4], [20, 11], [26, 0]])
    gain = shadowed.shadow[cells[:, 0], cells[:, 1]]
    free = Radio.from_scenario(load({}))
    sh = RateModel(shadowed, nodes["pt"], nodes["pr"], nodes["ec"])
    fr = RateModel(free, nodes["pt"], nodes["pr"], nodes["ec"])
    g1, g2 = sh.relay_snrs(cells)
    f1, f2 = fr.relay_snrs(cells)
    np.testing.assert_allclose(g1, f1 * gain, rtol=1e-13)
    np.testing.assert_allclose(g2, f2 * gain, rtol=1e-13)
    for k, cell in enumerate(cells):
        boosted = Radio.from_scenario(load({"radio": {"p_uav_mw": 20.0 * gain[k]}}))
        want = RateModel(boosted, nodes["pt"], nodes["pr"], nodes["ec"]).sensing_rate(cell[None], share=0.3)
        assert sh.sensing_rate(cell[None], share=0.3) == pytest.approx(want, rel=1e-13)


def test_two_hop_link_is_shadowed_on_both_hops():
    base = {"sensing_link": "two-hop", "p_source_mw": 40.0}
    s = load({"radio": {**base, "shadowing_db": 6.0}})
    radio = Radio.from_scenario(s)
    nodes = default_nodes((27, 27), 10.0)
    cell = np.array([[5, 17]])
    g = float(radio.shadow[5, 17])
    boosted = Radio.from_scenario(load({"radio": {**base, "p_source_mw": 40.0 * g, "p_uav_mw": 20.0 * g}}))
    got = RateModel(radio, nodes["pt"], nodes["pr"], nodes["ec"]).sensing_rate(cell)
    want = RateModel(boosted, nodes["pt"], nodes["pr"], nodes["ec"]).sensing_rate(cell)
    assert got == pytest.approx(want, rel=1e-13)


def _false_summits(rate_map: np.ndarray, shape) -> int:
    """Cells of a region's map no 4-neighbour of which is higher, below the map's maximum: where the hill-climb
    stops short of the best cell."""
    r1, r2 = shape
    grid = rate_map.reshape(r1, r2)
    padded = np.pad(grid, 1, constant_values=-np.inf)
    neighbours = np.stack([padded[2:, 1:-1], padded[:-2, 1:-1], padded[1:-1, 2:], padded[1:-1, :-2]])
    return int(((grid >= neighbours.max(axis=0)) & (grid < grid.max() * (1 - 1e-9))).sum())


def test_urban_task_has_false_summits_where_free_space_has_none():
    """The model page's claim about the benchmark's urban-mission terrain, region by region."""
    s = load(SCENARIOS / "benchmark-urban-mission.toml")
    regions = Regions(tuple(s.world.grid), tuple(s.world.regions))
    nodes = default_nodes(tuple(s.world.grid), s.world.h_uav)
    priority = np.ones(regions.count)
    count = regions.count
    region, relay = np.arange(count), 0
    shadowed = lane_maps(regions, Radio.from_scenario(s), nodes, priority, region, relay, (1.0, 1.0))
    free = lane_maps(regions, Radio.from_scenario(load({"world": {"grid": 27, "regions": 9}})), nodes, priority,
                     region, relay, (1.0, 1.0))
    assert local_cells(regions.shape).shape == (81, 2)
    assert [_false_summits(m, regions.shape) for m in free] == [0] * count
    summits = [_false_summits(m, regions.shape) for m in shadowed]
    assert min(summits) >= 1 and np.mean(summits) >= 2, summits


def test_a_kernel_wider_than_the_grid_is_cut_at_the_grid():
    """The longest correlation a scenario may ask for on a small grid: cut at the grid's side, so it is made at
    once, and still has the asked spread."""
    s = shadowing_db((27, 27), 8.0, 1000.0, seed=2)
    assert s.std() == pytest.approx(8.0, rel=1e-12) and abs(s.mean()) < 1e-12


def test_the_memory_budget_counts_the_field_only_when_there_is_one():
    from uavsim.scenario.budget import SHADOWING_CELL_BYTES, estimate

    part = "shadowing field (cells)"
    assert estimate(load({"world": {"grid": 90, "regions": 9}}))["parts"][part] == 0
    shadowed = load({"world": {"grid": 90, "regions": 9}, "radio": {"shadowing_db": 6.0}})
    assert estimate(shadowed)["parts"][part] == 90 * 90 * SHADOWING_CELL_BYTES
