"""Scenarios: TOML files or plain dicts, checked against one schema.

A scenario is checked as a plain ``dict`` and resolved into a frozen, typed
object (:mod:`uavsim.scenario.typed`) holding every key of :data:`SCHEMA`
(defaults filled in, ``grid`` and ``regions`` normalised to pairs) and the
plugins' declared parameters. Anything wrong raises :class:`ScenarioError`,
whose message names the source, the key and the reason on one line.
"""

from __future__ import annotations

import copy
import difflib
import math
import sys
import tomllib
import weakref
from importlib import resources
from pathlib import Path
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from uavsim.plugin.params import Key, ParameterSet, available, coerce, number_text
from uavsim.plugin.errors import ScenarioError, show
from uavsim.plugin.protocol import EXTENSION_POINTS
from uavsim.scenario.typed import Section, build, frozen

if TYPE_CHECKING:  # the classes as an editor sees them: classes.pyi, made from the same shape
    from uavsim.scenario.classes import Scenario
else:
    #: A resolved scenario (``s.world.grid``, ``s.to_dict()``); its classes are made from :func:`shape`.
    Scenario = Section


#: Bounds in which the model's arithmetic is exact and finite (docs/guide/scenarios.md#bounds derives them).
MAX_SIDE = 100_000  # grid side, cells: coordinates and hop counts stay small integers
MAX_UAVS = 100_000
MAX_RUNS = 10**6
MAX_EPISODES = 10**6
MAX_STEPS = 10**9
MAX_MISSION = 2**40  # episodes x steps: slot times t and t + 1/2 are exact doubles (< 2^52)
MAX_SEED = 2**64 - 1
MAX_SHADOWING_DB = 40.0  # dB; urban shadowing is 4-12 dB, 40 dB is a wall
MAX_SHADOWING_CELLS = 1000.0  # cells; a field correlated over more is flat across any region
MAX_MODE = 10**6
MAX_ENERGY = 1e9  # J; with tx_j >= 1e-6 a lifetime E / psi_tx < 2^53 is an exact integer
MIN_TX = 1e-6  # J per transmission
MAX_COST = 1e9  # J per hop or move
MAX_POWER = 1e9  # mW
MIN_NOISE, MAX_NOISE = 1e-9, 1e9  # nW: with the powers, an SNR stays below 1e90
MAX_COORD = 1e6  # cells, for every node coordinate
MIN_NODE_DISTANCE = 1e-3  # cells from any UAV cell at the UAVs' altitude: the path gain stays finite
MAX_WEIGHT = 1e6  # priorities, dynamicity weights and thresholds, rewards
MAX_NAME = 256  # characters of ``name``
MAX_PLUGINS = 100
MAX_EVENTS = 10_000
MAX_FILE_BYTES = 1 << 20  # a scenario file larger than 1 MiB is refused unread
MAX_DEPTH = 16  # tables and lists nested deeper than this are refused


def _bounded(kind, default, doc, unit="", low=None, high=None, **kw) -> Key:
    return Key(kind, default, doc, unit, low=low, high=high, **kw)


def _one_of(*options):
    def check(v):
        return None if v in options else f"must be one of {', '.join(map(repr, options))}"

    check.options = options  # the names, for the JSON Schema (uavsim.scenario.json_schema)
    return check


