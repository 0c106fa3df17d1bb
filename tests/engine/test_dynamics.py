"""Dynamic scenarios: events, the dynamicity level, re-allocation, the wildfire model."""

import csv

import numpy as np
import pytest

import uavsim
from conftest import run_cli
from uavsim.engine.lanestate import total_variation
from uavsim.physics.topology import Regions
from uavsim_plugins.qlearning import QLearning
from uavsim_plugins.wildfire import Wildfire

BASE = {"runs": 2, "episodes": 4, "steps": 50, "world": {"grid": 12, "regions": 9},
        "radio": {"fading": "none"}}


def test_total_variation_by_hand():
    # [1, 1, 2] -> [.25, .25, .5]; [1, 3, 0] -> [.25, .75, 0]: half of (0 + .5 + .5) = 0.5
    assert total_variation([1, 1, 2], [1, 3, 0]) == pytest.approx(0.5)
    assert total_variation([2, 2], [5, 5]) == 0.0  # scale does not matter
    assert total_variation([1, 0], [0, 1]) == 1.0


def test_wildfire_spreads_deterministically_with_probability_one():
    regions = Regions((9, 9), (3, 3))
    fire = Wildfire({"ignitions": [[4, 4]], "spread": 1.0, "burn_steps": 0, "base": 0.0}, regions,
                    np.random.default_rng(0))
    assert fire.priority()[4] == pytest.approx(1 / 9) and fire.priority().sum() == pytest.approx(1 / 9)
    fire.step()  # the four neighbours catch fire: a plus of 5 cells, all in the centre region
    assert fire.burning().sum() == 5 and fire.priority()[4] == pytest.approx(5 / 9)
    fire.step()  # Manhattan distance <= 2: 13 cells
    assert fire.burning().sum() == 13


def test_wildfire_does_not_spread_with_probability_zero_and_burns_out():
    regions = Regions((9, 9), (3, 3))
    fire = Wildfire({"ignitions": [[0, 0]], "spread": 0.0, "burn_steps": 2, "base": 0.01}, regions,
                    np.random.default_rng(0))
    fire.step()
    assert fire.burning().sum() == 1
    fire.step()
    fire.step()  # burnt out after 2 steps
    assert fire.burning().sum() == 0 and np.allclose(fire.priority(), 0.01)


def test_wind_pushes_the_fire_downwind():
    regions = Regions((41, 41), (1, 1))
    east = west = 0
    for seed in range(5):
        fire = Wildfire({"ignitions": [[20, 20]], "spread": 0.5, "wind": [1, 0], "wind_bias": 1.0,
                         "burn_steps": 0}, regions, np.random.default_rng(seed))
        for _ in range(12):
            fire.step()
        xs = np.nonzero(fire.burning())[0]
        east += (xs > 20).sum()
        west += (xs < 20).sum()
    assert east > 3 * west


def test_qlearning_resumes_the_table_of_a_region_it_returns_to():
    from uavsim.engine.slotkernels import MobilitySpec
    from uavsim.physics.topology import action_tables

    av, nx = action_tables((3, 3))
    agent = QLearning(MobilitySpec(1, 2, (3, 3), av, nx), 0.1, 0.3, 0.1)
    agent.allocate(np.array([[0, 1]]))
    agent.q[0, 0] = 7.0
    agent.allocate(np.array([[2, 1]]))  # UAV 0 moves to region 2: fresh table
    assert (agent.q[0, 0] == 0).all() and (agent.q[0, 1] == 0).all()
    agent.q[0, 0] = -3.0
    agent.allocate(np.array([[0, 1]]))  # back to region 0: its old table again
    assert (agent.q[0, 0] == 7.0).all()
    agent.allocate(np.array([[2, 1]]))
    assert (agent.q[0, 0] == -3.0).all()


def _rows(path):
    return list(csv.DictReader(open(path)))


def test_relay_failure_is_replaced_at_once(tmp_path):
    s = {**BASE, "dynamics": {"tau": 10.0}, "events": [{"kind": "uav_failure", "time": 75, "uav": "relay"}]}
    res = uavsim.simulate(s)
    ev = [r for r in res.events.values() if r[3] != "depletion"]
    replaced = [r for r in ev if r[3] == "relay_replaced"]
    assert len(replaced) == 2 and all(r[1] == 75 and r[6] is True for r in replaced)  # both runs, at once
    at75 = [r for r in res.allocations.values() if r[1] == 75]
    for run in (0, 1):
        mine = {r[3]: r for r in at75 if r[2] == run}
        old_relay = int(replaced[run][4].split()[1])
        assert mine[old_relay][4] == "failed"
        assert sum(r[4] == "relay" for r in mine.values()) == 1
    # The failed UAV never transmits again; the others go on.
    tx = res.column("transmissions")
    assert (tx[:, 2:, :].sum(axis=2) > 0).all()
    roles = res.column("role")
    assert (roles[:, -1, :] == "failed").sum() == 2


def test_moving_receiver_triggers_reallocation_at_the_next_check():
    # nearest-receiver: the new primary region is then known without computing rates
    # (test_primary_region checks best-throughput after a move).
    s = {**BASE, "dynamics": {"tau": 0.1}, "events": [{"kind": "move_pr", "time": 60, "to": [1.0, 11.0, 0.0]}],
         "strategies": {"primary_region": "nearest-receiver"}}
    res = uavsim.simulate(s)
    checks = [r for r in res.events.values() if r[3] == "check"]
    # Episode starts at 50, 100, 150: no change at 50, the move at 60 seen at 100 (and nothing after).
    assert [(r[1], r[6]) for r in checks if r[2] == 0] == [(50, False), (100, True), (150, False)]
    level = [r[5] for r in checks if r[2] == 0 and r[1] == 100][0]
    moved = np.hypot(9.0 - 1.0, 6.0 - 11.0)  # PR from (3*12/4, 12/2) = (9, 6) to (1, 11)
    assert level == pytest.approx(moved / np.hypot(12, 12))
    # The new primary region is the one nearest the new PR: region 2 (x 0..3, y 8..11).
    relay_rows = [r for r in res.allocations.values() if r[1] == 100 and r[4] == "relay"]
    assert {r[5] for r in relay_rows} == {2}


