"""Fuzzing the contract: any scenario gives exit 0 with finite outputs, or exit 2 with one line.

Hypothesis draws scenarios from the schema itself (:data:`uavsim.scenario.schema.SCHEMA` and the
parameters the plugins declare): mostly values inside each key's range, sometimes hostile ones
(nan, inf, subnormal, 1e308, out of range, huge integers, wrong types, unknown keys). Each one is
written as a TOML file and goes through :func:`uavsim.cli.main` (the console script's entry) as
``uavsim run FILE``, in-process, with a schedule kept tiny so that 500 scenarios take well under
two minutes.

The files ``plot`` and ``animate`` read are fuzzed the same way (at the end of this file): a real
``run --positions`` folder, one of its files damaged (a row deleted or repeated, a hostile value in
any cell, a file cut anywhere, a manifest key of the wrong type, an array of ``positions.npz``
damaged, missing or of another shape): exit 0 with finite figure tables, or exit 2 with one line and
nothing written.

Sweep files are fuzzed the same way (last): drawn from the same keys, with hostile values and damaged TOML,
through ``uavsim sweep FILE --plan``, which makes every check of a sweep and starts no Dask cluster: exit 0 with
the plan (one line per point of the grid), or exit 2 with one line; nothing is ever written.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import run_main
from uavsim.plugin.manager import default_registry
from uavsim.scenario.schema import SCHEMA

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it

HOSTILE_NUMBERS = [math.nan, math.inf, -math.inf, 5e-324, 1e-310, 1e308, -1e308, -1.0, 0.0, 10**30, 2**63, True,
                   "7", [1.0]]

# Small valid values for the keys that set the amount of work (any value of theirs is still fuzzed).
SMALL_VALUES = {
    "runs": st.integers(1, 2), "episodes": st.integers(1, 2), "steps": st.integers(1, 20),
    "world.grid": st.sampled_from([6, 12, [12, 6], [6, 12]]),
    "world.regions": st.sampled_from([4, 9, [3, 2], [3, 3], [2, 3]]),
    "uav.count": st.integers(2, 4), "mode": st.integers(0, 4), "seed": st.integers(0, 2**64 - 1),
    "radio.coherence_slots": st.integers(0, 30), "dynamics.check_every": st.integers(0, 30),
    "disaster.every": st.integers(1, 30), "name": st.text(max_size=80),
    "world.nodes": st.sampled_from(["default", "random"]), "radio.fading": st.sampled_from(["rayleigh", "none"]),
    "disaster.model": st.sampled_from(["wildfire"]), "plugins": st.just([]),
    "strategies.mobility": st.sampled_from(["q-learning", "random-walk"]),
    "strategies.sensing_allocation": st.sampled_from(["bipartite", "preference", "random"]),
    "strategies.relay": st.sampled_from(["max-residual-energy", "random"]),
    "priority.map": st.lists(st.floats(0, 1e6), min_size=9, max_size=9),
}


def _leaves(schema, prefix=""):
    for k, v in schema.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield prefix + k, v


def _in_range(key):
    """Values of ``key``'s kind inside its declared range (its bounds included)."""
    lo, hi = key.low, key.high
    if key.kind == "float":
        lo = 0.0 if lo is None else lo
        hi = 1e6 if hi is None else hi
        inner = st.floats(lo, hi, exclude_min=key.low_open, exclude_max=key.high_open, allow_subnormal=False)
        return st.one_of(inner, st.sampled_from([x for x in (lo, hi) if not (x == lo and key.low_open)
                                                 and not (x == hi and key.high_open)]))
    if key.kind == "int":
        return st.integers(int(lo if lo is not None else 0) + int(key.low_open), int(min(hi or 30, 30)))
    if key.kind in ("point", "vector"):
        size = 3 if key.kind == "point" else 2
        return st.lists(st.floats(-30, 30, allow_subnormal=False), min_size=size, max_size=size)
    if key.kind == "cells":
        return st.lists(st.lists(st.integers(0, 11), min_size=2, max_size=2), min_size=1, max_size=3)
    if key.kind == "floats":
        return st.lists(st.floats(0, 1e6, allow_subnormal=False), min_size=1, max_size=9)
    return st.nothing()