SCHEMA: dict[str, Any] = {
    "name": Key("str", "default", "label written to the manifest and the figures' titles", max_items=MAX_NAME),
    "seed": _bounded("int", 1, "the scenario's single seed (topology and every run's streams)", low=0,
                     high=MAX_SEED),
    "mode": _bounded("int", 0, "preset of strategies (docs/model.md#modes); keys under [strategies] override it",
                     low=0, high=MAX_MODE),
    "runs": _bounded("int", 5, "independent runs (the paper's iterations)", low=0, low_open=True, high=MAX_RUNS),
    "episodes": _bounded("int", 40, "episodes per run", low=0, low_open=True, high=MAX_EPISODES),
    "steps": _bounded("int", 600, "slots per episode", "slots", low=0, low_open=True, high=MAX_STEPS),
    "plugins": Key("strings", [], "plugin modules the scenario needs; they must be registered already "
                   "(entry points or -p): a scenario never imports code", max_items=MAX_PLUGINS),
    "world": {
        "grid": _bounded("pair", [27, 27], "grid side G or [L1, L2]", "cells", low=0, low_open=True, high=MAX_SIDE),
        "regions": _bounded("pair", [3, 3], "number of regions M (a perfect square) or [Mx, My]", low=0,
                            low_open=True, high=MAX_SIDE),
        "cell_m": _bounded("float", 1.0, "cell edge", "m", low=1e-3, high=1e4),
        "h_uav": _bounded("float", 10.0, "UAV altitude", "cells", low=0, high=1e5),
        "nodes": Key("str", "default", "placement of PT, PR, EC: 'default' (authors' code) or 'random' (from the seed)",
                     check=_one_of("default", "random")),
        "pt": _bounded("point", None, "primary transmitter [x, y, z]; overrides 'nodes'", "cells", low=-MAX_COORD,
                       high=MAX_COORD, interval=True),
        "pr": _bounded("point", None, "primary receiver [x, y, z]; overrides 'nodes'", "cells", low=-MAX_COORD,
                       high=MAX_COORD, interval=True),
        "ec": _bounded("point", None, "emergency centre [x, y, z]; overrides 'nodes'", "cells", low=-MAX_COORD,
                       high=MAX_COORD, interval=True),
    },
    "uav": {
        "count": _bounded("int", 5, "number of UAVs N (one relays, N-1 sense)", low=2, high=MAX_UAVS),
        "energy_min": _bounded("float", 4000.0, "lower bound of the initial energy draw", "J", low=0, high=MAX_ENERGY),
        "energy_max": _bounded("float", 5000.0, "upper bound of the initial energy draw", "J", low=0, high=MAX_ENERGY),
    },
    "radio": {
        "p_pt_mw": _bounded("float", 10.0, "primary transmitter power P_PT", "mW", low=0, high=MAX_POWER),
        "p_uav_mw": _bounded("float", 20.0, "UAV transmit power P_U", "mW", low=0, high=MAX_POWER),
        "noise_nw": _bounded("float", 1.0, "noise power sigma^2 at every receiver", "nW", low=MIN_NOISE,
                             high=MAX_NOISE),
        "path_loss_exponent": _bounded("float", 2.0, "path-loss exponent n in |h|^2 = d^-n", "", low=0.1, high=10.0),
        "fading": Key("str", "rayleigh", "slow Rayleigh fading on PT-relay and relay-PR: 'rayleigh' or 'none'",
                      check=_one_of("rayleigh", "none")),
        "coherence_slots": _bounded("int", 0, "slots a fading draw lasts; 0 = one episode", "slots", low=0,
                                    high=MAX_MISSION),
        "sensing_link": Key("str", "direct", "a sensing UAV's rate (docs/model.md#channel): 'direct' (one hop to the "
                            "EC, the time share lambda_i of the second half-slot, eq:R_SE) or 'two-hop' (the authors' "
                            "code: amplify-and-forward from radio.source through the UAV to the EC, no time shares)",
                            check=_one_of("direct", "two-hop")),
        "source": _bounded("point", None, "the sensed source node of 'two-hop' [x, y, z]; default (-5, L2/2, h_uav), "
                           "where the authors' code puts it", "cells", low=-MAX_COORD, high=MAX_COORD, interval=True),
        "p_source_mw": _bounded("float", 20.0, "the source node's power P_S on source -> UAV ('two-hop')", "mW",
                                low=0, high=MAX_POWER),
        "p_uav_ec_mw": _bounded("float", None, "a sensing UAV's power on its link to the EC; default P_U "
                                "(radio.p_uav_mw)", "mW", low=0, high=MAX_POWER),
        "shadowing_db": _bounded("float", 0.0, "standard deviation of the terrain's log-normal shadowing on every "
                                 "link of a UAV over a cell (docs/model.md#shadowing); 0: none", "dB", low=0,
                                 high=MAX_SHADOWING_DB),
        "shadowing_cells": _bounded("float", 2.0, "the shadowing field's correlation length: the standard deviation "
                                    "of the Gaussian kernel that smooths it; 0: independent cells", "cells", low=0,
                                    high=MAX_SHADOWING_CELLS),
        "shadowing_seed": _bounded("int", 0, "the terrain's own seed: every scenario seed and run flies over the same "
                                   "shadowing field", low=0, high=MAX_SEED),
    },
    "energy": {
        "flight_j": _bounded("float", 10.0, "Psi_flight, energy per hop of a flight between regions", "J/hop", low=0,
                             high=MAX_COST),
        "move_j": _bounded("float", 1.0, "Psi_move, energy per RL move inside a region", "J/move", low=0,
                           high=MAX_COST),
        "tx_j": _bounded("float", 0.5, "psi_tx, energy per transmission (one per slot)", "J/slot", low=MIN_TX,
                         high=MAX_COST),
        "depletion": Key("str", "dies", "an empty battery: 'dies' (docs/model.md#energy) or 'clamps' (the "
                         "authors' code: the UAV keeps flying and sending at 0 J, and a move counts as one only if "
                         "the slot took more than Psi_move)", check=_one_of("dies", "clamps")),
    },
    "metrics": {
        "consumption": Key("str", "per-slot", "the consumption rate (docs/model.md#metrics): 'per-slot' (the drop to "
                           "slot floor(0.75 T) over floor(0.75 T)) or 'per-lifetime' (the same drop over the lifetime, "
                           "the paper's text and the authors' code)", check=_one_of("per-slot", "per-lifetime")),
        "lifetime": Key("str", "transmissions", "the lifetime (docs/model.md#metrics): 'transmissions' (made plus "
                        "those the energy left would pay for) or 'energy-minimum' (the authors' code: the slot at "
                        "which the energy bottoms out, plus floor(E_min / psi_tx), minus 1)",
                        check=_one_of("transmissions", "energy-minimum")),
    },
    "priority": {
        "map": _bounded("floats", None, "priority of each region (M values >= 0); default 1/distance to the EC",
                        low=0, high=MAX_WEIGHT),
    },
    # The learning strategies' parameters (alpha, gamma, epsilon, beta1..3) are declared by their plugins
    # (uavsim_addparameters, shared="learning"); this table is checked against those declarations.
    "learning": Key("table", {}, "parameters shared by the learning strategies (declared by their plugins)"),
    "dynamics": {
        "tau": _bounded("float", 0.2, "re-allocation threshold on the dynamicity level", "", low=0, high=MAX_WEIGHT),
        "check_every": _bounded("int", 0, "slots between dynamicity checks; 0 = at every episode start", "slots",
                                low=0, high=MAX_MISSION),
        "speed": _bounded("float", 0.0, "cells per slot of a flight to a new region; 0 = instantaneous", "cells/slot",
                          low=1e-3, high=1e6, zero_or_low=True),
        "w_priority": _bounded("float", 1.0, "weight of the priority-map change (total-variation distance)", "",
                               low=0, high=MAX_WEIGHT),
        "w_displacement": _bounded("float", 1.0, "weight of PT/PR displacement (cells / grid diagonal)", "", low=0,
                                   high=MAX_WEIGHT),
        "w_fleet": _bounded("float", 1.0, "weight of fleet changes (failures and joins / N)", "", low=0,
                            high=MAX_WEIGHT),
    },
    "disaster": {
        "model": Key("str", None, "disaster model plugin that sets the region priorities, e.g. 'wildfire'"),
        "every": _bounded("int", 10, "slots between two steps of the disaster model", "slots", low=0, low_open=True,
                          high=MAX_MISSION),
    },
    "events": Key("events", [], "scheduled or random events, one [[events]] table each", max_items=MAX_EVENTS),
    "strategies": {point: Key("str", None, f"strategy for {doc}") for point, doc in EXTENSION_POINTS.items()},
    # Checked by check_mode_strategies: keys are mode numbers, each a table like [strategies].
    "mode_strategies": Key("table", {}, "strategies of one mode only, one [mode_strategies.N] table per mode N, "
                           "keyed like [strategies]: in mode N they replace the preset's and [strategies]' choice"),
    "plugin": Key("table", {}, "parameters of strategies and disaster models, one [plugin.NAME] table each "
                  "(declared by their plugins)"),
}


