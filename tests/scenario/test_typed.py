"""The resolved scenario as a frozen, typed object: attributes, to_dict, equality, hashing, pickling, copies."""

import copy
import dataclasses
import json
import pickle
import tomllib
from pathlib import Path

import pytest

from uavsim import ScenarioError
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.scenario import schema
from uavsim.scenario.schema import apply_overrides, load, recorded

ROOT = Path(__file__).resolve().parents[2]
REGISTRY = build_registry(make_plugin_manager([]))
GIVEN = {"seed": 3, "world": {"grid": [12, 8], "regions": [3, 2]},
         "learning": {"gamma": 0.5, "alpha": 0.2},  # not in the declared order: to_dict keeps this order
         "plugin": {"rate-change": {"beta2": 0.5}, "wildfire": {}},
         "mode_strategies": {"1": {"reward": "throughput"}},
         "events": [{"time": 4, "kind": "uav_join", "cell": [1, 2]}, {"kind": "uav_failure", "rate": 0.25}]}


def checked_dict(given: dict, source: str = "<dict>") -> dict:
    """What the validator alone makes of ``given``: the plain dict a scenario was before it had attributes."""
    s = schema.defaults()
    schema._merge(schema.SCHEMA, s, given, source, leaves=schema._all_leaves(REGISTRY))
    schema.check_parameters(s, source, REGISTRY)
    schema._check_whole(s, source)
    schema.check_events(s, source)
    schema.check_mode_strategies(s, source, REGISTRY)
    return s


def test_every_key_reads_as_an_attribute_with_lists_as_tuples():
    s = load(GIVEN, registry=REGISTRY)
    assert (s.seed, s.steps, s.world.grid, s.world.regions, s.uav.count) == (3, 600, (12, 8), (3, 2), 5)
    assert (s.learning.alpha, s.learning.gamma, s.learning.epsilon) == (0.2, 0.5, 0.1)  # epsilon: declared default
    assert s.priority.map is None and s.disaster.model is None and s.strategies.reward is None
    ev = s.events
    assert (ev[0].kind, ev[0].time, ev[0].cell, ev[0].energy) == ("uav_join", 4, (1, 2), None)
    assert "energy" not in ev[0] and "cell" in ev[0] and (ev[1].rate, ev[1].time) == (0.25, None)
    assert s.mode_strategies.of(1).reward == "throughput" and s.mode_strategies.of(2) is None
    assert dict(s.mode_strategies.of(1).items()) == {"reward": "throughput"}


def test_plugin_tables_are_typed_from_their_declarations_given_or_not():
    s = load(GIVEN, registry=REGISTRY)
    declared = REGISTRY.parameters.owners["rate-change"]
    assert s.plugin.rate_change is s.plugin.table("rate-change")
    assert s.plugin.rate_change.beta2 == 0.5 and s.plugin.rate_change.beta1 == declared["beta1"].default
    assert "rate-change" in s.plugin and "wildfire" in s.plugin and "throughput" not in s.plugin
    assert s.plugin.throughput.move_cost == REGISTRY.parameters.owners["throughput"]["move_cost"].default
    assert s.plugin.wildfire.spread == REGISTRY.parameters.owners["wildfire"]["spread"].default
    with pytest.raises(KeyError):
        s.plugin.table("no-such-strategy")


def test_to_dict_is_the_validators_dict_key_for_key_and_byte_for_byte():
    for given in [GIVEN, {}] + [tomllib.loads(f.read_text()) for f in sorted((ROOT / "scenarios").glob("*.toml"))]:
        plain = checked_dict(copy.deepcopy(given))
        got = load(copy.deepcopy(given), registry=REGISTRY).to_dict()
        assert got == plain
        assert json.dumps(got, indent=2) == json.dumps(plain, indent=2)  # the same key order: the same manifest


def test_nothing_can_be_changed():
    s = load(GIVEN, registry=REGISTRY)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.steps = 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.world.grid = (4, 4)
    with pytest.raises(AttributeError):  # slotted: no attribute besides the keys
        s.world.__dict__
    with pytest.raises(TypeError):
        s["steps"]
    d = s.to_dict()
    d["world"]["grid"].append(9)  # a copy: the scenario keeps its own
    assert s.world.grid == (12, 8)


def test_equal_scenarios_are_equal_hash_alike_and_survive_pickle_and_copy():
    a, b = load(GIVEN, registry=REGISTRY), load(copy.deepcopy(GIVEN), registry=REGISTRY)
    assert a == b and hash(a) == hash(b) and a is not b
    other = apply_overrides(a, {"learning": {"alpha": 0.3}}, registry=REGISTRY)
    assert other != a and other.learning.alpha == 0.3 and a.learning.alpha == 0.2
    back = pickle.loads(pickle.dumps(a))
    assert back == a and back.to_dict() == a.to_dict() and back.plugin.rate_change.beta2 == 0.5
    assert copy.copy(a) is a and copy.deepcopy(a) is a
    assert {a: 1}[b] == 1


def test_overrides_and_replace():
    s = load(None, registry=REGISTRY)
    t = apply_overrides(s, {"world": {"grid": 81}, "plugin": {"wildfire": {"spread": 0.5}}}, registry=REGISTRY)
    assert (t.world.grid, t.plugin.wildfire.spread, s.world.grid) == ((81, 81), 0.5, (27, 27))
    with pytest.raises(ScenarioError, match=r"plugin.wildfire.spread: must be in \[0, 1\], got 2.0"):
        apply_overrides(t, {"plugin": {"wildfire": {"spread": 2.0}}}, registry=REGISTRY)
    assert s.replace(steps=10).steps == 10 and s.steps == 600  # unchecked, a copy
    assert load(t, registry=REGISTRY) == t  # a resolved scenario loads as itself


def test_a_recorded_scenario_reads_back_with_its_own_tables():
    plain = load(GIVEN, registry=REGISTRY).to_dict()
    plain["plugin"]["someone-elses"] = {"knob": [1, 2]}  # a plugin this install does not have
    s = recorded(json.loads(json.dumps(plain)))
    assert s.to_dict() == plain and s.plugin.table("someone-elses").knob == (1, 2)
    assert (s.world.grid, s.events[0].cell, s.learning.gamma) == ((12, 8), (1, 2), 0.5)
