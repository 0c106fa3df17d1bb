"""Large fleets: batches sized to the cache, the first allocation shared by lanes, and `bench --uavs`."""

from __future__ import annotations

import numpy as np
import pytest

import uavsim
from uavsim.api import plan_units
from uavsim.engine.batch import LANE_UAVS, Batch, build_world
from uavsim.plugin.registry import choose
from uavsim.io.results import Results

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it


def test_large_fleets_run_their_runs_a_few_at_a_time():
    s = uavsim.load_scenario({"uav": {"count": 1000}, "world": {"grid": 320, "regions": 1024}, "runs": 20})
    units = plan_units([("0", s, list(range(20)))], None, 1)
    assert [u.runs for u in units] == [(r,) for r in range(20)]  # 1024 // 1000 = 1 run each
    assert LANE_UAVS // 1000 == 1
    s500 = uavsim.load_scenario({"uav": {"count": 500}, "world": {"grid": 320, "regions": 1024}, "runs": 5})
    assert [u.runs for u in plan_units([("0", s500, list(range(5)))], None, 1)] == [(0, 1), (2, 3), (4,)]
    paper = uavsim.load_scenario({"runs": 20})  # 5 UAVs: all 20 runs in one batch, as before
    assert [u.runs for u in plan_units([("0", paper, list(range(20)))], None, 1)] == [tuple(range(20))]
    assert [u.runs for u in plan_units([("0", paper, list(range(20)))], 7, 1)] == [
        tuple(range(0, 7)), tuple(range(7, 14)), tuple(range(14, 20))]  # --batch 7


def _first_allocations(mode: int):
    sess = uavsim.open_session({"mode": mode, "runs": 4, "uav": {"count": 6}, "world": {"grid": 12, "regions": 9}})
    s = sess.scenario
    b = Batch(s, build_world(s), choose(sess.registry, s), [0, 1, 2, 3], sess.pm.hook, Results(s, labels=["x"]))
    return b.allocate()


def test_the_first_allocation_is_shared_only_when_no_strategy_draws():
    shared = _first_allocations(0)  # deterministic strategies: one computation for all lanes
    # each lane has its own Allocation object (observers tell lanes apart by it), over the same arrays
    assert len({id(a) for a in shared}) == 4
    assert all(a.region is shared[0].region and a.cells is shared[0].cells for a in shared)
    # and for all batches of a session: 1,000 UAVs run one run per batch
    sess = uavsim.open_session({"runs": 3, "episodes": 1, "steps": 2, "uav": {"count": 1000},
                                "world": {"grid": 320, "regions": 1024}})
    uavsim.simulate(session=sess)
    assert len(sess.first_allocations) == 1
    own = _first_allocations(2)  # random regions, relay and assignment: every lane its own draw
    assert len({id(a) for a in own}) == 4
    assert len({(a.primary, a.relay, tuple(a.region)) for a in own}) > 1


def test_fleet_sizes_are_measured_in_fresh_processes_and_plotted(tmp_path):
    # What `uavsim bench --uavs` does for each size, on small fleets (the full table takes half a minute).
    from uavsim.paper.fleetscale import format_uav_table, scaling_figure, uav_scaling

    rows = uav_scaling((2, 8), quick=True, rounds=2, grid=40, regions=16, runs=2, steps=20)
    for r, n in zip(rows, (2, 8)):
        assert r["uavs"] == n and r["grid"] == 40 and r["regions"] == 16 and r["steps"] == 20 and r["rounds"] == 2
        assert r["allocation_s"] > 0 and r["s_per_episode"] > 0 and r["ns_per_uav_step"] > 0
        assert 50 < r["peak_rss_mb"] < 2000
    assert "fitted slope" in format_uav_table(rows)
    files = scaling_figure(rows, tmp_path)
    assert sorted(files) == ["uav_scaling.csv", "uav_scaling.pdf", "uav_scaling.png"]
    csv = (tmp_path / "uav_scaling.csv").read_text().splitlines()
    assert csv[0] == "UAVs,seconds_per_episode,ns_per_uav_step,allocation_s,peak_rss_mb" and len(csv) == 3


def test_rate_maps_of_many_uavs_at_once_equal_the_one_by_one_maps_bit_for_bit(monkeypatch):
    from uavsim.physics import ratemap
    from uavsim.physics.ratemap import Radio, lane_maps, relay_map, sensing_map
    from uavsim.physics.topology import Regions, default_nodes

    radio = Radio.from_scenario(uavsim.load_scenario(None))
    regions = Regions((40, 40), (4, 4))
    nodes = default_nodes((40, 40), 10.0)
    g = np.random.default_rng(3)
    region = g.permutation(16)[:9]
    region[4] = -1  # a UAV without a task
    priority = g.random(16)
    monkeypatch.setattr(ratemap, "CHUNK_CELLS", 250)  # 2 UAVs' maps per pass: chunks end mid-fleet
    maps = lane_maps(regions, radio, nodes, priority, region, 2, (1.0, 1.0))
    sensing = [u for u in range(9) if u != 2 and region[u] >= 0]
    from uavsim.physics.channel import time_shares

    shares = time_shares(priority[region[sensing]])
    for u, share in zip(sensing, shares):
        assert np.array_equal(maps[u], sensing_map(regions, int(region[u]), radio, nodes["ec"], float(share)))
    assert np.array_equal(maps[2], relay_map(regions, int(region[2]), radio, nodes["pt"], nodes["pr"]))
    assert not maps[4].any()


def test_large_fleets_get_one_region_each_and_the_allocation_exponent(tmp_path):
    # `bench --uavs`'s second table on tiny fleets: one 10x10-cell region per UAV, one run.
    from uavsim.paper.fleetscale import allocation_figure, format_large_table, large_scenario, uav_scaling

    s = large_scenario(10000)
    assert (s["world"]["grid"], s["world"]["regions"], s["runs"]) == (1000, 10000, 1)
    assert large_scenario(2000)["world"] == {"grid": 450, "regions": 2025}
    rows = uav_scaling((4, 9), quick=True, large=True, steps=20)
    assert [(r["uavs"], r["grid"], r["regions"], r["runs"], r["episodes"]) for r in rows] == [
        (4, 20, 4, 1, 1), (9, 30, 9, 1, 1)]
    text = format_large_table(rows)
    assert "fitted exponent" in text and "4 -> 9 UAVs: ns/UAV-step" in text
    files = allocation_figure(rows, tmp_path)
    assert sorted(files) == ["allocation_scaling.csv", "allocation_scaling.pdf", "allocation_scaling.png"]
    assert (tmp_path / "allocation_scaling.csv").read_text().splitlines()[0] == (
        "sensing_UAVs_k,allocation_seconds,s_per_episode,ns_per_uav_step,peak_rss_mb")