def uav_columns(s: Scenario) -> int:
    """The UAV columns of every lane of a resolved scenario: the fleet, plus every UAV that joins later."""
    return s.uav.count + sum(1 for ev in s.events if ev.kind == "uav_join")


def is_dynamic(s: Scenario) -> bool:
    """Whether the engine runs ``s`` as a dynamic scenario (docs/model.md#dynamics): it has events, a disaster
    model or dynamicity checks. Only then are there re-allocations, events besides depletions, and a throughput
    timeline."""
    return bool(s.events) or s.disaster.model is not None or s.dynamics.check_every > 0


def _title(name: str) -> str:
    return "".join(part.capitalize() for part in name.replace("-", "_").split("_"))


def _table_shape(name: str, keys: dict) -> tuple:
    return name, tuple((k, spec.kind, frozen(copy.deepcopy(spec.default))) for k, spec in keys.items())


def shape(registry) -> tuple:
    """The shape (:mod:`uavsim.scenario.typed`) of a scenario resolved against ``registry``: the tables of
    :data:`SCHEMA`, ``[learning]`` and ``[plugin.NAME]`` from the plugins' declarations, the events' keys.
    Made once per registry (a registry's declarations are complete once it is built)."""
    made = _SHAPES.get(registry)
    if made is None:
        made = _SHAPES[registry] = _registry_shape(registry)
    return made