def value_for(dotted: str, key, hostile: bool):
    if hostile:
        return st.sampled_from(HOSTILE_NUMBERS) if key.kind not in ("str", "strings", "table", "events") else \
            st.sampled_from([5, "", "x" * 300, ["a"], "no such"])
    return SMALL_VALUES.get(dotted, _in_range(key))


CORE = {dotted: key for dotted, key in _leaves(SCHEMA) if key.kind not in ("table", "events")}
DECLARED = {f"plugin.{owner}.{name}": key for owner, keys in default_registry().parameters.owners.items()
            for name, key in keys.items()}
LEARNING = {f"learning.{name}": key for name, (_, key) in default_registry().parameters.shared("learning").items()}
ALL = {**CORE, **DECLARED, **LEARNING}

EVENT = st.one_of(
    st.fixed_dictionaries({"kind": st.just("uav_failure"), "time": st.integers(0, 30)},
                          optional={"uav": st.sampled_from([0, 1, "relay", "random", 9])}),
    st.fixed_dictionaries({"kind": st.sampled_from(["move_pt", "move_pr"]), "rate": st.floats(0, 1)},
                          optional={"to": st.lists(st.floats(-20, 20), min_size=3, max_size=3)}),
    st.fixed_dictionaries({"kind": st.just("uav_join"), "time": st.integers(0, 30)},
                          optional={"energy": st.sampled_from([0.0, 100.0, 5000.0, math.nan, -1.0])}),
    st.fixed_dictionaries({"kind": st.just("priority"), "time": st.integers(0, 30),
                           "map": st.lists(st.floats(0, 10), min_size=4, max_size=9)}),
)


@st.composite
def scenarios(draw) -> dict:
    """A nested scenario: tiny schedule keys always, a few other keys, sometimes events or an unknown key."""
    chosen = ["runs", "episodes", "steps", "world.grid", "world.regions", "uav.count"]
    chosen += draw(st.lists(st.sampled_from(sorted(ALL)), max_size=6, unique=True))
    # Hypothesis leans towards the edge cases of every strategy; a plain random stream decides instead
    # which keys get a hostile value (about one in twelve), so that a good share of scenarios is valid.
    rnd = draw(st.randoms(use_true_random=True))
    flat = {k: draw(value_for(k, ALL[k], rnd.random() < 1 / 12)) for k in dict.fromkeys(chosen)}
    if rnd.random() < 0.1:
        flat[draw(st.sampled_from(["worlds.grid", "learning.alfa", "plugin.wildfir.spread", "uav.cuont",
                                   "plugin.random-walk.foo"]))] = 1
    out: dict = {}
    for dotted, value in flat.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1] if not dotted.startswith("plugin.") else [parts[0], ".".join(parts[1:-1])]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    if rnd.random() < 0.15:
        out["events"] = draw(st.lists(EVENT, min_size=1, max_size=2))
    return out


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string (JSON's escapes are TOML's)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_text(s: dict) -> str:
    return "\n".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in s.items()) + "\n"


def _run(path: Path, out: Path) -> tuple[int, str]:
    r = run_main("run", path, "--quiet", "--out", out)
    return r.returncode, r.stderr


SEEN = {"ran": 0, "refused": 0}
REASONS: list = []


