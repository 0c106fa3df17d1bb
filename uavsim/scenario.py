"""Scenarios: TOML files or plain dicts, checked against one schema.

A scenario is resolved into a plain ``dict`` holding every key of
:data:`SCHEMA` (defaults filled in, ``grid`` and ``regions`` normalised to
pairs). Anything wrong raises :class:`ScenarioError`, whose message names the
source, the key and the reason on one line.
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable

from .registry import EXTENSION_POINTS


def _one_line(text: str) -> str:
    """``text`` with every non-printable character escaped, so that a message stays on one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class ScenarioError(ValueError):
    """An invalid scenario: ``source: key: reason``, always on one line."""

    def __init__(self, source: str, key: str, reason: str) -> None:
        self.source, self.key, self.reason = source, key, reason
        where = f"{_one_line(source)}: {_one_line(key)}" if key else _one_line(source)
        super().__init__(f"{where}: {_one_line(reason)}")


@dataclass(frozen=True)
class Key:
    """One scenario key: its type, default, unit, description and range check."""

    kind: str  # int, float, str, bool, pair, point, floats, strings, table
    default: Any
    doc: str
    unit: str = ""
    check: Callable[[Any], str | None] | None = None


def _positive(v):
    return None if v > 0 else "must be > 0"


def _nonneg(v):
    return None if v >= 0 else "must be >= 0"


def _unit(v):
    return None if 0 <= v <= 1 else "must be in [0, 1]"


def _alpha(v):
    return None if 0 < v <= 1 else "must be in (0, 1]"


def _decay(v):
    return None if 0 < v <= 1 else "must be in (0, 1]"


def _gamma(v):
    return None if 0 <= v < 1 else "must be in [0, 1)"


def _one_of(*options):
    def check(v):
        return None if v in options else f"must be one of {', '.join(map(repr, options))}"

    return check


def _pair_positive(v):
    return None if all(x > 0 for x in v) else "must be positive"


