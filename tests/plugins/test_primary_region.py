"""The emergency centre's rate model and the primary region ``best-throughput``
(docs/model.md#primary-region).

The throughput the tests compare against is computed here by hand, from
docs/model.md#channel and #primary-region, with plain ``math``: none of the
project's channel or rate functions is used for the expected values.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from uavsim.engine.batch import Batch, build_world
from uavsim.plugin.registry import choose
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.physics.ratemap import Radio, RateModel, relay_map, sensing_map
from uavsim.io.results import Results
from uavsim import load
from uavsim.physics.topology import Regions
from uavsim_plugins.regions import best_throughput, nearest_receiver


@pytest.fixture(scope="module")
def pm():
    return make_plugin_manager()


@pytest.fixture(scope="module")
def registry(pm):
    return build_registry(pm)


def hand_rpu(cx, cy, h, pt, pr, p_pt_mw, p_u_mw, noise_nw, n, cell_m):
    """R_PU = 1/2 log2(1 + g1 g2 / (g1 + g2 + 1)) for a relay over cell (cx, cy) at altitude h
    (docs/model.md#channel)."""
    d1 = math.sqrt((cx - pt[0]) ** 2 + (cy - pt[1]) ** 2 + (h - pt[2]) ** 2) * cell_m
    d2 = math.sqrt((cx - pr[0]) ** 2 + (cy - pr[1]) ** 2 + (h - pr[2]) ** 2) * cell_m
    g1 = p_pt_mw * 1e-3 * d1 ** (-n) / (noise_nw * 1e-9)
    g2 = p_u_mw * 1e-3 * d2 ** (-n) / (noise_nw * 1e-9)
    return 0.5 * math.log2(1 + g1 * g2 / (g1 + g2 + 1))


def hand_centres(grid, split):
    """Region m = i * My + j has its centre at (i R1 + R1 // 2, j R2 + R2 // 2)
    (docs/model.md#world)."""
    r1, r2 = grid[0] // split[0], grid[1] // split[1]
    return [(i * r1 + r1 // 2, j * r2 + r2 // 2) for i in range(split[0]) for j in range(split[1])]


def allocate_once(registry, pm, scenario):
    """The engine's first allocation of run 0 for ``scenario`` (a dict checked like a file)."""
    s = load(scenario)
    b = Batch(s, build_world(s), choose(registry, s), [0], pm.hook, Results(s, labels=["x"]), label="x")
    return s, b, b.allocate()[0]


# ----------------------------------------------------------------------------- the rate model

def test_rate_model_hand_worked_value():
    # PT (0,0,0), PR (10,0,0), relay over (0,0) at h = 10: d1 = 10, d2 = sqrt(200);
    # g1 = 10 mW * 1/100 / 1 nW = 1e5, g2 = 20 mW * 1/200 / 1 nW = 1e5;
    # R_PU = 1/2 log2(1 + 1e10 / 200001) = 1/2 log2(50000.75) = 7.80483...
    radio = Radio(p_pt=10e-3, p_uav=20e-3, noise=1e-9, exponent=2.0, cell_m=1.0, h_uav=10.0)
    rates = RateModel(radio, np.array([0.0, 0, 0]), np.array([10.0, 0, 0]), np.array([0.0, 0, 10]))
    assert rates.relay_rate(np.array([[0, 0]]))[0] == pytest.approx(0.5 * math.log2(1 + 1e10 / 200001), rel=1e-13)
    assert rates.relay_rate(np.array([[0, 0]]))[0] == pytest.approx(7.804831, abs=1e-6)
    # EC at (0, 0, 10), UAV over (3, 4) at h = 10: d = 5, SNR = 20 mW / 25 / 1 nW = 8e5;
    # R_SE with share 1/4 = 1/8 log2(1 + 8e5).
    assert rates.sensing_rate(np.array([3, 4]), 0.25) == pytest.approx(math.log2(1 + 8e5) / 8, rel=1e-13)


def test_rate_model_vectorised_and_the_engine_maps():
    s = load({"world": {"grid": 12, "regions": 9}})
    radio = Radio.from_scenario(s)
    regions = Regions((12, 12), (3, 3))
    pt, pr, ec = np.array([0.0, 6, 0]), np.array([9.0, 6, 0]), np.array([13.0, 6, 10])
    rates = RateModel(radio, pt, pr, ec)
    cells = np.stack([regions.cells(r) for r in range(9)])  # (9, 16, 2)
    rpu = rates.relay_rate(cells)
    assert rpu.shape == (9, 16)
    for r in range(9):  # the same numbers as the engine's own rate maps
        np.testing.assert_array_equal(rpu[r], relay_map(regions, r, radio, pt, pr))
        np.testing.assert_array_equal(rates.sensing_rate(cells[r], 0.3), sensing_map(regions, r, radio, ec, 0.3))
    for (x, y), v in zip(cells[4], rpu[4]):
        assert v == pytest.approx(hand_rpu(x, y, 10.0, pt, pr, 10, 20, 1, 2, 1.0), rel=1e-12)


def test_situation_region_cells():
    regions = Regions((12, 8), (3, 2))
    seen = {}
    from uavsim.plugin.protocol import Situation

    sit = Situation(region_centres=regions.centres(), region_shape=regions.shape, priority=np.ones(6),
                    positions=np.zeros((5, 2), int), energy=np.ones(5), alive=np.ones(5, bool), pt=None, pr=None,
                    ec=None, h_uav=10.0, flight_cost=10.0, rng=np.random.default_rng(0))
    for r in range(6):
        np.testing.assert_array_equal(sit.region_cells(r), regions.cells(r))
        for c in map(tuple, sit.region_cells(r)):
            seen[c] = r
    assert len(seen) == 12 * 8


# ----------------------------------------------------------------------------- best-throughput

def _random_case(g):
    """A random grid, split, node placement, powers, noise, path loss and altitude (a valid scenario)."""
    mx, my = (int(v) for v in g.integers(1, 6, 2))
    grid = [int(mx * g.integers(1, 12)), int(my * g.integers(1, 12))]
    h = float(g.uniform(0.5, 30))
    pt = [float(v) for v in (*g.uniform(-5, grid[0] + 5, 1), *g.uniform(-5, grid[1] + 5, 1), 0.0)]
    pr = [float(v) for v in (*g.uniform(-5, grid[0] + 5, 1), *g.uniform(-5, grid[1] + 5, 1), 0.0)]
    radio = {"p_pt_mw": float(g.uniform(0.1, 100)), "p_uav_mw": float(g.uniform(0.1, 100)),
             "noise_nw": float(10 ** g.uniform(-1, 1)), "path_loss_exponent": float(g.choice([2.0, 2.5, 3.0, 4.0]))}
    cell_m = float(g.uniform(0.5, 3))
    return {"runs": 1, "episodes": 1, "steps": 1, "uav": {"count": 1 if mx * my == 1 else 2},
            "world": {"grid": grid, "regions": [mx, my], "h_uav": h, "pt": pt, "pr": pr, "cell_m": cell_m},
            "radio": radio}


def _hand_choice(case):
    """R_PU at every region centre, by hand (the defaults for the keys ``case`` leaves out)."""
    w = {"h_uav": 10.0, "cell_m": 1.0, **case["world"]}
    r = {"p_pt_mw": 10.0, "p_uav_mw": 20.0, "noise_nw": 1.0, "path_loss_exponent": 2.0, **case.get("radio", {})}
    return [hand_rpu(cx, cy, w["h_uav"], w["pt"], w["pr"], r["p_pt_mw"], r["p_uav_mw"], r["noise_nw"],
                     r["path_loss_exponent"], w["cell_m"]) for cx, cy in hand_centres(w["grid"], w["regions"])]


@pytest.mark.slow
def test_best_throughput_against_brute_force(registry, pm):
    g = np.random.default_rng(20260914)
    checked = 0
    for _ in range(300):
        case = _random_case(g)
        if case["uav"]["count"] < 2:
            continue
        _, _, a = allocate_once(registry, pm, case)
        rates = _hand_choice(case)
        top = max(rates)
        chosen = a.primary
        assert rates[chosen] >= top * (1 - 1e-12), (case, chosen, rates)
        # The first region within float noise of the maximum: ties go to the lower index.
        assert chosen == min(i for i, v in enumerate(rates) if v >= top * (1 - 1e-12)), (case, rates)
        checked += 1
    assert checked > 200


def test_ties_go_to_the_lower_index(registry, pm):
    # Equal powers, PT and PR mirrored about the grid's middle: the two regions' centres have equal rates.
    base = {"runs": 1, "episodes": 1, "steps": 1, "uav": {"count": 2}, "radio": {"p_pt_mw": 20.0}}
    for pt, pr in (([0.0, 6, 0], [12.0, 6, 0]), ([12.0, 6, 0], [0.0, 6, 0])):
        case = {**base, "world": {"grid": [12, 12], "regions": [2, 1], "pt": pt, "pr": pr}}
        rates = _hand_choice(case)
        assert rates[0] == rates[1]
        assert allocate_once(registry, pm, case)[2].primary == 0
    # PT and PR together over the middle of a 2x2 split: a four-way tie, region 0 wins;
    # nudge PT away from region 0 and the next of the tied regions (1) wins.
    case = {**base, "world": {"grid": [12, 12], "regions": [2, 2], "pt": [6.0, 6, 0], "pr": [6.0, 6, 0]}}
    assert len(set(_hand_choice(case))) == 1
    assert allocate_once(registry, pm, case)[2].primary == 0
    case["world"]["pt"] = [6.0, 6.01, 0]  # region 1 is (3, 9): now nearer than region 0 (3, 3)
    rates = _hand_choice(case)
    assert rates[1] == rates[3] > rates[0] == rates[2]
    assert allocate_once(registry, pm, case)[2].primary == 1


def test_modes_0_1_4_use_best_throughput_and_nearest_receiver_stays(registry, pm):
    for m in (0, 1, 4):
        assert registry.modes[m]["primary_region"] == "best-throughput"
    for m in (2, 3):
        assert registry.modes[m]["primary_region"] == "random"
    assert "nearest-receiver" in registry.names("primary_region")
    # Default 27x27 world: the region nearest PR is not the region of best R_PU (the reason for the change).
    s, b, a = allocate_once(registry, pm, {"runs": 1})
    case = {"world": {"grid": [27, 27], "regions": [3, 3], "h_uav": 10.0, "pt": [0.0, 13.5, 0], "pr": [20.25, 13.5, 0],
                      "cell_m": 1.0},
            "radio": {"p_pt_mw": 10.0, "p_uav_mw": 20.0, "noise_nw": 1.0, "path_loss_exponent": 2.0}}
    rates = _hand_choice(case)
    assert a.primary == int(np.argmax(rates))
    _, _, near = allocate_once(registry, pm, {"runs": 1, "strategies": {"primary_region": "nearest-receiver"}})
    assert near.primary != a.primary


def test_strategy_reads_only_the_situation(registry, pm):
    s, b, a = allocate_once(registry, pm, {"runs": 1, "world": {"nodes": "random"}})
    w = build_world(s)
    sit_rates = RateModel(w.radio, w.nodes["pt"], w.nodes["pr"], w.nodes["ec"])

    class Sit:
        region_centres = w.regions.centres()
        rates = sit_rates

    assert best_throughput(Sit) == a.primary
    assert nearest_receiver is not best_throughput


@pytest.mark.slow
def test_reallocation_after_the_receiver_moves(tmp_path):
    # The shipped moving-receiver scenario with PR sent to the far corner (26, 26, 0) at slot 1050:
    # the centre re-allocates at the next episode start and must pick the new best region.
    text = (ROOT / "scenarios" / "dynamic-moving-receiver.toml").read_text()
    assert "to = [4.0, 22.0, 0.0]" in text
    scenario = tmp_path / "moving.toml"
    scenario.write_text(text.replace("to = [4.0, 22.0, 0.0]", "to = [26.0, 26.0, 0.0]"))
    r = run_cli("run", scenario, "--runs", "2", "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(tmp_path / "out" / "allocations.csv")))
    base = {"world": {"grid": [27, 27], "regions": [3, 3], "pt": [0.0, 13.5, 0], "pr": [20.25, 13.5, 0]}}
    before = int(np.argmax(_hand_choice(base)))
    base["world"]["pr"] = [26.0, 26.0, 0.0]
    after = int(np.argmax(_hand_choice(base)))
    assert (before, after) == (1, 5)
    for run in ("0", "1"):
        relay = [(float(x["time"]), int(x["region"])) for x in rows if x["role"] == "relay" and x["run"] == run]
        assert relay[0] == (0.0, before) and len(relay) >= 2, relay
        assert all(t >= 1050 for t, _ in relay[1:]) and relay[-1][1] == after, relay


ROOT = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------- a third-party plugin using it

@pytest.mark.slow
def test_example_plugin_uses_the_rate_model(tmp_path):
    import rate_aware_regions as plugin

    g = np.random.default_rng(3)
    from uavsim.plugin.protocol import Situation

    regions = Regions((16, 16), (4, 4))
    radio = Radio(p_pt=10e-3, p_uav=20e-3, noise=1e-9, exponent=2.0, cell_m=1.0, h_uav=10.0)
    pt, pr, ec = np.array([1.0, 3, 0]), np.array([14.0, 12, 0]), np.array([17.0, 8, 10])
    prio = g.uniform(0, 1, 16)
    sit = Situation(region_centres=regions.centres(), region_shape=regions.shape, priority=prio,
                    positions=np.zeros((5, 2), int), energy=np.ones(5), alive=np.ones(5, bool), pt=pt, pr=pr, ec=ec,
                    h_uav=10.0, flight_cost=10.0, rng=g, rates=RateModel(radio, pt, pr, ec))
    best = [max(hand_rpu(x, y, 10.0, pt, pr, 10, 20, 1, 2, 1.0) for x, y in regions.cells(r)) for r in range(16)]
    assert plugin.best_relay_cell(sit) == int(np.argmax(best))
    score = []
    for cx, cy in hand_centres((16, 16), (4, 4)):
        d = math.sqrt((cx - ec[0]) ** 2 + (cy - ec[1]) ** 2 + (10 - ec[2]) ** 2)
        score.append(0.5 * math.log2(1 + 20e-3 * d ** -2 / 1e-9))
    score = prio * np.array(score)
    want = [int(r) for r in np.argsort(-score, kind="stable") if r != 5][:4]
    assert plugin.priority_rate(sit, 5, 4) == want
    # Through the real command line, as a user would load it.
    r = run_cli("run", "--runs", "1", "--episodes", "2", "--steps", "30", "-p", "rate_aware_regions",
                "--set", "strategies.primary_region=best-relay-cell", "--set", "strategies.sensing_regions=priority-rate",
                "--out", tmp_path, "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "episodes.csv").read_text().count("custom") > 0


def test_plugins_lists_best_throughput_and_the_modes_use_it():
    r = run_cli("plugins")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert any(line.split()[:2] == ["primary_region", "best-throughput"] for line in lines)
    assert any(line.split()[:2] == ["primary_region", "nearest-receiver"] for line in lines)
    modes = {line.split()[0]: line for line in lines if line.startswith("  ")}
    for m in ("0", "1", "4"):
        assert "primary_region=best-throughput" in modes[m]
    for m in ("2", "3"):
        assert "primary_region=random" in modes[m]
