"""The scenario file as a JSON Schema, for editors: completion, hover docs and checks while typing.

:func:`scenario_json_schema` walks the same declarations validation checks against (the core
:data:`~uavsim.scenario.schema.SCHEMA`, the event kinds, and the parameters and strategy names of the
registered plugins) and writes each key's type, range, allowed names, default and doc as JSON Schema
(draft 2020-12). TOML editors read it (taplo and VS Code's Even Better TOML, through a ``#:schema``
comment on a file's first line), so a misspelled key or a number out of range is marked before a run.

What it cannot say, ``uavsim validate`` still checks: relations between keys (a node inside the grid,
``energy_min <= energy_max``, a priority map with one value per region, an event time inside the
schedule) and the checks a plugin declares as code.
"""

from __future__ import annotations

from typing import Any

from uavsim.plugin.params import Key
from uavsim.scenario import schema as _schema

DIALECT = "https://json-schema.org/draft/2020-12/schema"


def _number(key: Key, integer: bool) -> dict:
    out: dict[str, Any] = {"type": "integer" if integer else "number"}
    if key.low is not None:
        out["exclusiveMinimum" if key.low_open else "minimum"] = key.low
    if key.high is not None:
        out["exclusiveMaximum" if key.high_open else "maximum"] = key.high
    if key.zero_or_low:  # e.g. dynamics.speed: 0 (instantaneous) or a speed in the range
        return {"anyOf": [{"const": 0}, out]}
    return out


def _value(key: Key) -> dict:
    """The JSON Schema of one key's value (its kind, range and allowed names), without its doc."""
    kind = key.kind
    if kind == "int":
        return _number(key, integer=True)
    if kind == "float":
        return _number(key, integer=False)
    if kind == "bool":
        return {"type": "boolean"}
    if kind == "str":
        out: dict[str, Any] = {"type": "string"}
        options = getattr(key.check, "options", None)  # the names a _one_of check accepts
        if options:
            out["enum"] = list(options)
        if key.max_items is not None:
            out["maxLength"] = key.max_items
        return out
    if kind == "strings":
        out = {"type": "array", "items": {"type": "string"}}
        if key.max_items is not None:
            out["maxItems"] = key.max_items
        return out
    if kind == "pair":
        side = _number(key, integer=True)
        return {"anyOf": [side, {"type": "array", "items": side, "minItems": 2, "maxItems": 2}]}
    if kind in ("point", "vector", "floats"):
        out = {"type": "array", "items": _number(key, integer=False)}
        if kind != "floats":
            size = 3 if kind == "point" else 2
            out.update(minItems=size, maxItems=size)
        elif key.max_items is not None:
            out["maxItems"] = key.max_items
        return out
    if kind == "cells":
        cell = {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 2, "maxItems": 2}
        out = {"type": "array", "items": cell}
        if key.max_items is not None:
            out["maxItems"] = key.max_items
        return out
    raise ValueError(f"scenario key kind {kind!r} has no JSON Schema form")


def _key(key: Key) -> dict:
    out = _value(key)
    doc = key.doc + (f" ({key.unit})" if key.unit else "")
    out["description"] = doc
    if key.default is not None and key.default != [] and key.default != {}:
        out["default"] = key.default
    return out


def _table(keys: dict[str, dict], description: str = "") -> dict:
    out: dict[str, Any] = {"type": "object", "properties": keys, "additionalProperties": False}
    if description:
        out["description"] = description
    return out


def _event(name: str, kind, schema: dict) -> dict:
    """One ``[[events]]`` table of kind ``name``: its own keys, and ``time`` or ``rate``."""
    by_kind = {"point": schema["world"]["pt"], "float": _schema._EVENT_ENERGY, "floats": schema["priority"]["map"]}
    props: dict[str, Any] = {"kind": {"const": name, "description": kind.doc.replace("``", "`")},
                             "time": {"type": "integer", "minimum": 0,
                                      "description": "the slot at which the event happens"}}
    if not kind.fixed_time:
        props["rate"] = _key(_schema._EVENT_RATE)
    for k, k_kind in kind.keys.items():
        if k_kind in by_kind:
            props[k] = _value(by_kind[k_kind])
        elif k_kind == "cell":
            props[k] = {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 2, "maxItems": 2}
        elif k_kind == "uav":
            props[k] = {"anyOf": [{"type": "integer", "minimum": 0}, {"enum": ["relay", "random"]}]}
        else:
            raise ValueError(f"event key kind {k_kind!r} has no JSON Schema form")
    out = {"type": "object", "properties": props, "additionalProperties": False,
           "required": ["kind", *kind.required]}
    # exactly one of time and rate (a kind that needs a fixed time has no rate)
    out["oneOf"] = [{"required": ["time"]}, {"required": ["rate"]}] if "rate" in props else [{"required": ["time"]}]
    return out


def scenario_json_schema(registry, schema: dict | None = None, event_kinds: dict | None = None) -> dict:
    """The JSON Schema of a scenario file, from the declarations validation checks against.

    ``registry`` (a :class:`uavsim.plugin.registry.StrategyRegistry`) gives the strategy names, the
    disaster models and the plugins' parameter declarations: a plugin loaded with ``-p`` adds its own.
    """
    schema = _schema.SCHEMA if schema is None else schema
    event_kinds = _schema.EVENT_KINDS if event_kinds is None else event_kinds
    declared = registry.parameters
    props: dict[str, Any] = {}
    for name, spec in schema.items():
        if isinstance(spec, dict):
            if name == "strategies":
                keys = {point: {"type": "string", "enum": sorted(registry.names(point)), "description": key.doc}
                        for point, key in spec.items()}
            else:
                keys = {k: _key(v) for k, v in spec.items()}
            if name == "disaster":
                keys["model"]["enum"] = sorted(registry.disasters)
            props[name] = _table(keys)
        elif name == "learning":
            props[name] = _table({k: _key(key) for k, (_, key) in declared.shared("learning").items()}, spec.doc)
        elif name == "plugin":
            tables = {owner: _table({k: _key(v) for k, v in keys.items()}, f"declared by {declared.plugin_of[owner]}"
                                    if owner in declared.plugin_of else "")
                      for owner, keys in sorted(declared.owners.items())}
            for bare in sorted(registry.table_names() - set(declared.owners)):
                tables[bare] = _table({}, "a strategy or disaster model without parameters")
            props[name] = _table(tables, spec.doc)
        elif name == "mode_strategies":
            points = props.get("strategies") or _table(
                {point: {"type": "string", "enum": sorted(registry.names(point))} for point in schema["strategies"]})
            props[name] = {"type": "object", "description": spec.doc, "additionalProperties": False,
                           "patternProperties": {"^(0|[1-9][0-9]*)$": points}}
        elif name == "events":
            props[name] = {"type": "array", "maxItems": spec.max_items, "description": spec.doc,
                           "items": {"anyOf": [_event(k, kind, schema) for k, kind in event_kinds.items()]}}
        else:
            props[name] = _key(spec)
    props["mode"]["enum"] = sorted(registry.modes)
    return {"$schema": DIALECT, "title": "uavsim scenario",
            "description": "A uavsim scenario file (TOML). Generated by `uavsim schema`; `uavsim validate FILE` "
                           "also checks the relations between keys.",
            "type": "object", "properties": props, "additionalProperties": False}
