"""The authors' sensing rate, ``radio.sensing_link = "two-hop"`` (docs/model.md#channel).

Their code (csi.get_csi, lines 128-155; utility_general.singleutil, lines 48-51; location_gen.location,
lines 38-44): for every UAV but the relay, ``h = (1 + 1j) / d^2`` on source -> UAV and UAV -> EC,
``fraction = P_s P_f |h_S|^2 |h_F|^2 / (1 + P_s |h_S|^2 + P_f |h_F|^2)`` with ``P_s = 20``
(Power_source), ``P_f = 10`` (Power_fusion), unit noise, and the rate ``0.5 log2(1 + fraction)``;
the source node at (-5, L/2, 10), the EC at (L + 1, L/2, 10). The profile folds their factor 2 and
their unit noise into the powers: 40 mW and 20 mW over 1 mW of noise.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from uavsim.cli import main
from uavsim.physics.channel import two_hop_sensing_rate
from uavsim.physics.ratemap import Radio, RateModel, lane_maps
from uavsim.physics.topology import Regions, default_nodes
from uavsim import load
from uavsim.scenario.schema import deep_update

TWO_HOP = ["--set", "radio.sensing_link=two-hop", "--set", "radio.p_source_mw=40", "--set", "radio.p_uav_ec_mw=20"]
AUTHORS_RADIO = {"radio": {"fading": "none", "path_loss_exponent": 4.0, "p_pt_mw": 20.0, "p_uav_mw": 40.0,
                           "noise_nw": 1e6, "sensing_link": "two-hop", "p_source_mw": 40.0, "p_uav_ec_mw": 20.0}}


def their_rate(x, y, size):
    """Their sensing rate at cell (x, y) of a size x size grid, as their code computes it (complex h)."""
    s, f, u = (-5.0, size / 2, 10.0), (size + size / size, size / 2, 10.0), (x, y, 10.0)
    h_s = (1 + 1j) / math.dist(s, u) ** 2
    h_f = (1 + 1j) / math.dist(u, f) ** 2
    frac = 20 * 10 * abs(h_s) ** 2 * abs(h_f) ** 2 / (1 + 20 * abs(h_s) ** 2 + 10 * abs(h_f) ** 2)
    return 0.5 * math.log2(1 + frac)


def scenario(grid=27, **extra):
    return load(deep_update({"world": {"grid": [grid, grid]}, **AUTHORS_RADIO}, extra))


def test_their_rate_at_one_cell_worked_by_hand():
    # Cell (3, 4) of 27 x 27: d_S^2 = 8^2 + 9.5^2 = 154.25, d_F^2 = 25^2 + 9.5^2 = 715.25;
    # |h_S|^2 = 2 / 154.25^2 = 8.40581e-5, |h_F|^2 = 2 / 715.25^2 = 3.90944e-6;
    # fraction = 200 * 8.40581e-5 * 3.90944e-6 / (1 + 1.68116e-3 + 3.90944e-5) = 6.57240e-8 / 1.00172 = 6.56111e-8;
    # rate = 0.5 * log2(1 + 6.56111e-8) = 0.5 * 6.56111e-8 / ln 2 = 4.73284e-8.
    assert their_rate(3, 4, 27) == pytest.approx(4.73284e-8, rel=1e-5)
    g_s, g_e = 40.0 / 154.25 ** 2, 20.0 / 715.25 ** 2  # the profile's SNRs: 40 mW and 20 mW, d^-4, 1 mW noise
    assert two_hop_sensing_rate(g_s, g_e) == pytest.approx(4.73284e-8, rel=1e-5)


def test_the_rate_model_equals_their_formula_at_every_cell_of_the_grid():
    for grid in (27, 81):
        radio = Radio.from_scenario(scenario(grid))
        assert radio.source == (-5.0, grid / 2, 10.0)
        nodes = default_nodes((grid, grid), 10.0)
        cells = np.array([(x, y) for x in range(grid) for y in range(grid)])
        got = RateModel(radio, nodes["pt"], nodes["pr"], nodes["ec"]).sensing_rate(cells, share=0.25)
        want = np.array([their_rate(x, y, grid) for x, y in cells])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


def test_the_rate_maps_carry_it_and_take_no_time_share():
    s = scenario(27)
    radio, regions, nodes = Radio.from_scenario(s), Regions((27, 27), (3, 3)), default_nodes((27, 27), 10.0)
    region, relay = np.array([4, 8, 2, 5, 7]), 0
    a = lane_maps(regions, radio, nodes, np.ones(9), region, relay, (1.0, 1.0))
    b = lane_maps(regions, radio, nodes, np.arange(1.0, 10.0), region, relay, (1.0, 1.0))  # other shares
    np.testing.assert_array_equal(a, b)
    for u in range(1, 5):
        cells = regions.cells(int(region[u]))
        np.testing.assert_allclose(a[u], [their_rate(x, y, 27) for x, y in cells], rtol=1e-12, atol=0)


def test_direct_is_the_model_and_p_uav_ec_defaults_to_p_uav():
    s = load({"world": {"grid": [27, 27]}})
    radio, regions, nodes = Radio.from_scenario(s), Regions((27, 27), (3, 3)), default_nodes((27, 27), 10.0)
    same = Radio.from_scenario(load({"world": {"grid": [27, 27]}, "radio": {"p_uav_ec_mw": s.radio.p_uav_mw}}))
    region = np.array([4, 8, 2, 5, 7])
    maps = lane_maps(regions, radio, nodes, np.ones(9), region, 0, (1.0, 1.0))
    np.testing.assert_array_equal(maps, lane_maps(regions, same, nodes, np.ones(9), region, 0, (1.0, 1.0)))
    # eq:R_SE by hand at cell (26, 26) of region 8, EC at (28, 13.5, 10): d^2 = 2^2 + 12.5^2 = 160.25 cells^2,
    # SNR = 20 mW * 160.25^-1 / 1 nW, share 1/4 of four equal priorities.
    cell = int(np.flatnonzero((regions.cells(8) == (26, 26)).all(axis=1))[0])
    snr = 20e-3 / 160.25 / 1e-9
    assert maps[1, cell] == pytest.approx(0.125 * math.log2(1 + snr), rel=1e-12)


def test_a_run_sends_their_rate_from_every_sensing_cell(tmp_path):
    out = tmp_path / "o"
    args = ["run", "--runs", "2", "--episodes", "2", "--steps", "40", "--grid", "27", "--quiet",
            "--set", "radio.fading=none", "--set", "radio.path_loss_exponent=4", "--set", "radio.noise_nw=1e6",
            *TWO_HOP]
    assert main([*args, "--out", str(out), "--trace"]) == 0
    n = 0
    with open(out / "trace.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            if row["role"] == "sensing" and row["sent"] == "1":
                assert float(row["rate"]) == pytest.approx(their_rate(int(row["x"]), int(row["y"]), 27), rel=1e-12)
                n += 1
    assert n == 2 * 2 * 40 * 4
    fast = tmp_path / "fast"  # the compiled (fused) path: the same episodes, byte for byte
    assert main([*args, "--out", str(fast)]) == 0
    assert (fast / "episodes.csv").read_bytes() == (out / "episodes.csv").read_bytes()


def test_bad_sensing_keys_are_refused_in_one_line(tmp_path, capsys):
    assert main(["validate", "--set", "radio.sensing_link=three-hop"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavsim: error: ") and "radio.sensing_link: must be one of 'direct', 'two-hop'" in err
    assert "\n" not in err
    assert main(["validate", "--set", "radio.source=[3, 4, 10]"]) == 2
    err = capsys.readouterr().err.strip()
    assert "radio.source: a node at [3, 4, 10] is exactly at the UAV cell (3, 4)" in err and "\n" not in err