def test_flight_takes_hops_over_speed_slots_without_sensing():
    s = {**BASE, "runs": 1, "episodes": 2, "steps": 40, "dynamics": {"tau": 0.0, "speed": 1.0, "check_every": 20},
         "priority": {"map": [1, 2, 3, 4, 5, 6, 7, 8, 9]},
         "events": [{"kind": "priority", "time": 10, "map": [9, 8, 7, 6, 5, 4, 3, 2, 1]}]}
    res = uavsim.simulate(s)
    flights = [r for r in res.allocations.values() if r[1] == 20 and r[7] > 0]
    assert flights  # the new map moved some UAVs
    tx = res.column("transmissions")[0, 0]
    longest = max(r[7] for r in flights)
    assert tx.min() <= 40 - min(longest, 20)  # some UAV lost its flight's slots


@pytest.mark.slow
def test_dynamic_results_do_not_depend_on_batching():
    s = {**BASE, "runs": 4, "disaster": {"model": "wildfire", "every": 5}, "dynamics": {"tau": 0.05, "check_every": 25},
         "plugin": {"wildfire": {"spread": 0.4}},
         "events": [{"kind": "uav_failure", "rate": 0.01}, {"kind": "move_pt", "time": 30}]}
    a = uavsim.simulate(s)
    b = uavsim.simulate(s, batch_size=1)
    c = uavsim.simulate(s, jobs=2)
    for other in (b, c):
        assert a.csv_text() == other.csv_text()
        assert a._ordered(a.events) == other._ordered(other.events)
        assert a._ordered(a.allocations) == other._ordered(other.allocations)
    assert any(r[3] == "uav_failure" for r in a.events.values())


@pytest.mark.slow
def test_dynamic_scenarios_run_from_the_cli_with_their_figure(tmp_path):
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "scenarios"
    for name in ("dynamic-wildfire", "dynamic-moving-receiver", "dynamic-relay-failure"):
        out = tmp_path / name
        r = run_cli("run", folder / f"{name}.toml", "--runs", "2", "--episodes", "8", "--quiet", "--out", out)
        assert r.returncode == 0, r.stderr
        png = (out / "throughput_over_time.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
        allocations = _rows(out / "allocations.csv")
        assert any(float(row["time"]) > 0 for row in allocations), name  # it re-allocated
        events = _rows(out / "events.csv")
        assert set(events[0]) == {"mode", "time", "run", "kind", "details", "dynamicity", "reallocated"}


def test_the_fleet_part_fails_and_joins_uavs_in_the_arrays_the_kernels_hold():
    import numpy as np

    from uavsim.engine.lanestate import AllocationState, Fleet

    energy, alive = np.full((2, 3), 5.0), np.ones((2, 3), dtype=bool)
    f = Fleet(2, 3, 2, np.array([[0, 0], [1, 1]]), np.array([5.0, 5.0]), energy, alive)
    assert f.live(1).tolist() == [0, 1] and f.next_waiting(1) == 2 and not f.can_fail(1, 2)
    f.fail(1, 0)
    assert not f.can_fail(1, 0) and f.live(1).tolist() == [1] and not alive[1, 0] and alive[0, 0]
    f.join(1, 2, [3, 4], 7.5)
    assert f.live(1).tolist() == [1, 2] and energy[1, 2] == 7.5 and f.home[1, 2].tolist() == [3, 4]
    c = AllocationState(2, 3, {"pt": np.zeros(3), "pr": np.ones(3), "ec": np.zeros(3)}, np.array([1.0, 2.0]))
    assert c.relay_region(0) == -1
    c.relay[0], c.region[0, 1] = 1, 3
    c.fleet_changed(0)
    c.mark_baseline(0)
    c.move_node(0, "pt", np.full(3, 9.0))
    assert c.relay_region(0) == 3 and c.fleet_changes[0] == 0 and c.baseline[0][1]["pt"].tolist() == [0, 0, 0]


def test_a_reallocation_inside_an_episode_counts_its_flight_in_that_episodes_consumption():
    # The relay fails at slot 75, inside episode 1 (slots 50-99): the emergency centre re-allocates at once and
    # the UAVs fly. Episode 1 started with what episode 0 started with (nothing changed at slot 50); its
    # consumption rate runs from there to slot 50 + floor(0.75 * 50) = 87, the flight included. Episode 2
    # starts with what the re-allocation left.
    s = {**BASE, "runs": 1, "dynamics": {"tau": 10.0},
         "events": [{"kind": "uav_failure", "time": 75, "uav": "relay"}]}
    res = uavsim.simulate(s)
    start, e75, rate = (res.column(c)[0] for c in ("energy_start", "energy_75", "consumption_rate"))
    np.testing.assert_array_equal(start[1], start[0])
    np.testing.assert_allclose(rate[1], (start[1] - e75[1]) / 37)
    live = res.column("role")[0, 2] != "failed"
    assert (start[2][live] < start[1][live]).all()  # the flight and the slots before it were paid