@settings(max_examples=500, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenarios())
def test_every_scenario_runs_with_finite_outputs_or_is_refused_on_one_line(s):
    folder = Path(tempfile.mkdtemp(prefix="uavsim-fuzz-"))
    try:
        path = folder / "scenario.toml"
        path.write_text(toml_text(s), encoding="utf-8")
        code, err = _run(path, folder / "out")
        REASONS.append(": ".join(err.split(": ")[3:5])[:70] if code == 2 else str(code))
        if code == 2:
            assert err.count("\n") == 1 and err.startswith("uavsim: error: ") and "Traceback" not in err, err
            assert not (folder / "out").exists() or not (folder / "out" / "episodes.csv").exists()
            SEEN["refused"] += 1
            return
        assert code == 0, (code, err, s)
        SEEN["ran"] += 1
        with open(folder / "out" / "episodes.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows
        for row in rows:
            for column in ("throughput", "reward", "energy_start", "energy_75", "energy_end", "consumption_rate"):
                assert math.isfinite(float(row[column])), (column, row)
            assert abs(int(row["lifetime"])) < 2**53
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_the_fuzzer_reaches_both_outcomes():
    """Runs after the fuzz test (file order): both exits were seen often, so neither side went untested."""
    if SEEN["ran"] + SEEN["refused"] == 0:
        import pytest

        pytest.skip("the fuzz test did not run in this session")
    assert SEEN["ran"] >= 50 and SEEN["refused"] >= 50, SEEN


# ----------------------------------------------------------------------------- plot and animate inputs
# Any damage to the files of an output folder gives exit 0 with finite figure tables, or exit 2 with one line and
# nothing written: a row deleted, repeated or forged, a hostile number in any cell, a file cut anywhere, a manifest
# key of the wrong type, an array of positions.npz damaged or missing.

import numpy as np  # noqa: E402
import pytest  # noqa: E402

FOLDER_FIRE = ["scenarios/dynamic-wildfire.toml", "--runs", "2", "--episodes", "2", "--steps", "40", "--grid", "12",
               "--regions", "9", "--set", "plugin.wildfire.ignitions=[[1, 10]]", "--set", "dynamics.check_every=20",
               "--set", "disaster.every=4", "--quiet", "--positions", "--every", "4"]
HOSTILE_CELLS = ["nan", "inf", "-inf", "1e308", "-1e308", "5e-324", "-5", "-1", "0", "99", str(10**18), "", "x",
                 "=1+1", "'", "1.5", "True", "np.float64(nan)"]
HOSTILE_JSON = [5, -1, 0, 2**70, 1.5, "x", None, [], {}, [{}], True, "=1+1", [0, 0], [1, 2, 3], "runs"]
MANIFEST_KEYS = ["modes", "outputs", "complete", "command", "scenario", "scenario.runs", "scenario.episodes",
                 "scenario.steps", "scenario.uav.count", "scenario.world.grid", "scenario.world.regions",
                 "scenario.name", "scenario.events", "modes.0.mode"]


def _cli(*args) -> tuple[int, str]:
    r = run_main(*args)
    return r.returncode, r.stderr


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = Path(__file__).resolve().parents[2]
    out = tmp_path_factory.mktemp("fuzz-folder") / "rec"
    args = [str(root / a) if a.endswith(".toml") else a for a in FOLDER_FIRE]
    code, err = _cli("run", *args, "--out", out)
    assert code == 0, err
    return out


def _set_json(obj, dotted: str, value):
    parts = dotted.split(".")
    for part in parts[:-1]:
        obj = obj[int(part)] if isinstance(obj, list) else obj.setdefault(part, {})
        if not isinstance(obj, (dict, list)):
            return
    if isinstance(obj, list):
        if obj:
            obj[0] = value
    else:
        obj[parts[-1]] = value


@st.composite
def folder_damage(draw):
    name = draw(st.sampled_from(["episodes.csv", "throughput_over_time.csv", "allocations.csv", "manifest.json"]))
    if name == "manifest.json":
        kind = draw(st.sampled_from(["key", "key", "key", "cut", "brackets"]))
        if kind == "key":
            return name, kind, (draw(st.sampled_from(MANIFEST_KEYS)), draw(st.sampled_from(HOSTILE_JSON)))
        return name, kind, draw(st.integers(0, 100_000))
    kind = draw(st.sampled_from(["cell", "cell", "cell", "delete", "repeat", "cut", "append"]))
    return name, kind, (draw(st.integers(0, 200)), draw(st.integers(0, 20)), draw(st.sampled_from(HOSTILE_CELLS)))


def _damage(path: Path, kind: str, arg) -> None:
    if path.name == "manifest.json":
        if kind == "key":
            m = json.loads(path.read_text())
            _set_json(m, *arg)
            path.write_text(json.dumps(m))
        elif kind == "cut":
            data = path.read_bytes()
            path.write_bytes(data[:arg % (len(data) + 1)])
        else:
            path.write_text("[" * arg)
        return
    line, column, value = arg
    lines = path.read_text().splitlines()
    i = line % len(lines)
    if kind == "cell":
        cells = lines[i].split(",")
        cells[column % len(cells)] = value
        lines[i] = ",".join(cells)
    elif kind == "delete":
        del lines[i]
    elif kind == "repeat":
        lines.insert(i, lines[i])
    elif kind == "append":
        lines.append(",".join([value] * (column + 1)))
    else:
        text = "\n".join(lines)
        path.write_text(text[:(line * 97 + column) % (len(text) + 1)])
        return
    path.write_text("\n".join(lines) + "\n")


def _one_line_or_finite(code: int, err: str, out: Path, before: dict, folder: Path) -> None:
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("uavsim: error: ") and "Traceback" not in err, err
        assert not out.exists(), err
        assert {p: p.stat().st_mtime_ns for p in folder.rglob("*")} == before
        return
    assert code == 0, err
    for table in out.glob("*.csv"):
        with open(table, newline="") as f:
            rows = list(csv.reader(f))[1:]
        for row in rows:
            for value in row[1:]:
                assert math.isfinite(float(value)), (table.name, row)


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(folder_damage())
def test_plot_of_any_damaged_folder_is_finite_or_refused_on_one_line(folder, damage):
    work = Path(tempfile.mkdtemp(prefix="uavsim-fuzz-plot-"))
    try:
        copy = work / "f"
        shutil.copytree(folder, copy)
        name, kind, arg = damage
        _damage(copy / name, kind, arg)
        before = {p: p.stat().st_mtime_ns for p in copy.rglob("*")}
        out = work / "out"
        code, err = _cli("plot", copy, "--format", "png", "--out", out)
        _one_line_or_finite(code, err, out, before, copy)
    finally:
        shutil.rmtree(work, ignore_errors=True)


POSITION_ARRAYS = ["time", "cells", "role", "alive", "flight", "priority", "nodes", "sum_rate", "hazard", "flights"]
HOSTILE_VALUES = [np.nan, np.inf, -np.inf, 1e308, -1.0, -1, 99, 2**15 - 1, 0]
META_KEYS = ["mode", "runs", "every", "grid", "regions", "steps", "episodes", "disaster", "name", "roles",
             "flight_columns"]


@st.composite
def record_damage(draw):
    kind = draw(st.sampled_from(["value", "value", "value", "drop", "meta", "cut"]))
    if kind == "meta":
        return kind, (draw(st.sampled_from(META_KEYS)), draw(st.sampled_from(HOSTILE_JSON)))
    return kind, (draw(st.sampled_from(POSITION_ARRAYS)), draw(st.integers(0, 10**6)),
                  draw(st.sampled_from(HOSTILE_VALUES)))


def _damage_record(path: Path, kind: str, arg) -> None:
    if kind == "cut":
        data = path.read_bytes()
        path.write_bytes(data[:arg[1] % len(data)])
        return
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    if kind == "meta":
        meta = json.loads(str(arrays["meta"]))
        meta[arg[0]] = arg[1]
        arrays["meta"] = np.array(json.dumps(meta))
    elif kind == "drop":
        arrays.pop(f"run0_{arg[0]}", None)
    else:
        a = arrays[f"run0_{arg[0]}"]
        if a.size:
            flat = a.reshape(-1)
            with np.errstate(invalid="ignore", over="ignore"):
                value = arg[2] if a.dtype.kind == "f" else (int(arg[2]) if np.isfinite(arg[2]) else 0)
                flat[arg[1] % a.size] = np.array(value).astype(a.dtype) if a.dtype.kind != "b" else bool(value)
    np.savez_compressed(path, **arrays)


@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(record_damage())
def test_animate_of_any_damaged_record_draws_or_is_refused_on_one_line(folder, damage):
    work = Path(tempfile.mkdtemp(prefix="uavsim-fuzz-animate-"))
    try:
        copy = work / "f"
        shutil.copytree(folder, copy)
        _damage_record(copy / "positions.npz", *damage)
        before = {p: p.stat().st_mtime_ns for p in copy.rglob("*")}
        out = work / "out"
        out.mkdir()
        code, err = _cli("animate", copy, "--out", out / "still.png")
        if code == 2:
            assert err.count("\n") == 1 and err.startswith("uavsim: error: ") and "Traceback" not in err, err
            assert list(out.iterdir()) == [] and {p: p.stat().st_mtime_ns for p in copy.rglob("*")} == before
        else:
            assert code == 0 and (out / "still.png").stat().st_size > 0, err
    finally:
        shutil.rmtree(work, ignore_errors=True)


# ----------------------------------------------------------------------------- sweep files
# A sweep file drawn as the scenarios above are (its base, axes and zipped axes from the same schema keys, mostly
# valid values, sometimes hostile ones, a top-level key of the wrong type or unknown, a base scenario that is not
# there, the TOML text cut or a byte changed) goes through ``uavsim sweep FILE --plan``: every check a sweep makes
# before it starts a cluster (each point opened, each mode's scenario built, the units cut), and no cluster. Exit 0
# prints the plan, one line per point of the grid; exit 2 is one line; nothing is ever written.

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
SWEEPABLE = sorted(k for k in ALL if k not in ("mode", "name"))  # mode is refused as an axis (a case of its own)
HOSTILE_TOP = {"modes": [5, [], [9], [0, 0], ["0"], [1.5], {"a": 1}, [True], [-1], [2**70]],
               "runs": [0, -1, 1.5, "2", 10**30, True], "seed": [-1, 2**70, 1.5, "x"],
               "scenario": [5, "", "missing.toml", ".", "../", "x" * 300, ["a"], "\u0000"],
               "base": [5, [1], "x", {"stepz": 3}], "axes": [5, [1], "x", {"a": {}}, {"learning.epsilon": 0.1}],
               "zip": [3, {"a": [1]}, [5], [{}], [[1]]], "axis": [{"learning.epsilon": [0.1]}], "mdoes": [[0]]}


def _nested(flat: dict) -> dict:
    """``{"a.b": 1}`` as ``{"a": {"b": 1}}`` (a plugin's keys as ``plugin.NAME.KEY`` with NAME kept whole)."""
    out: dict = {}
    for dotted, value in flat.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1] if not dotted.startswith("plugin.") else [parts[0], ".".join(parts[1:-1])]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


