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


class ScenarioError(ValueError):
    """An invalid scenario: ``source: key: reason``."""

    def __init__(self, source: str, key: str, reason: str) -> None:
        self.source, self.key, self.reason = source, key, reason
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {reason}")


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
        "beta1": Key("float", 1.0, "reward: moved and the rate rose"),
        "beta2": Key("float", 0.0, "reward: stayed"),
        "beta3": Key("float", -1.0, "reward: moved and the rate did not rise"),
    },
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
    raise AssertionError(kind)


def _merge(schema: dict, base: dict, given: dict, source: str, prefix: str = "") -> None:
    if not isinstance(given, dict):
        raise ScenarioError(source, prefix.rstrip(".") or "(top level)", "must be a table")
    for k, v in given.items():
        key = prefix + k
        if k not in schema:
            near = difflib.get_close_matches(k, list(schema), n=1)
            hint = f" (did you mean '{prefix}{near[0]}'?)" if near else f" (valid: {', '.join(schema)})"
            raise ScenarioError(source, key, f"unknown key{hint}")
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
    pmap = s["priority"]["map"]
    if pmap is not None:
        if len(pmap) != m:
            raise ScenarioError(source, "priority.map", f"needs {m} values (one per region), got {len(pmap)}")
        if any(p < 0 for p in pmap):
            raise ScenarioError(source, "priority.map", "priorities must be >= 0")
    if w["h_uav"] == 0:
        for node in ("pt", "pr", "ec"):
            p = w[node]
            if p is not None and p[2] == 0 and float(p[0]).is_integer() and float(p[1]).is_integer() \
                    and 0 <= p[0] < l1 and 0 <= p[1] < l2:
                raise ScenarioError(source, f"world.{node}",
                                    "a ground node under a UAV cell with world.h_uav = 0 has distance 0")
        if w["nodes"] == "default" and any(w[n] is None for n in ("pt", "pr")):
            raise ScenarioError(source, "world.h_uav",
                                "must be > 0 with the default PT/PR positions (they lie on grid cells)")


def resolve(given: dict | None = None, source: str = "<dict>", base: dict | None = None) -> dict:
    """Check ``given`` against the schema and fill in defaults (from ``base`` if given)."""
    s = copy.deepcopy(base) if base is not None else defaults()
    _merge(SCHEMA, s, given or {}, source)
    _check_whole(s, source)
    return s


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file, turning every way it can fail into a :class:`ScenarioError`."""
    p = Path(path)
    src = str(path)
    if not p.exists():
        raise ScenarioError(src, "", "no such file")
    if not p.is_file():
        raise ScenarioError(src, "", "not a file")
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
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict) and k != "plugin":
            deep_update(base[k], v)
        else:
            base[k] = v
    return base


def apply_overrides(scenario: dict, overrides: dict, source: str = "<command line>") -> dict:
    """Apply nested ``overrides`` to a resolved scenario, checking them like a file."""
    return resolve(overrides, source, base=scenario)