_SHAPES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _registry_shape(registry) -> tuple:
    declared: ParameterSet = registry.parameters
    learning = _table_shape("Learning", {k: spec for k, (_, spec) in declared.shared("learning").items()})
    plugin = ("Plugins", tuple((name, _table_shape(f"Plugin{_title(name)}", declared.owners.get(name, {})), None)
                               for name in sorted(registry.table_names())))
    return _shape(learning, plugin)


def _shape(learning: tuple, plugin: tuple, extra: dict | None = None) -> tuple:
    strategies = _table_shape("Strategies", SCHEMA["strategies"])
    event = ("Event", (("kind", "str", None), ("time", "int", None), ("rate", "float", None),
                       *((k, kind, None) for k, kind in dict.fromkeys(
                           (k, kind) for ev in EVENT_KINDS.values() for k, kind in ev.keys.items()))))
    special = {"learning": learning, "events": ("*list", event), "mode_strategies": ("*modes", strategies),
               "plugin": plugin, "strategies": strategies}

    def walk(name, schema, given):
        items = []
        for k, spec in schema.items():
            if k in special:
                items.append((k, special[k], None))
            elif isinstance(spec, dict):
                items.append((k, walk(_title(k), spec, given.get(k) if isinstance(given.get(k), dict) else {}), None))
            else:
                items.append((k, spec.kind, frozen(copy.deepcopy(spec.default))))
        items += [(k, "any", None) for k in given if k not in schema]  # a recorded scenario's keys of another version
        return name, tuple(items)

    return walk("Scenario", SCHEMA, extra or {})


def recorded(s: dict) -> Scenario:
    """A scenario as a manifest recorded it (read back from JSON, not checked against any plugin): its
    ``[learning]`` and ``[plugin.NAME]`` tables hold the keys it gives; ``to_dict()`` gives ``s`` back."""
    learning = ("Learning", tuple((k, "any", None) for k in s.get("learning", {})))
    plugin = ("Plugins", tuple((name, (f"Plugin{_title(name)}", tuple((k, "any", None) for k in table)), None)
                               for name, table in s.get("plugin", {}).items()))
    return build(_shape(learning, plugin, s), s)


def defaults() -> dict:
    """The schema's defaults as a scenario dict (not the embedded default scenario)."""

    def walk(schema):
        return {k: (walk(v) if isinstance(v, dict) else copy.deepcopy(v.default)) for k, v in schema.items()}

    return walk(SCHEMA)


def _leaf_keys(schema: dict, prefix: str = "") -> list[str]:
    """Every dotted key of ``schema``: ``["name", ..., "world.grid", ...]``."""
    out = []
    for k, v in schema.items():
        out += _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]
    return out


def _unknown_key_hint(k: str, names, prefix: str, leaves=()) -> str:
    """`` (did you mean 'x'?)``: the nearest key at this level, else a key of that name elsewhere."""
    names = list(names)
    if "." in k and k in leaves:
        # ``"world.grid" = 9``: a quoted key is one name, not a path.
        return f" (a quoted key is one name: write {k} = ... without quotes)"
    near = difflib.get_close_matches(k, names, n=1)
    if near:
        return f" (did you mean '{prefix}{near[0]}'?)"
    # A key put in the wrong table (``alpha`` at the top level): offer the dotted key it resembles.
    by_last = {}
    for dotted in leaves:
        by_last.setdefault(dotted.rsplit(".", 1)[-1], dotted)
    near = difflib.get_close_matches(k, list(by_last), n=1, cutoff=0.8)
    if near and by_last[near[0]] != prefix + near[0]:
        return f" (did you mean '{by_last[near[0]]}'?)"
    return f" (valid: {', '.join(prefix + name for name in names)})" if names else ""


def _checked(spec: Key, v, key: str, source: str, name: str = ""):
    """``v`` coerced to ``spec``'s kind and inside its range, or a :class:`ScenarioError`."""
    try:
        value = spec.coerce(v, name or key.rsplit(".", 1)[-1])
    except ValueError as exc:
        raise ScenarioError(source, key, str(exc)) from None
    reason = spec.problem(value)
    if reason:
        raise ScenarioError(source, key, reason if ", got " in reason else f"{reason}, got {show(v)}")
    return value