@st.composite
def sweep_files(draw) -> tuple[dict, int, tuple]:
    """A sweep file's table, the grid's size its axes give (the plan's point count if it is valid), its damage."""
    rnd = draw(st.randoms(use_true_random=True))
    hostile = lambda: rnd.random() < 1 / 12  # noqa: E731 (as for scenarios: most files are valid)
    doc: dict = {}
    if rnd.random() < 0.3:
        doc["scenario"] = str(draw(st.sampled_from(["default.toml", "part1.toml", "dynamic-wildfire.toml"])))
        doc["scenario"] = f"{SCENARIO_DIR}/{doc['scenario']}" if rnd.random() < 0.5 else doc["scenario"]
    if rnd.random() < 0.7:
        doc["modes"] = draw(st.lists(st.integers(0, 4), min_size=1, max_size=3, unique=True))
    doc["runs"] = draw(SMALL_VALUES["runs"])
    if rnd.random() < 0.3:
        doc["seed"] = draw(SMALL_VALUES["seed"])
    base = {k: draw(SMALL_VALUES[k]) for k in ("episodes", "steps", "world.grid", "world.regions", "uav.count")}
    for k in draw(st.lists(st.sampled_from(SWEEPABLE), max_size=3, unique=True)):
        base[k] = draw(value_for(k, ALL[k], hostile()))
    keys = draw(st.lists(st.sampled_from(SWEEPABLE), min_size=1, max_size=4, unique=True))
    def values(k: str, n: int) -> list:
        """Up to ``n`` values, distinct as an axis must give them (a repeat is dropped), one in 30 hostile."""
        out: list = []
        for _ in range(n):
            v = draw(value_for(k, ALL[k], rnd.random() < 1 / 30))
            if repr(v) not in map(repr, out):
                out.append(v)
        return out

    size = 1
    axes = {}
    for k in keys[:2]:
        axes[k] = values(k, draw(st.integers(0 if hostile() else 1, 3)))
        size *= len(axes[k])
    doc["axes"] = _nested(axes) if rnd.random() < 0.3 else axes
    if len(keys) > 2 and rnd.random() < 0.5:
        n = draw(st.integers(1, 3))
        group = {k: values(k, n) for k in keys[2:]}
        if hostile():
            group[keys[2]].append(group[keys[2]][0])  # unequal lengths
        doc["zip"] = [group]
        size *= min(len(v) for v in group.values())  # unequal lengths are refused
    for k in [k for k in base if any(k == a or k.startswith(a + ".") or a.startswith(k + ".") for a in keys)]:
        del base[k]  # a key in [base] and on an axis: the axis's value wins (not what this fuzz is after)
    doc["base"] = _nested(base)
    if rnd.random() < 0.12:
        key = draw(st.sampled_from(sorted(HOSTILE_TOP)))
        doc[key] = draw(st.sampled_from(HOSTILE_TOP[key]))
    damage = rnd.choice(["cut", "byte"]) if rnd.random() < 0.1 else None
    return doc, size, (damage, rnd.randrange(10**6))


