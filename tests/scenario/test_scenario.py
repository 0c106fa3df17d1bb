"""Scenario loading: defaults, dicts, overrides, and the Table's scenario files."""

from pathlib import Path

import pytest

from uavsim import load
from uavsim.plugin.manager import default_registry
from uavsim.scenario.schema import ScenarioError, parse_value
from uavsim.scenario.schema import apply_overrides as _apply_overrides


def apply_overrides(s, overrides):
    return _apply_overrides(s, overrides, registry=default_registry())
from uavsim.physics.topology import Regions

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
# The paper's Table: grid, regions, states, Q-table size, steps.
TABLE = [(9, 9, 9, 45, 75), (16, 16, 16, 80, 125), (27, 9, 81, 405, 600), (32, 64, 16, 80, 125),
         (32, 16, 64, 320, 500), (64, 256, 16, 80, 125), (64, 64, 64, 320, 500), (64, 16, 256, 1280, 2000),
         (81, 81, 81, 405, 600), (81, 9, 729, 3645, 6000)]


def test_table_scenarios_match_the_paper():
    files = sorted(SCENARIOS.glob("table-*.toml"))
    assert len(files) == 10
    for f, (grid, regions, states, qsize, steps) in zip(files, TABLE):
        s = load(f)
        r = Regions(s.world.grid, s.world.regions)
        assert s.world.grid == (grid, grid) and r.count == regions
        assert r.states == states and r.states * 5 == qsize
        assert s.steps == steps and s.runs == 20 and s.episodes == 40 and s.uav.count == 5


def test_defaults_are_those_of_the_model():
    s = load({})
    # One hop to the EC (eq:R_SE); the two-hop link's source node and powers apply only to "two-hop"; free space
    # (no shadowing: its spread and correlation length apply only to a spread above 0).
    assert s.radio.to_dict() == {"p_pt_mw": 10.0, "p_uav_mw": 20.0, "noise_nw": 1.0, "path_loss_exponent": 2.0,
                          "fading": "rayleigh", "coherence_slots": 0, "sensing_link": "direct", "source": None,
                          "p_source_mw": 20.0, "p_uav_ec_mw": None, "shadowing_db": 0.0, "shadowing_cells": 2.0,
                          "shadowing_seed": 0}
    assert s.metrics.to_dict() == {"lifetime": "transmissions", "consumption": "per-slot"}  # docs/model.md#metrics
    assert s.energy.to_dict() == {"flight_j": 10.0, "move_j": 1.0, "tx_j": 0.5, "depletion": "dies"}  # an empty UAV is dead
    assert s.learning.to_dict() == {"alpha": 0.1, "gamma": 0.3, "epsilon": 0.1, "epsilon_decay": 1.0, "epsilon_min": 0.0,
                             "beta1": 1.0, "beta2": 0.0, "beta3": -1.0, "tie": "uniform"}  # ties uniform
    assert (s.uav.energy_min, s.uav.energy_max) == (4000.0, 5000.0)


def test_grid_and_regions_normalise_to_pairs():
    s = load({"world": {"grid": [12, 8], "regions": [3, 2]}})
    assert s.world.grid == (12, 8) and s.world.regions == (3, 2)
    assert load({"world": {"grid": 16, "regions": 16}}).world.regions == (4, 4)
    with pytest.raises(ScenarioError, match="not a perfect square"):
        load({"world": {"regions": 8}})


def test_overrides_are_checked_like_files():
    s = load(None)
    t = apply_overrides(s, {"world": {"grid": 81}, "steps": 10})
    assert t.world.grid == (81, 81) and t.steps == 10 and s.steps == 600
    with pytest.raises(ScenarioError) as e:
        apply_overrides(s, {"uav": {"cuont": 3}})
    assert str(e.value) == "<command line>: uav.cuont: unknown key (did you mean 'uav.count'?)"


def test_parse_value():
    assert parse_value("32") == 32 and parse_value("[4, 4]") == [4, 4] and parse_value("true") is True
    assert parse_value("bipartite") == "bipartite" and parse_value("0.5") == 0.5


@pytest.mark.parametrize("given, key", [
    ({"uav": {"energy_min": 10.0, "energy_max": 5.0}}, "uav.energy_min"),
    ({"priority": {"map": [1.0, 2.0]}}, "priority.map"),
    ({"priority": {"map": [1.0] * 8 + [-1.0]}}, "priority.map"),
    ({"world": {"h_uav": 0.0}}, "world.h_uav"),
    ({"runs": True}, "runs"),
    ({"energy": {"move_j": -1.0}}, "energy.move_j"),
    ({"learning": {"epsilon": 1.5}}, "learning.epsilon"),
])
def test_invalid_values_name_their_key(given, key):
    with pytest.raises(ScenarioError) as e:
        load(given)
    assert e.value.key == key