def _merge(schema: dict, base: dict, given: dict, source: str, prefix: str = "", leaves=()) -> None:
    if not isinstance(given, dict):
        raise ScenarioError(source, prefix.rstrip(".") or "(top level)",
                            f"must be a table, got {type(given).__name__} {show(given)}")
    for k, v in given.items():
        key = prefix + k
        if k not in schema:
            raise ScenarioError(source, key, f"unknown key{_unknown_key_hint(k, schema, prefix, leaves)}")
        spec = schema[k]
        if isinstance(spec, dict):
            _merge(spec, base[k], v, source, key + ".", leaves)
            continue
        value = _checked(spec, v, key, source, k)
        if spec.kind == "table" and isinstance(base.get(k), dict):
            # [plugin.*] and [learning] settings merge: an override of one parameter keeps the others.
            value = deep_update(copy.deepcopy(base[k]), value)
        base[k] = value


def check_parameters(s: dict, source: str, registry) -> None:
    """``[learning]`` and every ``[plugin.NAME]`` table against what the plugins declared.

    The same checks as the core keys: type, range, "did you mean". Missing
    ``[learning]`` keys take their declared defaults, so that the learning
    strategies find them there as before.
    """
    declared: ParameterSet = registry.parameters
    shared = declared.shared("learning")
    learning = s["learning"]
    for k in list(learning):
        if k not in shared:
            raise ScenarioError(source, f"learning.{k}",
                                f"unknown key{_unknown_key_hint(k, shared, 'learning.', _all_leaves(registry))}")
        learning[k] = _checked(shared[k][1], learning[k], f"learning.{k}", source)
    for k, (_, spec) in shared.items():
        learning.setdefault(k, copy.deepcopy(spec.default))
    known = registry.table_names()
    for name, table in s["plugin"].items():
        if not isinstance(table, dict):
            raise ScenarioError(source, f"plugin.{name}",
                                f"must be a table of parameters ([plugin.{name}]), got "
                                f"{type(table).__name__} {show(table)}")
        if name not in known:
            near = difflib.get_close_matches(name, sorted(known), n=1)
            hint = f" (did you mean 'plugin.{near[0]}'?)" if near else f" (known: {', '.join(sorted(known))})"
            raise ScenarioError(source, f"plugin.{name}", f"no strategy or disaster model named {name!r}{hint}")
        keys = declared.owners.get(name, {})
        for k in list(table):
            if k not in keys:
                hint = _unknown_key_hint(k, keys, f"plugin.{name}.") if keys else \
                    f" ({name} declares no parameters)"
                raise ScenarioError(source, f"plugin.{name}.{k}", f"unknown key{hint}")
            table[k] = _checked(keys[k], table[k], f"plugin.{name}.{k}", source)
    for owner, keys in declared.owners.items():
        given = s["plugin"].get(owner, {})
        effective = {k: spec.default for k, spec in keys.items()}
        effective.update({k: learning[k] for k, spec in keys.items() if spec.shared == "learning" and k in learning})
        effective.update(given)
        for k, spec in keys.items():
            if spec.relation is None or effective[k] is None:
                continue
            reason = spec.relation(effective[k], effective)
            if reason:
                where = f"plugin.{owner}.{k}" if k in given or spec.shared != "learning" else f"learning.{k}"
                raise ScenarioError(source, where, f"{reason}, got {show(effective[k])}")


def _all_leaves(registry) -> list[str]:
    return _leaf_keys(SCHEMA) + [f"learning.{k}" for k in registry.parameters.shared("learning")]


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
    mission = s["episodes"] * s["steps"]
    if mission > MAX_MISSION:
        raise ScenarioError(source, "steps", f"episodes x steps = {mission} slots exceeds {MAX_MISSION} (2^40): "
                            "slot times would no longer be exact")
    if s["uav"]["energy_min"] > s["uav"]["energy_max"]:
        raise ScenarioError(source, "uav.energy_min", "must not exceed uav.energy_max")
    pmap = s["priority"]["map"]
    if pmap is not None:
        if len(pmap) != m:
            raise ScenarioError(source, "priority.map", f"needs {m} values (one per region), got {len(pmap)}")
        if any(p < 0 for p in pmap):
            raise ScenarioError(source, "priority.map", "priorities must be >= 0")
    h = w["h_uav"]
    if 0 < h < MIN_NODE_DISTANCE:
        raise ScenarioError(source, "world.h_uav", f"must be 0 or >= {MIN_NODE_DISTANCE}, got {show(h)}")
    for node in ("pt", "pr", "ec"):
        reason = _at_uav_cell(w[node], (l1, l2), h)
        if reason:
            raise ScenarioError(source, f"world.{node}", reason)
    reason = _at_uav_cell(s["radio"]["source"], (l1, l2), h)
    if reason:
        raise ScenarioError(source, "radio.source", reason)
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
            raise ScenarioError(source, f"plugins[{k}]", f"{show(name)} is not a module name (like 'package.module')")


