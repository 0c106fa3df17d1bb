"""``uavsim schema``: the scenario file as a JSON Schema, generated from the declarations validation uses."""

import json
import math
import tomllib
from pathlib import Path

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples, run_cli
from uavsim.api import open_session
from uavsim.plugin.errors import ScenarioError
from uavsim.plugin.manager import default_registry
from uavsim.plugin.params import Key
from uavsim.scenario import schema as sch
from uavsim.scenario.json_schema import scenario_json_schema

ROOT = Path(__file__).resolve().parents[2]
REGISTRY = default_registry()
SCHEMA = scenario_json_schema(REGISTRY)
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)


def _errors(doc: dict) -> list[str]:
    return [e.message for e in VALIDATOR.iter_errors(doc)]


def test_it_is_a_draft_2020_12_schema():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")) + [ROOT / "uavsim" / "default.toml"],
                         ids=lambda p: p.name)
def test_every_shipped_scenario_is_valid_under_it(path):
    assert _errors(tomllib.loads(path.read_text())) == []


@pytest.mark.parametrize("doc, why", [
    ({"world": {"gird": 9}}, "a misspelled key"),
    ({"wrold": {"grid": 9}}, "a misspelled table"),
    ({"radio": {"noise_nw": 0.0}}, "below the range"),
    ({"runs": 0}, "an open lower bound"),
    ({"energy": {"depletion": "explodes"}}, "a name outside the choices"),
    ({"strategies": {"mobility": "q-learnin"}}, "an unknown strategy"),
    ({"disaster": {"model": "flood"}}, "an unknown disaster model"),
    ({"mode": 99}, "a mode no plugin registers"),
    ({"plugin": {"q-learning": {"alpah": 0.1}}}, "a key the strategy does not declare"),
    ({"plugin": {"no-such-strategy": {}}}, "a table for no strategy"),
    ({"learning": {"alpha": 2.0}}, "a shared learning key out of range"),
    ({"events": [{"kind": "earthquake", "time": 3}]}, "an unknown event kind"),
    ({"events": [{"kind": "move_pt", "time": 3, "rate": 0.1}]}, "both time and rate"),
    ({"events": [{"kind": "priority", "time": 3}]}, "a required key missing"),
    ({"events": [{"kind": "uav_join", "rate": 0.1}]}, "a rate where a fixed time is needed"),
    ({"world": {"grid": [9, 9, 9]}}, "a pair of three"),
    ({"seed": 1.5}, "a float for an integer"),
])
def test_it_marks_what_validation_refuses_and_an_editor_can_see(doc, why):
    assert _errors(doc), why
    with pytest.raises(ScenarioError):  # and uavsim refuses it too: the schema marks nothing uavsim would run
        open_session(doc)


def _numeric_leaves(table: dict, prefix: str = ""):
    for name, spec in table.items():
        if isinstance(spec, dict):
            yield from _numeric_leaves(spec, f"{prefix}{name}.")
        elif isinstance(spec, Key) and spec.kind in ("int", "float") and spec.low is not None and spec.high is not None:
            yield prefix + name, spec


LEAVES = sorted(_numeric_leaves(sch.SCHEMA))


def _candidates(key: Key):
    lo, hi = key.low, key.high
    around = [lo, hi, 0, 1, -1, lo - 1, hi + 1, (lo + hi) / 2]
    values = st.sampled_from(around)
    if key.kind == "int":
        return st.one_of(values.map(lambda x: int(x) if math.isfinite(x) else 0),
                         st.integers(min_value=int(lo) - 2, max_value=min(int(hi) + 2, 2**63)))
    return st.one_of(values.map(float), st.floats(min_value=lo - 1, max_value=hi + 1, allow_nan=False))


@settings(max_examples=examples(300), deadline=None)
@given(st.data())
def test_it_is_never_stricter_than_validation_on_one_key(data):
    # An editor must not mark a value uavsim accepts: where the schema refuses a number, resolve refuses it too.
    dotted, key = data.draw(st.sampled_from(LEAVES))
    value = data.draw(_candidates(key))
    doc = sch.nest(dotted, value)
    accepted = True
    try:
        open_session(doc)  # what a run checks before it starts: the schema, the relations, the names
    except ScenarioError:
        accepted = False
    if accepted:
        assert _errors(doc) == [], (dotted, value)


def test_a_plugin_loaded_with_p_adds_its_parameters(tmp_path):
    out = tmp_path / "s.json"
    r = run_cli("schema", "-p", "patrol", "--out", out)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    tables = doc["properties"]["plugin"]["properties"]
    assert set(tables) > set(SCHEMA["properties"]["plugin"]["properties"])
    stay = [t["properties"]["stay_every"] for t in tables.values() if "stay_every" in t["properties"]]
    assert stay and stay[0]["type"] == "integer" and stay[0]["minimum"] == 0 and stay[0]["maximum"] == 10**6
    assert "patrol" in doc["properties"]["strategies"]["properties"]["mobility"]["enum"]


def test_the_command_writes_the_schema_to_stdout_and_to_a_file(tmp_path):
    r = run_cli("schema")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == SCHEMA
    out = tmp_path / "scenario.schema.json"
    r = run_cli("schema", "--out", out)
    assert r.returncode == 0 and r.stdout == ""
    assert json.loads(out.read_text()) == SCHEMA