def _sweep_text(doc: dict, damage: str | None, position: int) -> bytes:
    """The file's TOML, cut at ``position`` or with the byte there replaced (``damage``), else whole."""
    data = toml_text(doc).encode("utf-8")
    if damage == "cut":
        return data[:position % (len(data) + 1)]
    if damage == "byte":
        i = position % max(1, len(data))
        return data[:i] + bytes([position % 256]) + data[i + 1:]
    return data


SWEEP_SEEN = {"planned": 0, "refused": 0}


@settings(max_examples=200, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(sweep_files())
def test_every_sweep_file_is_planned_or_refused_on_one_line(drawn):
    doc, size, damage = drawn
    folder = Path(tempfile.mkdtemp(prefix="uavsim-fuzz-sweep-"))
    try:
        (folder / "sub").mkdir()
        for name in ("default.toml", "part1.toml", "dynamic-wildfire.toml"):
            shutil.copy(SCENARIO_DIR / name, folder / name)  # a relative `scenario = "default.toml"` finds it
        path = folder / "sweep.toml"
        path.write_bytes(_sweep_text(doc, *damage))
        out = folder / "out"
        r = run_main("sweep", path, "--plan", "--workers", "2", "--out", out)
        code, err, stdout = r.returncode, r.stderr, r.stdout
        assert not out.exists(), (code, err)
        if code == 2:
            assert err.count("\n") == 1 and err.startswith("uavsim: error: ") and "Traceback" not in err, err
            named = err[len("uavsim: error: "):]
            assert named.startswith((f"{path}: ", f"{folder}", f"{SCENARIO_DIR}", "<command line>: ")), err
            assert stdout == "", stdout
            SWEEP_SEEN["refused"] += 1
            return
        assert code == 0 and err == "", (code, err, doc)
        lines = stdout.splitlines()
        assert lines[0].startswith(f"ok: {path}: {size} point"), (lines[0], size)
        assert [line.split(":")[0] for line in lines[1:]] == [f"point {i}" for i in range(size)]
        SWEEP_SEEN["planned"] += 1
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_the_sweep_fuzzer_reaches_both_outcomes():
    if SWEEP_SEEN["planned"] + SWEEP_SEEN["refused"] == 0:
        pytest.skip("the sweep fuzz test did not run in this session")
    assert SWEEP_SEEN["planned"] >= 30 and SWEEP_SEEN["refused"] >= 30, SWEEP_SEEN