def is_module_name(name) -> bool:
    """Whether ``name`` can be imported as an absolute module name (``a.b.c``)."""
    return isinstance(name, str) and len(name) <= 200 and all(part.isidentifier() for part in name.split("."))


def _num(x: float) -> str:
    return f"{x:g}"


def _at_uav_cell(p, grid, h_uav: float) -> str | None:
    """Why a node at ``p`` cannot be used: at, or within 1e-3 cells of, a UAV cell at the UAVs' altitude.

    The path gain ``(d cell_m)^-n`` is then infinite, or beyond what the rates can hold.
    """
    if p is None:
        return None
    cx, cy = min(max(round(p[0]), 0), grid[0] - 1), min(max(round(p[1]), 0), grid[1] - 1)
    d = math.sqrt((p[0] - cx) ** 2 + (p[1] - cy) ** 2 + (p[2] - h_uav) ** 2)
    if d >= MIN_NODE_DISTANCE:
        return None
    what = "a ground node" if h_uav == 0 else "a node"
    where = f"{what} at [{_num(p[0])}, {_num(p[1])}, {_num(p[2])}]"
    if d == 0:
        return (f"{where} is exactly at the UAV cell ({cx}, {cy}) at altitude world.h_uav = {_num(h_uav)}: "
                "distance 0")
    return (f"{where} is {d:.6g} cells from the UAV cell ({cx}, {cy}) at altitude world.h_uav = {_num(h_uav)}: "
            f"must be >= {MIN_NODE_DISTANCE}")


@dataclass(frozen=True)
class EventKind:
    """One kind of ``[[events]]`` table: its keys (besides ``kind``, ``time`` and ``rate``) and their rules.

    The schema checks events against these declarations, and the engine
    (:mod:`uavsim.engine.events`) keeps one handler per kind declared here.
    """

    keys: dict  # key -> schema kind ("point", "uav", "cell", "float", "floats")
    doc: str
    required: dict = field(default_factory=dict)  # key an event of this kind must give -> what it is
    fixed_time: str = ""  # why it needs a fixed ``time`` (refuses a ``rate``); "" if it does not


#: Every event kind, declared once.
EVENT_KINDS: dict[str, EventKind] = {
    "move_pt": EventKind({"to": "point"}, "PT relocates to ``to``, or to a random ground point without it"),
    "move_pr": EventKind({"to": "point"}, "PR likewise"),
    "uav_failure": EventKind({"uav": "uav"}, 'a UAV (index, "relay" or "random"; default "random") fails'),
    "uav_join": EventKind({"cell": "cell", "energy": "float"}, "a new UAV appears (default: random cell, energy)",
                          fixed_time="each join adds one UAV"),
    "priority": EventKind({"map": "floats"}, "the region priorities change to ``map``",
                          required={"map": "the new map (one value per region)"}),
}
_EVENT_ENERGY = Key("float", None, "energy of a joining UAV", "J", low=0, high=MAX_ENERGY)
_EVENT_RATE = Key("float", None, "probability per slot", low=0, high=1, interval=True)


