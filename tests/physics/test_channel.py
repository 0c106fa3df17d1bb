"""Channel, rates, rate maps and the geometry they stand on (docs/model.md#world, #channel).

Every expected value below is worked out by hand in the comment next to it;
none is recomputed with the function under test.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from uavsim.physics.channel import distance, path_gain, relay_rate, sensing_rate, snr, sum_throughput, time_shares
from uavsim.physics.ratemap import Radio, lane_maps, relay_map, sensing_map
from uavsim import load
from uavsim.physics.topology import Regions, cell_points, default_nodes, ec_priority


# --------------------------------------------------------------------------- distance / path gain

def test_distance_3d():
    # sqrt(3^2 + 4^2 + 12^2) = sqrt(9 + 16 + 144) = sqrt(169) = 13
    assert distance([0, 0, 0], [3, 4, 12]) == pytest.approx(13.0, rel=1e-15)
    # symmetric, and only the difference matters: (1,1,1)-(4,5,13) is the same vector
    assert distance([3, 4, 12], [0, 0, 0]) == pytest.approx(13.0, rel=1e-15)
    assert distance([1, 1, 1], [4, 5, 13]) == pytest.approx(13.0, rel=1e-15)
    # the z coordinate counts: (0,0,0)-(0,0,10) = 10 (a UAV at h=10 straight above a ground node)
    assert distance([0, 0, 0], [0, 0, 10]) == pytest.approx(10.0, rel=1e-15)


def test_distance_broadcasts():
    a = np.array([[0, 0, 0], [1, 2, 2], [6, 0, 8]])
    # |(1,2,2)| = 3, |(6,0,8)| = 10
    np.testing.assert_allclose(distance(a, [0, 0, 0]), [0.0, 3.0, 10.0], rtol=1e-15)
    # every pair of a (3,1,3) and a (1,2,3) array: shape (3,2)
    b = np.array([[0, 0, 0], [0, 0, 1]])
    d = distance(a[:, None, :], b[None, :, :])
    assert d.shape == (3, 2)
    # (1,2,2)-(0,0,1) = (1,2,1) -> sqrt(6); (6,0,8)-(0,0,1) = (6,0,7) -> sqrt(85)
    np.testing.assert_allclose(d, [[0.0, 1.0], [3.0, math.sqrt(6)], [10.0, math.sqrt(85)]], rtol=1e-15)


def test_path_gain_hand_values():
    # |h|^2 = (d * cell_m)^-n: d=13, cell 1 m, n=2 -> 1/169
    assert path_gain(13.0, 1.0, 2.0) == pytest.approx(1 / 169, rel=1e-14)
    # cell 2 m: 26 m -> 1/676
    assert path_gain(13.0, 2.0, 2.0) == pytest.approx(1 / 676, rel=1e-14)
    # n = 4, d = 2 -> 1/16; d = 0.5 (closer than one metre) -> 16
    assert path_gain(2.0, 1.0, 4.0) == pytest.approx(1 / 16, rel=1e-14)
    assert path_gain(0.5, 1.0, 2.0) == pytest.approx(4.0, rel=1e-14)
    # defaults are cell_m = 1, n = 2: d = 10 -> 1/100
    assert path_gain(10.0) == pytest.approx(0.01, rel=1e-14)
    np.testing.assert_allclose(path_gain(np.array([1.0, 2.0, 4.0])), [1.0, 0.25, 0.0625], rtol=1e-14)


@pytest.mark.parametrize("d", [0.0, -1.0, [1.0, 0.0, 2.0], [3.0, -0.5]])
def test_path_gain_rejects_nonpositive_distance(d):
    with pytest.raises(ValueError):
        path_gain(d, 1.0, 2.0)


def test_snr():
    # P_U = 20 mW = 0.02 W, |h|^2 = 1/100, sigma^2 = 1 nW: 0.02 * 0.01 / 1e-9 = 2e5
    assert snr(0.02, 0.01, 1e-9) == pytest.approx(2e5, rel=1e-12)
    # P_PT = 10 mW: 1e5
    assert snr(0.01, 0.01, 1e-9) == pytest.approx(1e5, rel=1e-12)


# --------------------------------------------------------------------------- R_PU

def test_relay_rate_unit_snrs():
    # g1 = g2 = 1: 1/2 log2(1 + 1/(1+1+1)) = 1/2 log2(4/3) = 1/2 * 0.4150375 = 0.20751875
    assert relay_rate(1.0, 1.0) == pytest.approx(0.2075187496, rel=1e-9)


def test_relay_rate_exact_values():
    # g1 = 4, g2 = 15: g1 g2 / (g1 + g2 + 1) = 60 / 20 = 3 -> 1/2 log2(4) = 1
    assert relay_rate(4.0, 15.0) == pytest.approx(1.0, rel=1e-14)
    # symmetric in g1, g2
    assert relay_rate(15.0, 4.0) == pytest.approx(1.0, rel=1e-14)
    # g1 = g2 = 3: 9 / 7 -> 1/2 log2(16/7) = 1/2 (4 - log2 7) = 1/2 (4 - 2.8073549) = 0.5963225
    assert relay_rate(3.0, 3.0) == pytest.approx(0.596322539, rel=1e-9)
    # a dead hop carries nothing: g1 = 0 -> 0
    assert relay_rate(0.0, 1e6) == 0.0
    # broadcasting
    np.testing.assert_allclose(relay_rate(np.array([4.0, 1.0]), np.array([15.0, 1.0])), [1.0, 0.2075187496],
                               rtol=1e-9)


def test_relay_rate_realistic_geometry():
    # PT (0,0,0), relay UAV at (6,0,8), PR (12,0,0):
    #   d1 = sqrt(36 + 64) = 10, d2 = sqrt(36 + 64) = 10, |h|^2 = 1/100 on both hops.
    #   g1 = P_PT |h|^2 / sigma^2 = 10e-3 * 0.01 / 1e-9 = 1e5
    #   g2 = P_U  |h|^2 / sigma^2 = 20e-3 * 0.01 / 1e-9 = 2e5
    #   g1 g2 / (g1 + g2 + 1) = 2e10 / 300001 = 66666.4444...
    #   log2(66667.4444) = 16 + log2(66667.4444 / 65536) = 16 + log2(1.0172644)
    #                    = 16 + 0.0171167 / 0.6931472 = 16.0246948
    #   R_PU = 8.0123474
    pt, uav, pr = np.array([0.0, 0, 0]), np.array([6.0, 0, 8]), np.array([12.0, 0, 0])
    g1 = snr(10e-3, path_gain(distance(pt, uav)), 1e-9)
    g2 = snr(20e-3, path_gain(distance(uav, pr)), 1e-9)
    assert g1 == pytest.approx(1e5, rel=1e-12)
    assert g2 == pytest.approx(2e5, rel=1e-12)
    assert relay_rate(g1, g2) == pytest.approx(8.0123474, rel=1e-7)

    # The same through the rate map (SI conversion of the scenario's mW / nW):
    # a single 13x13 region, UAVs at altitude 8; cell (6, 0) is state 6*13 + 0 = 78.
    radio = Radio.from_scenario(load({"world": {"h_uav": 8.0}}))
    assert radio.h_uav == 8.0
    regions = Regions((13, 13), (1, 1))
    m = relay_map(regions, 0, radio, pt, pr)
    assert m.shape == (169,)
    assert m[78] == pytest.approx(8.0123474, rel=1e-7)
    # fading multiplies |h|^2: fade (0.5, 0.25) -> g1 = 5e4, g2 = 5e4, 2.5e9 / 100001 = 24999.75
    #   1/2 log2(25000.75) = 1/2 (log2 25000 + 3e-5/ln2) = 1/2 (14.6096405 + 0.0000433) = 7.3048419
    mf = relay_map(regions, 0, radio, pt, pr, fade=(0.5, 0.25))
    assert mf[78] == pytest.approx(7.3048419, rel=1e-7)


def test_radio_units_from_scenario():
    r = Radio.from_scenario(load({}))
    # 10 mW, 20 mW, 1 nW in watts; n = 2; 1 m cells; h = 10 cells (docs/model.md#world, #channel)
    assert r.p_pt == pytest.approx(0.01, rel=1e-15)
    assert r.p_uav == pytest.approx(0.02, rel=1e-15)
    assert r.noise == pytest.approx(1e-9, rel=1e-15)
    assert r.exponent == 2.0 and r.cell_m == 1.0 and r.h_uav == 10.0


# --------------------------------------------------------------------------- R_SE and time shares

def test_sensing_rate_hand_values():
    # lambda/2 log2(1 + snr): 0.25/2 * log2(4) = 0.125 * 2 = 0.25
    assert sensing_rate(0.25, 3.0) == pytest.approx(0.25, rel=1e-14)
    # alone on the half-slot (lambda = 1), snr 15: 1/2 * 4 = 2
    assert sensing_rate(1.0, 15.0) == pytest.approx(2.0, rel=1e-14)
    # no share, no rate
    assert sensing_rate(0.0, 1e9) == 0.0
    np.testing.assert_allclose(sensing_rate(np.array([0.5, 0.5]), np.array([1.0, 7.0])), [0.25, 0.75], rtol=1e-14)


def test_time_shares_hand_values():
    # p / sum p: [1, 1, 2] / 4
    np.testing.assert_allclose(time_shares([1.0, 1.0, 2.0]), [0.25, 0.25, 0.5], rtol=1e-15)
    # along the last axis, row by row: [1,3]/4, [2,2]/4
    np.testing.assert_allclose(time_shares([[1.0, 3.0], [2.0, 2.0]]), [[0.25, 0.75], [0.5, 0.5]], rtol=1e-15)
    # a single sensing UAV gets the whole half-slot
    np.testing.assert_allclose(time_shares([0.3]), [1.0], rtol=1e-15)
    # every priority 0: shared equally (documented fallback)
    np.testing.assert_allclose(time_shares([0.0, 0.0, 0.0, 0.0]), [0.25] * 4, rtol=1e-15)


def test_time_shares_sum_to_one_random():
    g = np.random.default_rng(7)
    for _ in range(200):
        k = int(g.integers(1, 9))
        p = g.uniform(0.0, 5.0, k)
        if g.random() < 0.3:
            p[g.integers(0, k)] = 0.0
        lam = time_shares(p)
        assert lam.sum() == pytest.approx(1.0, rel=1e-12)
        assert np.all(lam >= 0)
        # element by element p_i / sum p (sum done by a plain Python loop)
        total = 0.0
        for x in p:
            total += float(x)
        for li, pi in zip(lam, p):
            expect = float(pi) / total if total > 0 else 1.0 / k  # all zero: equal shares
            assert li == pytest.approx(expect, rel=1e-12, abs=1e-300)


def test_sum_throughput():
    # 0.5 + 0.25 + 1.25 = 2.0
    assert sum_throughput(np.array([0.5, 0.25, 1.25])) == pytest.approx(2.0)


# --------------------------------------------------------------------------- geometry used by the maps

def test_regions_geometry_hand_values():
    r = Regions((6, 4), (3, 2))
    assert r.shape == (2, 2) and r.count == 6 and r.states == 4
    # region m = i*My + j, origin (i*R1, j*R2)
    np.testing.assert_array_equal(r.origins(), [[0, 0], [0, 2], [2, 0], [2, 2], [4, 0], [4, 2]])
    # centre (i*R1 + R1//2, j*R2 + R2//2) = origin + (1, 1)
    np.testing.assert_array_equal(r.centres(), [[1, 1], [1, 3], [3, 1], [3, 3], [5, 1], [5, 3]])
    # state s = lx*R2 + ly, so region 3 (origin (2,2)) lists (2,2), (2,3), (3,2), (3,3)
    np.testing.assert_array_equal(r.cells(3), [[2, 2], [2, 3], [3, 2], [3, 3]])
    # (5,0): column 2, row 0 -> 4; (3,3) -> 3; (0,3) -> 1
    np.testing.assert_array_equal(r.region_of(np.array([[5, 0], [3, 3], [0, 3]])), [4, 3, 1])
    # odd sides: 9x6 in 3x2 regions of 3x3, region 0's centre is (1, 1), region 5's is (7, 4)
    r = Regions((9, 6), (3, 2))
    assert r.shape == (3, 3)
    np.testing.assert_array_equal(r.centres()[[0, 5]], [[1, 1], [7, 4]])
    # every cell lies in exactly the region that lists it
    for m in range(r.count):
        np.testing.assert_array_equal(r.region_of(r.cells(m)), np.full(9, m))


def test_default_nodes_and_priority():
    n = default_nodes((27, 27), 10.0)
    # PT (0, L2/2, 0), PR (3 L1/4, L2/2, 0), EC (L1 + 1, L2/2, h)
    np.testing.assert_allclose(n["pt"], [0.0, 13.5, 0.0])
    np.testing.assert_allclose(n["pr"], [20.25, 13.5, 0.0])
    np.testing.assert_allclose(n["ec"], [28.0, 13.5, 10.0])
    regions = Regions((27, 27), (3, 3))
    p = ec_priority(regions, n["ec"], 10.0)
    # region 7 (i=2, j=1): centre (22, 13) at h=10 vs EC (28, 13.5, 10): sqrt(36 + 0.25)
    assert p[7] == pytest.approx(1 / math.sqrt(36.25), rel=1e-12)
    # region 4: centre (13, 13): sqrt(225 + 0.25)
    assert p[4] == pytest.approx(1 / math.sqrt(225.25), rel=1e-12)
    # region 8: centre (22, 22): sqrt(36 + 72.25); region 6: (22, 4): sqrt(36 + 90.25)
    assert p[8] == pytest.approx(1 / math.sqrt(108.25), rel=1e-12)
    assert p[6] == pytest.approx(1 / math.sqrt(126.25), rel=1e-12)
    assert int(np.argmax(p)) == 7
    # primary region: centres nearest PR (20.25, 13.5, 0): (22, 13, 10) -> region 7
    assert int(np.argmin(distance(cell_points(regions.centres(), 10.0), n["pr"]))) == 7


def test_cell_points():
    np.testing.assert_array_equal(cell_points(np.array([[1, 2], [3, 4]]), 7.0), [[1, 2, 7], [3, 4, 7]])


# --------------------------------------------------------------------------- rate maps on a small grid

def _radio(p_pt, p_uav, noise, h):
    return Radio(p_pt=p_pt, p_uav=p_uav, noise=noise, exponent=2.0, cell_m=1.0, h_uav=h)


def test_sensing_map_small_grid():
    # 4x4 grid, 2x2 regions of 2x2 cells; region 3 lists (2,2), (2,3), (3,2), (3,3).
    # UAVs at h=4, EC on the ground at (5, 2, 0), P_U / sigma^2 = 75.
    #   (2,2,4): d^2 = 9 + 0 + 16 = 25 -> snr 3     -> 0.5/2 log2(4)   = 0.5
    #   (2,3,4): d^2 = 9 + 1 + 16 = 26 -> snr 75/26 -> 0.25 log2(101/26)
    #   (3,2,4): d^2 = 4 + 0 + 16 = 20 -> snr 3.75  -> 0.25 log2(4.75)
    #   (3,3,4): d^2 = 4 + 1 + 16 = 21 -> snr 75/21 -> 0.25 log2(96/21)
    regions = Regions((4, 4), (2, 2))
    radio = _radio(1.0, 75.0, 1.0, 4.0)
    m = sensing_map(regions, 3, radio, np.array([5.0, 2.0, 0.0]), share=0.5)
    expect = [0.5, 0.25 * math.log2(101 / 26), 0.25 * math.log2(4.75), 0.25 * math.log2(96 / 21)]
    np.testing.assert_allclose(m, expect, rtol=1e-13)
    # the same region with the whole half-slot doubles every rate
    np.testing.assert_allclose(sensing_map(regions, 3, radio, np.array([5.0, 2.0, 0.0]), share=1.0),
                               2 * np.array(expect), rtol=1e-13)
    # cell_m = 2 quadruples d^2 (n = 2): (2,2,4) -> snr 3/4 -> 0.25 log2(1.75)
    radio2 = Radio(p_pt=1.0, p_uav=75.0, noise=1.0, exponent=2.0, cell_m=2.0, h_uav=4.0)
    m2 = sensing_map(regions, 3, radio2, np.array([5.0, 2.0, 0.0]), share=0.5)
    assert m2[0] == pytest.approx(0.25 * math.log2(1.75), rel=1e-13)


def test_relay_map_small_grid():
    # 4x4 grid, region 0 lists (0,0), (0,1), (1,0), (1,1); UAVs at h=4.
    # PT (-3, 0, 0), PR (0, 0, 0); P_PT / sigma^2 = 25, P_U / sigma^2 = 32.
    #   (0,0,4): d1^2 = 9 + 16 = 25 -> g1 = 1;  d2^2 = 16 -> g2 = 2
    #            g1 g2 / (g1+g2+1) = 2/4 -> 0.5 log2(1.5)
    #   (0,1,4): d1^2 = 9 + 1 + 16 = 26 -> g1 = 25/26; d2^2 = 17 -> g2 = 32/17
    #   (1,0,4): d1^2 = 16 + 16 = 32 -> g1 = 25/32;    d2^2 = 17 -> g2 = 32/17
    #   (1,1,4): d1^2 = 16 + 1 + 16 = 33 -> g1 = 25/33; d2^2 = 18 -> g2 = 16/9
    def af(g1, g2):
        return 0.5 * math.log2(1 + g1 * g2 / (g1 + g2 + 1))

    regions = Regions((4, 4), (2, 2))
    radio = _radio(25.0, 32.0, 1.0, 4.0)
    m = relay_map(regions, 0, radio, np.array([-3.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0]))
    assert m[0] == pytest.approx(0.5 * math.log2(1.5), rel=1e-13)
    np.testing.assert_allclose(m, [0.5 * math.log2(1.5), af(25 / 26, 32 / 17), af(25 / 32, 32 / 17),
                                   af(25 / 33, 16 / 9)], rtol=1e-13)


def test_lane_maps_roles_and_shares():
    # 4 regions with priorities 1, 2, 3, 4; UAV 0 relays in region 0, UAVs 1, 2, 3 sense in
    # regions 1, 3, 2 with priorities 2, 4, 3 -> shares 2/9, 4/9, 3/9.
    regions = Regions((4, 4), (2, 2))
    radio = _radio(25.0, 32.0, 1.0, 4.0)
    nodes = {"pt": np.array([-3.0, 0, 0]), "pr": np.array([0.0, 0, 0]), "ec": np.array([5.0, 2, 0])}
    region = np.array([0, 1, 3, 2])
    radio = _radio(25.0, 75.0, 1.0, 4.0)
    maps = lane_maps(regions, radio, nodes, [1.0, 2.0, 3.0, 4.0], region, 0, (1.0, 1.0))
    assert maps.shape == (4, 4)
    np.testing.assert_allclose(maps[0], relay_map(regions, 0, radio, nodes["pt"], nodes["pr"]), rtol=1e-14)
    for u, share in ((1, 2 / 9), (2, 4 / 9), (3, 3 / 9)):
        np.testing.assert_allclose(maps[u], sensing_map(regions, int(region[u]), radio, nodes["ec"], share),
                                   rtol=1e-13)
    # region 3 (UAV 2) against the hand values of test_sensing_map_small_grid (share 0.5 there):
    # (2,2,4): snr 75/25 = 3 -> 4/9 / 2 * log2(4) = 4/9
    assert maps[2, 0] == pytest.approx(4 / 9, rel=1e-13)
    # the relay need not be UAV 0: relay 2 in region 3; UAVs 0, 1, 3 sense regions 0, 1, 2
    # with priorities 1, 2, 3 -> shares 1/6, 2/6, 3/6.
    maps = lane_maps(regions, radio, nodes, [1.0, 2.0, 3.0, 4.0], np.array([0, 1, 3, 2]), 2, (1.0, 1.0))
    np.testing.assert_allclose(maps[2], relay_map(regions, 3, radio, nodes["pt"], nodes["pr"]), rtol=1e-14)
    # UAV 3 in region 2 (origin (2,0)), share 1/2: cell (2,0,4) vs EC (5,2,0): d^2 = 9+4+16 = 29
    #   -> 1/2 / 2 * log2(1 + 75/29)
    maps = lane_maps(regions, radio, nodes, [1.0, 2.0, 3.0, 4.0], np.array([0, 1, 3, 2]), 2, (1.0, 1.0))
    assert maps[3, 0] == pytest.approx(0.25 * math.log2(1 + 75 / 29), rel=1e-13)


# --------------------------------------------------------------------------- monotonicity

def test_sensing_rate_decreases_with_distance_to_ec():
    radio = Radio.from_scenario(load({}))
    ec = np.array([28.0, 13.5, 10.0])
    d = np.linspace(0.5, 500.0, 400)
    rates = sensing_rate(0.3, snr(radio.p_uav, path_gain(d, radio.cell_m, radio.exponent), radio.noise))
    assert np.all(np.diff(rates) < 0)
    # on the default 27x27 grid: in every region, a cell farther from the EC never has the higher rate,
    # and equidistant cells have equal rates
    regions = Regions((27, 27), (3, 3))
    for m in range(regions.count):
        rm = sensing_map(regions, m, radio, ec, share=0.2)
        dist = distance(cell_points(regions.cells(m), radio.h_uav), ec)
        for a, b in itertools.combinations(range(len(rm)), 2):
            if dist[a] < dist[b] - 1e-12:
                assert rm[a] > rm[b]
            elif abs(dist[a] - dist[b]) <= 1e-12:
                assert rm[a] == pytest.approx(rm[b], rel=1e-12)
