"""Whole simulations through the Python API: bookkeeping, modes, determinism, batching."""

import numpy as np
import pytest

import uavsim
from uavsim.engine.batch import Batch, battery, build_world, episode
from uavsim.plugin.registry import choose
from uavsim.engine.slotkernels import start_rates
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.io.results import Results
from uavsim import load

#: The modes table (docs/model.md#modes).
MODES_TABLE = {
    0: ("best-throughput", "priority", "max-residual-energy", "bipartite", "q-learning"),
    1: ("best-throughput", "priority", "random", "random", "q-learning"),
    2: ("random", "random", "random", "random", "q-learning"),
    3: ("random", "random", "max-residual-energy", "bipartite", "q-learning"),
    4: ("best-throughput", "priority", "max-residual-energy", "bipartite", "random-walk"),
}
POINTS = ("primary_region", "sensing_regions", "relay", "sensing_allocation", "mobility")


@pytest.mark.parametrize("mode", sorted(MODES_TABLE))
def test_modes_choose_the_strategies_of_the_modes_table(mode, small):
    res = uavsim.simulate(small, mode=mode, runs=1, episodes=1, steps=5)
    chosen = res.strategies[str(mode)]
    assert tuple(chosen[p]["name"] for p in POINTS) == MODES_TABLE[mode]
    assert all(chosen[p]["plugin"].startswith("uavsim_plugins.") for p in POINTS)


def test_energy_bookkeeping_is_exact_per_uav_and_episode(small):
    # Random walk with a small battery: many moves, and deaths mid-episode.
    small.update(steps=300, uav={"count": 5, "energy_min": 150.0, "energy_max": 400.0})
    for mode in (0, 4):
        res = uavsim.simulate(small, mode=mode)
        start, end = res.column("energy_start"), res.column("energy_end")
        moves, tx = res.column("moves"), res.column("transmissions")
        assert np.array_equal(start - end, moves * 1.0 + tx * 0.5)
    # The battery really ran out somewhere, so the test covers deaths.
    assert (res.column("transmissions") < 300).any()


def test_metrics_definitions(small):
    res = uavsim.simulate(small, steps=40)
    t75 = 30
    rate = (res.column("energy_start") - res.column("energy_75")) / t75
    assert np.allclose(res.column("consumption_rate"), rate, rtol=0, atol=1e-12)
    life = res.column("transmissions") + np.floor(res.column("energy_end") / 0.5)
    assert np.array_equal(res.column("lifetime"), life)
    roles = res.column("role")
    assert ((roles == "relay").sum(axis=2) == 1).all()


def _start_sum_throughput(mode, scenario):
    s = load({**scenario, "mode": mode})
    pm = make_plugin_manager()
    reg = build_registry(pm)
    b = Batch(s, build_world(s), choose(reg, s), [0, 1, 2], pm.hook, Results(s))
    b.allocate()
    b.channel.redraw_fading(b.centre.relay)
    b.reset()
    return start_rates(b.channel.maps, b.slots.state).sum(axis=1), b


def test_mode0_and_mode1_give_the_same_sum_throughput_on_the_same_positions(small):
    t0, b0 = _start_sum_throughput(0, small)
    t1, b1 = _start_sum_throughput(1, small)
    # Same cells served (same regions), different UAV identities ...
    assert (np.sort(b0.centre.region, axis=1) == np.sort(b1.centre.region, axis=1)).all()
    assert (b0.centre.relay != b1.centre.relay).any() or (b0.centre.region != b1.centre.region).any()
    # ... and the same sum throughput.
    assert np.allclose(t0, t1, rtol=1e-12, atol=0)


def test_relay_death_zeroes_the_sensing_rates(small):
    # The relay gets too little energy to transmit for long; afterwards no UAV may have a rate.
    pm = make_plugin_manager()
    reg = build_registry(pm)
    s = load({**small, "steps": 30, "runs": 1})
    res = Results(s)
    res.labels.append("0")
    b = Batch(s, build_world(s), choose(reg, s), [0], pm.hook, res)

    def mission(env, b):
        b.allocate()
        b.fleet.start_energy[0, b.centre.relay[0]] = 5.0  # 10 transmissions at most
        for e in range(s.episodes):
            yield env.process(episode(env, b, e))

    b.env.process(battery(b.env, b))
    b.env.run(until=b.env.process(mission(b.env, b)))
    relay = b.centre.relay[0]
    tx = res.column("transmissions")[0, :, :]
    assert (tx[:, relay] <= 10).all()
    # Sensing UAVs transmit only while the relay serves.
    assert (tx[:, np.arange(5) != relay] <= tx[:, [relay]]).all()


def test_same_seed_same_bytes_and_runs_independent_of_batching(small):
    a = uavsim.simulate(small, runs=3).csv_text()
    b = uavsim.simulate(small, runs=3).csv_text()
    assert a == b
    five = uavsim.simulate(small, runs=5)
    one_by_one = uavsim.simulate(small, runs=5, batch_size=1)
    assert five.csv_text() == one_by_one.csv_text()
    rows5 = [line for line in five.csv_text().splitlines()[1:] if line.split(",")[1] in "012"]
    assert a.splitlines()[1:] == rows5


def test_worker_processes_do_not_change_results(small):
    small["runs"] = 5
    one = uavsim.simulate(small).csv_text()
    assert uavsim.simulate(small, jobs=2).csv_text() == one
    assert uavsim.simulate(small, jobs=3, batch_size=1).csv_text() == one
    both = uavsim.compare(small, modes=(0, 4)).csv_text()
    assert uavsim.compare(small, modes=(0, 4), jobs=2).csv_text() == both


def test_different_seed_changes_results(small):
    assert uavsim.simulate(small, seed=1).csv_text() != uavsim.simulate(small, seed=2).csv_text()


def test_compare_uses_the_same_topology_for_every_mode(small):
    res = uavsim.compare(small, modes=(0, 4))
    assert res.labels == ["0", "4"]
    # Post-allocation energies are those of the same initial fleet with the same allocation.
    assert np.array_equal(res.column("energy_start", "0"), res.column("energy_start", "4"))


def test_learning_reduces_moves_over_episodes():
    # The paper's Figure 'movement': fewer moves at the final episodes than at the first.
    res = uavsim.simulate({"runs": 3, "episodes": 30, "steps": 300, "world": {"grid": 27, "regions": 9}})
    moves = res.column("moves").mean(axis=(0, 2))
    # With epsilon = 0.1 about 8% of slots are exploratory moves, each undone by a greedy one.
    assert moves[-5:].mean() < 0.75 * moves[0]


def test_twenty_runs_together_equal_twenty_runs_one_by_one():
    # The batching contract, value for value: lanes never see each other.
    s = {"runs": 20, "episodes": 2, "steps": 25, "world": {"grid": 12, "regions": 9}}
    together = uavsim.simulate(s)
    alone = uavsim.simulate(s, batch_size=1)
    assert together.rows == alone.rows
    mode4 = {**s, "mode": 4, "uav": {"count": 5, "energy_min": 20.0, "energy_max": 40.0}}  # deaths too
    assert uavsim.simulate(mode4).rows == uavsim.simulate(mode4, batch_size=1).rows