def check_events(s: dict, source: str) -> None:
    """Each ``[[events]]`` table: a known kind, a time inside the schedule or a rate, valid keys."""
    end = s["episodes"] * s["steps"]
    m = s["world"]["regions"][0] * s["world"]["regions"][1]
    grid = s["world"]["grid"]
    for k, ev in enumerate(s["events"]):
        where = f"events[{k}]"
        kind = ev.get("kind")
        if not isinstance(kind, str) or kind not in EVENT_KINDS:
            near = difflib.get_close_matches(str(kind), list(EVENT_KINDS), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ScenarioError(source, f"{where}.kind",
                                f"unknown event kind {show(kind)}{hint}; known: {', '.join(EVENT_KINDS)}")
        declared = EVENT_KINDS[kind]
        allowed = {"kind", "time", "rate", *declared.keys}
        for key in ev:
            if key not in allowed:
                near = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f" (did you mean '{where}.{near[0]}'?)" if near else f" (valid: {', '.join(sorted(allowed))})"
                raise ScenarioError(source, f"{where}.{key}", f"unknown key for a {kind} event{hint}")
        if ("time" in ev) == ("rate" in ev):
            raise ScenarioError(source, where, "needs exactly one of 'time' (a slot) or 'rate' (per slot)")
        if declared.fixed_time and "rate" in ev:
            raise ScenarioError(source, f"{where}.rate", f"a {kind} needs a fixed 'time' ({declared.fixed_time})")
        for key, what in declared.required.items():
            if key not in ev:
                raise ScenarioError(source, f"{where}.{key}", f"a {kind} event needs {what}")
        if "time" in ev:
            t = ev["time"]
            if isinstance(t, bool) or not isinstance(t, int):
                raise ScenarioError(source, f"{where}.time", f"must be an integer slot, got {show(t)}")
            if not 0 <= t < end:
                raise ScenarioError(source, f"{where}.time",
                                    f"slot {show(t)} is outside the schedule (0 .. {end - 1} = episodes x steps - 1)")
        else:
            r = ev["rate"]
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 <= r <= 1:
                raise ScenarioError(source, f"{where}.rate", f"must be a probability in [0, 1], got {show(r)}")
            ev["rate"] = _checked(_EVENT_RATE, r, f"{where}.rate", source)
        for key, kind_of in declared.keys.items():
            if key not in ev:
                continue
            v = ev[key]
            if kind_of == "point":
                ev[key] = _checked(SCHEMA["world"]["pt"], v, f"{where}.{key}", source)
                reason = _at_uav_cell(ev[key], grid, s["world"]["h_uav"])
                if reason:
                    raise ScenarioError(source, f"{where}.{key}", reason)
            elif kind_of == "floats":
                ev[key] = _coerce_or_raise("floats", v, source, f"{where}.{key}")
                if len(ev[key]) != m or any(p < 0 for p in ev[key]):
                    raise ScenarioError(source, f"{where}.{key}", f"needs {m} priorities >= 0 (one per region)")
                if any(p > MAX_WEIGHT for p in ev[key]):
                    raise ScenarioError(source, f"{where}.{key}", f"priorities must be <= {number_text(MAX_WEIGHT)}")
            elif kind_of == "float":
                ev[key] = _checked(_EVENT_ENERGY, v, f"{where}.{key}", source)
            elif kind_of == "cell":
                ok = (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                                   for x in v))
                if not ok or not (0 <= v[0] < grid[0] and 0 <= v[1] < grid[1]):
                    raise ScenarioError(source, f"{where}.{key}", f"must be a cell [x, y] of the grid, got {show(v)}")
            elif kind_of == "uav":
                # UAVs that join later take the indices after the initial fleet.
                n = s["uav"]["count"] + sum(1 for e in s["events"] if e.get("kind") == "uav_join")
                if not (v in ("relay", "random") or (isinstance(v, int) and not isinstance(v, bool) and 0 <= v < n)):
                    raise ScenarioError(source, f"{where}.{key}", f"must be a UAV index 0..{n - 1}, 'relay' or "
                                        f"'random', got {show(v)}")


def _coerce_or_raise(kind: str, value, source: str, key: str):
    try:
        return coerce(kind, value, key)
    except ValueError as exc:
        raise ScenarioError(source, key, str(exc)) from None


def resolve(given: dict | None = None, source: str = "<dict>", base: Scenario | dict | None = None, *,
            registry) -> Scenario:
    """Check ``given`` against the schema and fill in defaults (from ``base`` if given): the typed scenario.

    ``registry`` (a :class:`uavsim.plugin.registry.StrategyRegistry`) supplies the
    plugins' parameter declarations. It is required: this layer never discovers plugins itself
    (:func:`uavsim.load` does, for a caller that has no registry).
    """
    s = base.to_dict() if isinstance(base, Section) else copy.deepcopy(base) if base is not None else defaults()
    _merge(SCHEMA, s, given or {}, source, leaves=_all_leaves(registry))
    check_parameters(s, source, registry)
    _check_whole(s, source)
    check_events(s, source)
    check_mode_strategies(s, source, registry)
    return build(shape(registry), s)