SCHEMA: dict[str, Any] = {
    "name": Key("str", "default", "label written to the manifest"),
    "seed": Key("int", 1, "the scenario's single seed (topology and every run's streams)", check=_nonneg),
    "mode": Key("int", 0, "preset of strategies (SPEC 7); keys under [strategies] override it", check=_nonneg),
    "runs": Key("int", 5, "independent runs (the paper's iterations)", check=_positive),
    "episodes": Key("int", 40, "episodes per run", check=_positive),
    "steps": Key("int", 600, "slots per episode", "slots", _positive),
    "plugins": Key("strings", [], "extra plugin modules to import and register (like -p)"),
    "world": {
        "grid": Key("pair", [27, 27], "grid side G or [L1, L2]", "cells", _pair_positive),
        "regions": Key("pair", [3, 3], "number of regions M (a perfect square) or [Mx, My]", "", _pair_positive),
        "cell_m": Key("float", 1.0, "cell edge", "m", _positive),
        "h_uav": Key("float", 10.0, "UAV altitude", "cells", _nonneg),
        "nodes": Key("str", "default", "placement of PT, PR, EC: 'default' (authors' code) or 'random' (from the seed)",
                     check=_one_of("default", "random")),
        "pt": Key("point", None, "primary transmitter [x, y, z]; overrides 'nodes'", "cells"),
        "pr": Key("point", None, "primary receiver [x, y, z]; overrides 'nodes'", "cells"),
        "ec": Key("point", None, "emergency centre [x, y, z]; overrides 'nodes'", "cells"),
    },
    "uav": {
        "count": Key("int", 5, "number of UAVs N (one relays, N-1 sense)", check=lambda v: None if v >= 2 else "must be >= 2"),
        "energy_min": Key("float", 4000.0, "lower bound of the initial energy draw", "J", _nonneg),
        "energy_max": Key("float", 5000.0, "upper bound of the initial energy draw", "J", _nonneg),
    },
    "radio": {
        "p_pt_mw": Key("float", 10.0, "primary transmitter power P_PT", "mW", _nonneg),
        "p_uav_mw": Key("float", 20.0, "UAV transmit power P_U", "mW", _nonneg),
        "noise_nw": Key("float", 1.0, "noise power sigma^2 at every receiver", "nW", _positive),
        "path_loss_exponent": Key("float", 2.0, "path-loss exponent n in |h|^2 = d^-n", "", _positive),
        "fading": Key("str", "rayleigh", "slow Rayleigh fading on PT-relay and relay-PR: 'rayleigh' or 'none'",
                      check=_one_of("rayleigh", "none")),
        "coherence_slots": Key("int", 0, "slots a fading draw lasts; 0 = one episode", "slots", _nonneg),
    },
    "energy": {
        "flight_j": Key("float", 10.0, "Psi_flight, energy per hop of a flight between regions", "J/hop", _nonneg),
        "move_j": Key("float", 1.0, "Psi_move, energy per RL move inside a region", "J/move", _nonneg),
        "tx_j": Key("float", 0.5, "psi_tx, energy per transmission (one per slot)", "J/slot", _positive),
    },
    "priority": {
        "map": Key("floats", None, "priority of each region (M values >= 0); default 1/distance to the EC"),
    },
    "learning": {
        "alpha": Key("float", 0.1, "learning rate", "", _alpha),
        "gamma": Key("float", 0.3, "discount factor", "", _gamma),
        "epsilon": Key("float", 0.1, "exploration probability", "", _unit),
        "epsilon_decay": Key("float", 1.0, "per-episode factor: epsilon_e = max(epsilon_min, epsilon * "
                             "epsilon_decay^e); 1 = constant (the paper)", "", _decay),
        "epsilon_min": Key("float", 0.0, "floor of the decaying epsilon, in [0, epsilon]", "", _unit),
        "beta1": Key("float", 1.0, "reward: moved and the rate rose"),
        "beta2": Key("float", 0.0, "reward: stayed"),
        "beta3": Key("float", -1.0, "reward: moved and the rate did not rise"),
    },
    "dynamics": {
        "tau": Key("float", 0.2, "re-allocation threshold on the dynamicity level", "", _nonneg),
        "check_every": Key("int", 0, "slots between dynamicity checks; 0 = at every episode start", "slots", _nonneg),
        "speed": Key("float", 0.0, "cells per slot of a flight to a new region; 0 = instantaneous", "cells/slot",
                     _nonneg),
        "w_priority": Key("float", 1.0, "weight of the priority-map change (total-variation distance)", "", _nonneg),
        "w_displacement": Key("float", 1.0, "weight of PT/PR displacement (cells / grid diagonal)", "", _nonneg),
        "w_fleet": Key("float", 1.0, "weight of fleet changes (failures and joins / N)", "", _nonneg),
    },
    "disaster": {
        "model": Key("str", None, "disaster model plugin that sets the region priorities, e.g. 'wildfire'"),
        "every": Key("int", 10, "slots between two steps of the disaster model", "slots", _positive),
    },
    "events": Key("events", [], "scheduled or random events, one [[events]] table each"),
    "strategies": {point: Key("str", None, f"strategy for {doc}") for point, doc in EXTENSION_POINTS.items()},
    "plugin": Key("table", {}, "free-form settings for plugins, one table per plugin"),
}


def defaults() -> dict:
    """The schema's defaults as a scenario dict (not the embedded default scenario)."""

    def walk(schema):
        return {k: (walk(v) if isinstance(v, dict) else copy.deepcopy(v.default)) for k, v in schema.items()}

    return walk(SCHEMA)


def _type_name(kind: str) -> str:
    return {
        "int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
        "pair": "a positive integer or a list of two", "point": "a list of three numbers [x, y, z]",
        "floats": "a list of numbers", "strings": "a list of strings", "table": "a table",
        "events": "a list of [[events]] tables",
    }[kind]