def check_mode_strategies(s: dict, source: str, registry) -> None:
    """``[mode_strategies.N]``: N a mode some plugin registers, each key an extension point, each value a
    strategy offered for that point (the names are checked as ``[strategies]``' are)."""
    for mode, table in s["mode_strategies"].items():
        where = f"mode_strategies.{show(mode, 40) if not isinstance(mode, str) else mode}"
        if not (isinstance(mode, str) and mode.isascii() and mode.isdecimal() and str(int(mode)) == mode):
            raise ScenarioError(source, where, "must be named by a mode number (for example [mode_strategies.1])")
        if int(mode) not in registry.modes:
            raise ScenarioError(source, where, f"mode {mode} is not defined by any plugin "
                                f"{available(sorted(registry.modes))}")
        if not isinstance(table, dict):
            raise ScenarioError(source, where, f"must be a table, got {type(table).__name__} {show(table)}")
        for point, name in table.items():
            if point not in EXTENSION_POINTS:
                raise ScenarioError(source, f"{where}.{point}",
                                    f"unknown key{_unknown_key_hint(point, EXTENSION_POINTS, where + '.')}")
            if not isinstance(name, str):
                raise ScenarioError(source, f"{where}.{point}",
                                    f"must be a string, got {type(name).__name__} {show(name)}")
            if name not in registry.names(point):
                raise ScenarioError(source, f"{where}.{point}",
                                    f"no strategy named {name!r} {available(registry.names(point))}")


def _depth(value, level: int = 0) -> int:
    """How deeply tables and lists nest in ``value`` (without recursion: the input may be hostile)."""
    deepest, todo = level, [(value, level)]
    while todo:
        v, d = todo.pop()
        deepest = max(deepest, d)
        if deepest > MAX_DEPTH:
            return deepest
        if isinstance(v, dict):
            todo += [(x, d + 1) for x in v.values()]
        elif isinstance(v, list):
            todo += [(x, d + 1) for x in v]
    return deepest


def parse_toml(text: str, source: str, key: str = "") -> dict:
    """``tomllib.loads`` with every way it can fail, including its limits, as a :class:`ScenarioError`."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, key, f"malformed TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(source, key, f"malformed TOML (nested more than {MAX_DEPTH} levels deep)") from None
    except ValueError as exc:  # an integer beyond Python's digit limit for int(str)
        raise ScenarioError(source, key, f"malformed TOML (an integer of more than "
                            f"{sys.get_int_max_str_digits()} digits)" if "digits" in str(exc)
                            else f"malformed TOML ({show(str(exc), 120)})") from None
    if _depth(doc) > MAX_DEPTH:
        raise ScenarioError(source, key, f"malformed TOML (nested more than {MAX_DEPTH} levels deep)")
    return doc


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
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ScenarioError(src, "", f"larger than {MAX_FILE_BYTES // 1024} KiB: not a scenario file")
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
    return parse_toml(text, src)


def default_scenario(*, registry) -> Scenario:
    """The embedded default scenario (the paper's Part-1 setting, scaled down)."""
    text = resources.files("uavsim").joinpath("default.toml").read_text(encoding="utf-8")
    return resolve(tomllib.loads(text), "<default scenario>", registry=registry)


def load(scenario: str | Path | dict | None = None, *, registry) -> Scenario:
    """Resolve a scenario from a TOML path, a dict, or ``None`` (the default), against ``registry``."""
    if scenario is None:
        return default_scenario(registry=registry)
    if isinstance(scenario, Section):  # resolved already: checked again against this registry
        return resolve({}, "<scenario>", base=scenario, registry=registry)
    if isinstance(scenario, dict):
        if _depth(scenario) > MAX_DEPTH:
            raise ScenarioError("<dict>", "", f"nested more than {MAX_DEPTH} levels deep")
        return resolve(scenario, "<dict>", registry=registry)
    return resolve(read_toml(scenario), str(scenario), registry=registry)


def parse_value(text: str, key: str = "--set"):
    """A command-line value as TOML (``32``, ``[4, 4]``, ``true``), else as a plain string.

    A value must be one line: ``runs=1\\nsteps=0`` would otherwise hide ``steps``.
    """
    if any(c in text for c in "\r\n"):
        raise ScenarioError("<command line>", key, "a value must be on one line")
    try:
        doc = parse_toml(f"v = {text}", "<command line>", key)
    except ScenarioError as exc:
        if exc.reason.startswith("malformed TOML (") and "nested" not in exc.reason and "digits" not in exc.reason:
            return text  # not TOML: a plain string (``--set name=storm``)
        raise
    if list(doc) != ["v"]:
        return text
    return doc["v"]


def nest(dotted: str, value) -> dict:
    """``nest("world.grid", 32) == {"world": {"grid": 32}}``."""
    out: dict = {}
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError("<command line>", dotted, "sets a key inside a value that is not a table")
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


def apply_overrides(scenario: Scenario, overrides: dict, source: str = "<command line>", *, registry) -> Scenario:
    """A resolved scenario with nested ``overrides`` (``{"world": {"grid": 32}}``), checked like a file."""
    return resolve(overrides, source, base=scenario, registry=registry)