def _coerce(kind: str, value: Any, key: str):
    """Return the value in canonical form, or raise ValueError with a reason."""
    bad = ValueError(f"must be {_type_name(kind)}, got {type(value).__name__} {value!r}")
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        if not math.isfinite(value):
            raise ValueError(f"must be finite, got {value!r}")
        return float(value)
    if kind == "str":
        if not isinstance(value, str):
            raise bad
        return value
    if kind == "pair":
        if isinstance(value, int) and not isinstance(value, bool):
            if value <= 0:
                raise ValueError(f"must be positive, got {value!r}")
            if key == "regions":
                side = math.isqrt(value) if value > 0 else 0
                if side * side != value:
                    raise ValueError(f"{value} regions is not a perfect square; give [Mx, My] instead")
                return [side, side]
            return [value, value]
        if (isinstance(value, list) and len(value) == 2
                and all(isinstance(x, int) and not isinstance(x, bool) for x in value)):
            return list(value)
        raise bad
    if kind == "point":
        if value is None:
            return None
        if (isinstance(value, list) and len(value) == 3
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
            return [float(x) for x in value]
        raise bad
    if kind == "floats":
        if value is None:
            return None
        if isinstance(value, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            return [float(x) for x in value]
        raise bad
    if kind == "strings":
        if isinstance(value, list) and all(isinstance(x, str) for x in value):
            return list(value)
        raise bad
    if kind == "table":
        if isinstance(value, dict):
            return copy.deepcopy(value)
        raise bad
    if kind == "events":
        if isinstance(value, list) and all(isinstance(e, dict) for e in value):
            return copy.deepcopy(value)
        raise bad
    raise AssertionError(kind)


def _leaf_keys(schema: dict, prefix: str = "") -> list[str]:
    """Every dotted key of ``schema``: ``["name", ..., "world.grid", ...]``."""
    out = []
    for k, v in schema.items():
        out += _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]
    return out


def _unknown_key_hint(k: str, schema: dict, prefix: str) -> str:
    """`` (did you mean 'x'?)``: the nearest key at this level, else a key of that name elsewhere."""
    near = difflib.get_close_matches(k, list(schema), n=1)
    if near:
        return f" (did you mean '{prefix}{near[0]}'?)"
    # A key put in the wrong table (``alpha`` at the top level): offer the dotted key it resembles.
    leaves = _leaf_keys(SCHEMA)
    by_last = {}
    for dotted in leaves:
        by_last.setdefault(dotted.rsplit(".", 1)[-1], dotted)
    near = difflib.get_close_matches(k, list(by_last), n=1, cutoff=0.8)
    if near:
        return f" (did you mean '{by_last[near[0]]}'?)"
    return f" (valid: {', '.join(prefix + name for name in schema)})"


def _merge(schema: dict, base: dict, given: dict, source: str, prefix: str = "") -> None:
    if not isinstance(given, dict):
        raise ScenarioError(source, prefix.rstrip(".") or "(top level)",
                            f"must be a table, got {type(given).__name__} {given!r}")
    for k, v in given.items():
        key = prefix + k
        if k not in schema:
            raise ScenarioError(source, key, f"unknown key{_unknown_key_hint(k, schema, prefix)}")
        spec = schema[k]
        if isinstance(spec, dict):
            _merge(spec, base[k], v, source, key + ".")
            continue
        try:
            value = _coerce(spec.kind, v, k)
        except ValueError as exc:
            raise ScenarioError(source, key, str(exc)) from None
        if spec.check is not None and value is not None:
            reason = spec.check(value)
            if reason:
                raise ScenarioError(source, key, f"{reason}, got {v!r}")
        if spec.kind == "table" and isinstance(base.get(k), dict):
            # [plugin.*] settings merge: an override of one parameter keeps the others.
            value = deep_update(copy.deepcopy(base[k]), value)
        base[k] = value


def _check_whole(s: dict, source: str) -> None:
    """Constraints between keys."""
    w = s["world"]
    (l1, l2), (mx, my) = w["grid"], w["regions"]
    if l1 % mx or l2 % my:
        raise ScenarioError(source, "world.regions",
                            f"a {l1}x{l2} grid cannot be cut into {mx}x{my} equal regions")
    m, n = mx * my, s["uav"]["count"]
    if m < n:
        raise ScenarioError(source, "world.regions",
                            f"{m} regions are fewer than the {n} UAVs need (one region per UAV)")
    if s["uav"]["energy_min"] > s["uav"]["energy_max"]:
        raise ScenarioError(source, "uav.energy_min", "must not exceed uav.energy_max")
    learn = s["learning"]
    if learn["epsilon_min"] > learn["epsilon"]:
        raise ScenarioError(source, "learning.epsilon_min",
                            f"must not exceed learning.epsilon ({learn['epsilon']:g}), got {learn['epsilon_min']!r}")
    pmap = s["priority"]["map"]
    if pmap is not None:
        if len(pmap) != m:
            raise ScenarioError(source, "priority.map", f"needs {m} values (one per region), got {len(pmap)}")
        if any(p < 0 for p in pmap):
            raise ScenarioError(source, "priority.map", "priorities must be >= 0")
    h = w["h_uav"]
    for node in ("pt", "pr", "ec"):
        reason = _at_uav_cell(w[node], (l1, l2), h)
        if reason:
            raise ScenarioError(source, f"world.{node}", reason)
    if h == 0 and w["nodes"] == "default" and any(w[n] is None for n in ("pt", "pr")):
        # The authors' PT (0, L2/2, 0) and PR (3 L1/4, L2/2, 0) are ground nodes among the UAV cells
        # (on a cell when L2 is even): at altitude 0 a UAV would sit on, or next to, them.
        pt, pr = (0, l2 / 2, 0), (3 * l1 / 4, l2 / 2, 0)
        where = ", ".join(f"{n.upper()} at ({_num(p[0])}, {_num(p[1])}, 0)"
                          for n, p in (("pt", pt), ("pr", pr)) if w[n] is None)
        raise ScenarioError(source, "world.h_uav",
                            f"must be > 0 with the default PT/PR positions ({where} among the UAV cells); "
                            "place world.pt and world.pr explicitly to fly at altitude 0")
    for k, name in enumerate(s["plugins"]):
        if not is_module_name(name):
            raise ScenarioError(source, f"plugins[{k}]", f"{name!r} is not a module name (like 'package.module')")
    for name, params in s["plugin"].items():
        if not isinstance(params, dict):
            raise ScenarioError(source, f"plugin.{name}",
                                f"must be a table of parameters ([plugin.{name}]), got "
                                f"{type(params).__name__} {params!r}")


def is_module_name(name) -> bool:
    """Whether ``name`` can be imported as an absolute module name (``a.b.c``)."""
    return isinstance(name, str) and all(part.isidentifier() for part in name.split("."))


def _num(x: float) -> str:
    return f"{x:g}"


def _at_uav_cell(p, grid, h_uav: float) -> str | None:
    """Why a node at ``p`` cannot be used: exactly at a UAV cell at the UAVs' altitude (distance 0)."""
    if p is None or p[2] != h_uav or not (float(p[0]).is_integer() and float(p[1]).is_integer()):
        return None
    if not (0 <= p[0] < grid[0] and 0 <= p[1] < grid[1]):
        return None
    what = "a ground node" if h_uav == 0 else "a node"
    return (f"{what} at [{_num(p[0])}, {_num(p[1])}, {_num(p[2])}] is exactly at the UAV cell "
            f"({int(p[0])}, {int(p[1])}) at altitude world.h_uav = {_num(h_uav)}: distance 0")


#: Event kinds and their keys (besides ``kind``, ``time`` and ``rate``): key -> schema kind.
EVENT_KINDS: dict[str, dict[str, str]] = {
    "move_pt": {"to": "point"},  # PT relocates to ``to``, or to a random ground point without it
    "move_pr": {"to": "point"},  # PR likewise
    "uav_failure": {"uav": "uav"},  # a UAV (index, "relay" or "random"; default "random") fails
    "uav_join": {"cell": "cell", "energy": "float"},  # a new UAV appears (default: random cell, energy)
    "priority": {"map": "floats"},  # the region priorities change to ``map``
}
EVENT_DOC = {
    "kind": "one of " + ", ".join(EVENT_KINDS),
    "time": "slot of the mission (episode * steps + slot) at which it happens",
    "rate": "instead of time: probability per slot, drawn from the run's stream",
}


def check_events(s: dict, source: str) -> None:
    """Each ``[[events]]`` table: a known kind, a time inside the schedule or a rate, valid keys."""
    end = s["episodes"] * s["steps"]
    m = s["world"]["regions"][0] * s["world"]["regions"][1]
    grid = s["world"]["grid"]
    for k, ev in enumerate(s["events"]):
        where = f"events[{k}]"
        kind = ev.get("kind")
        if kind not in EVENT_KINDS:
            near = difflib.get_close_matches(str(kind), list(EVENT_KINDS), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ScenarioError(source, f"{where}.kind",
                                f"unknown event kind {kind!r}{hint}; known: {', '.join(EVENT_KINDS)}")
        allowed = {"kind", "time", "rate", *EVENT_KINDS[kind]}
        for key in ev:
            if key not in allowed:
                near = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f" (did you mean '{where}.{near[0]}'?)" if near else f" (valid: {', '.join(sorted(allowed))})"
                raise ScenarioError(source, f"{where}.{key}", f"unknown key for a {kind} event{hint}")
        if ("time" in ev) == ("rate" in ev):
            raise ScenarioError(source, where, "needs exactly one of 'time' (a slot) or 'rate' (per slot)")
        if kind == "uav_join" and "rate" in ev:
            raise ScenarioError(source, f"{where}.rate", "a uav_join needs a fixed 'time' (each join adds one UAV)")
        if kind == "priority" and "map" not in ev:
            raise ScenarioError(source, f"{where}.map", "a priority event needs the new map (one value per region)")
        if "time" in ev:
            t = ev["time"]
            if isinstance(t, bool) or not isinstance(t, int):
                raise ScenarioError(source, f"{where}.time", f"must be an integer slot, got {t!r}")
            if not 0 <= t < end:
                raise ScenarioError(source, f"{where}.time",
                                    f"slot {t} is outside the schedule (0 .. {end - 1} = episodes x steps - 1)")
        else:
            r = ev["rate"]
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 <= r <= 1:
                raise ScenarioError(source, f"{where}.rate", f"must be a probability in [0, 1], got {r!r}")
        for key, kind_of in EVENT_KINDS[kind].items():
            if key not in ev:
                continue
            v = ev[key]
            if kind_of == "point":
                ev[key] = _coerce_or_raise("point", v, source, f"{where}.{key}")
                reason = _at_uav_cell(ev[key], grid, s["world"]["h_uav"])
                if reason:
                    raise ScenarioError(source, f"{where}.{key}", reason)
            elif kind_of == "floats":
                ev[key] = _coerce_or_raise("floats", v, source, f"{where}.{key}")
                if len(ev[key]) != m or any(p < 0 for p in ev[key]):
                    raise ScenarioError(source, f"{where}.{key}", f"needs {m} priorities >= 0 (one per region)")
            elif kind_of == "float":
                ev[key] = _coerce_or_raise("float", v, source, f"{where}.{key}")
                if ev[key] < 0:
                    raise ScenarioError(source, f"{where}.{key}", f"must be >= 0, got {v!r}")
            elif kind_of == "cell":
                ok = (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                                   for x in v))
                if not ok or not (0 <= v[0] < grid[0] and 0 <= v[1] < grid[1]):
                    raise ScenarioError(source, f"{where}.{key}", f"must be a cell [x, y] of the grid, got {v!r}")
            elif kind_of == "uav":
                # UAVs that join later take the indices after the initial fleet.
                n = s["uav"]["count"] + sum(1 for e in s["events"] if e.get("kind") == "uav_join")
                if not (v in ("relay", "random") or (isinstance(v, int) and not isinstance(v, bool) and 0 <= v < n)):
                    raise ScenarioError(source, f"{where}.{key}", f"must be a UAV index 0..{n - 1}, 'relay' or "
                                        f"'random', got {v!r}")


def _coerce_or_raise(kind: str, value, source: str, key: str):
    try:
        return _coerce(kind, value, key)
    except ValueError as exc:
        raise ScenarioError(source, key, str(exc)) from None


def resolve(given: dict | None = None, source: str = "<dict>", base: dict | None = None) -> dict:
    """Check ``given`` against the schema and fill in defaults (from ``base`` if given)."""
    s = copy.deepcopy(base) if base is not None else defaults()
    _merge(SCHEMA, s, given or {}, source)
    _check_whole(s, source)
    check_events(s, source)
    return s


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file, turning every way it can fail into a :class:`ScenarioError`."""
    p = Path(path)
    src = str(path)
    if not p.exists():
        raise ScenarioError(src, "", "no such file")
    if p.is_dir():
        raise ScenarioError(src, "", "is a directory, not a scenario file")
    if not p.is_file():
        raise ScenarioError(src, "", "not a regular file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(src, "", f"cannot be read ({exc.strerror})") from None
    if not raw.strip():
        raise ScenarioError(src, "", "empty file")
    if b"\x00" in raw:
        raise ScenarioError(src, "", "binary file, not TOML")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(src, "", "not UTF-8 text, not TOML") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(src, "", f"malformed TOML ({exc})") from None


def default_scenario() -> dict:
    """The embedded default scenario (the paper's Part-1 setting, scaled down)."""
    text = resources.files("uavsim").joinpath("default.toml").read_text(encoding="utf-8")
    return resolve(tomllib.loads(text), "<default scenario>")


def load(scenario: str | Path | dict | None = None) -> dict:
    """Resolve a scenario from a TOML path, a dict, or ``None`` (the default)."""
    if scenario is None:
        return default_scenario()
    if isinstance(scenario, dict):
        return resolve(scenario, "<dict>")
    return resolve(read_toml(scenario), str(scenario))


def parse_value(text: str):
    """A command-line value as TOML (``32``, ``[4, 4]``, ``true``), else as a plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def nest(dotted: str, value) -> dict:
    """``nest("world.grid", 32) == {"world": {"grid": 32}}``."""
    out: dict = {}
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def deep_update(base: dict, extra: dict) -> dict:
    """Merge nested dicts: ``extra``'s leaves replace ``base``'s, other keys stay."""
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            deep_update(base[k], v)
        else:
            base[k] = v
    return base


def apply_overrides(scenario: dict, overrides: dict, source: str = "<command line>") -> dict:
    """Apply nested ``overrides`` to a resolved scenario, checking them like a file."""
    return resolve(overrides, source, base=scenario)
