"""The scenario keys as a Markdown reference, generated from the declarations that validation uses.

:func:`scenario_keys_markdown` walks the core :data:`~uavsim.scenario.schema.SCHEMA`, the event
kinds and every parameter the registered plugins declared, so that the reference lists exactly the
keys ``uavsim validate`` accepts. The documentation site builds its "Scenario keys" page with it.
"""

from __future__ import annotations

from uavsim.plugin.params import KINDS, Key
from uavsim.scenario import schema as _schema

#: The tables holding declarations of their own (rendered from the registry, not as one row).
_DECLARED_TABLES = ("learning", "plugin")


def _cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _value(v) -> str:
    """A default as it is written in TOML."""
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, dict) and not v:
        return "empty"
    if isinstance(v, float):
        return f"`{v!r}`"
    if isinstance(v, list):
        return "`[" + ", ".join(_value(x).strip("`") for x in v) + "]`"
    return f"`{v!r}`"


def _range(key: Key) -> str:
    """The type, range and unit of ``key``: ``a number in [0, 1e9] J``."""
    text = KINDS.get(key.kind, key.kind)
    if key.range_text():
        text += f" in {key.range_text()}"
    if key.unit:
        text += f" {key.unit}"
    if key.max_items is not None:
        what = "characters" if key.kind == "str" else "entries"
        text += f", at most {key.max_items} {what}"
    return text


def _sentence(text: str) -> str:
    """``text`` as a sentence: a capital first letter and a full stop."""
    text = text.strip()
    return text[:1].upper() + text[1:].rstrip(".") + "."


def _meaning(dotted: str, key: Key) -> str:
    doc = (key.doc or "").strip()
    if not doc:
        raise ValueError(f"scenario key {dotted} has no doc: every key needs one line saying what it means")
    return doc


HEADER = "| key | default | value | meaning |\n|---|---|---|---|"


def _row(dotted: str, key: Key) -> str:
    cells = (f"`{dotted}`", _value(key.default), _range(key), _meaning(dotted, key))
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _core_rows(schema: dict, prefix: str = "") -> list[tuple[str, list[str]]]:
    """``[(table, rows)]``: the top-level keys first, then one entry per sub-table, in schema order."""
    top, tables = [], []
    for name, spec in schema.items():
        dotted = prefix + name
        if isinstance(spec, dict):
            rows = [_row(prefix + f"{name}.{k}", v) if not isinstance(v, dict) else None for k, v in spec.items()]
            if any(r is None for r in rows):
                raise ValueError(f"scenario table {dotted} nests tables deeper than the reference shows")
            tables.append((dotted, rows))
        elif name not in _DECLARED_TABLES and name != "events":  # [[events]] has a section of its own
            top.append(_row(dotted, spec))
    return [("", top)] + tables


def scenario_keys_markdown(registry, schema: dict | None = None, event_kinds: dict | None = None) -> str:
    """The Markdown page of every scenario key: type, default, range, unit and meaning.

    ``registry`` (a :class:`uavsim.plugin.registry.StrategyRegistry`) gives the plugins' parameter
    declarations, strategy names, modes and disaster models; ``schema`` and ``event_kinds`` default to
    the ones validation checks against. A key without a doc raises ValueError: the reference must say
    what every key means.
    """
    schema = _schema.SCHEMA if schema is None else schema
    event_kinds = _schema.EVENT_KINDS if event_kinds is None else event_kinds
    declared = registry.parameters
    out = ["# Scenario keys", "",
           "Every key that `uavsim validate` accepts, generated from the declarations validation checks "
           "against: the core schema, the event kinds and the parameters of every built-in plugin. A plugin "
           "loaded with `-p` adds its own parameters: `uavsim plugins -p MODULE` lists them.", "",
           "A scenario file sets any of these keys in TOML; `--set KEY=VALUE` sets one on the command line "
           "(`--set world.grid=32`). Every number must lie in its range; `(a, b]` excludes `a`, `[a, b]` "
           "includes both ends.", ""]
    for table, rows in _core_rows(schema):
        if table == "strategies":
            continue  # below, with the strategies each extension point offers
        out += [f"## `[{table}]`" if table else "## Top level", ""]
        if table == "disaster":
            names = ", ".join(f"`{n}`" for n in sorted(registry.disasters)) or "none"
            out += [f"Disaster models registered: {names}.", ""]
        if not table:
            by_plugin: dict[str, list[str]] = {}
            for m in sorted(registry.modes):
                by_plugin.setdefault(registry.mode_plugin[m], []).append(str(m))
            modes = "; ".join(f"{', '.join(ms)} (`{plugin}`)" for plugin, ms in by_plugin.items())
            out += [f"Modes registered (`mode`): {modes}; `uavsim plugins` shows each preset.", ""]
        out += [HEADER, *rows, ""]

    if "strategies" in schema:
        out += ["## `[strategies]`", "",
                "A strategy for one extension point, replacing the one the mode's preset names (unset: the "
                "preset's).", "",
                "| key | default | value | meaning |", "|---|---|---|---|"]
        for point, key in schema["strategies"].items():
            names = ", ".join(f"`{n}`" for n in registry.names(point))
            out.append("| " + " | ".join(_cell(c) for c in (f"`strategies.{point}`", "the mode's",
                                                             f"{KINDS[key.kind]}, one of: {names}",
                                                             _meaning(f"strategies.{point}", key))) + " |")
        out.append("")

    if "learning" in schema:
        shared = declared.shared("learning")
        out += ["## `[learning]`", "", _sentence(_meaning("learning", schema["learning"])) + " Each key is "
                "also a key of its strategy's `[plugin.NAME]` table; a value there wins for that strategy.", ""]
        if shared:
            out += [HEADER] + [_row(f"learning.{k}", spec) for k, (_, spec) in shared.items()] + [""]
        else:
            out += ["No plugin declares a `[learning]` key.", ""]

    if "plugin" in schema:
        out += ["## `[plugin.NAME]`", "", _sentence(_meaning("plugin", schema["plugin"])) + " A table "
                "named after a strategy or disaster model without parameters accepts no keys.", ""]
        for owner in sorted(declared.owners):
            keys = declared.owners[owner]
            where = declared.plugin_of.get(owner, "")
            out += [f"### `[plugin.{owner}]`", ""] + ([f"Declared by `{where}`.", ""] if where else [])
            out += [HEADER] + [_row(f"plugin.{owner}.{k}", spec) for k, spec in keys.items()] + [""]
        bare = sorted(registry.table_names() - set(declared.owners))
        if bare:
            out += ["Strategies and disaster models without parameters: "
                    + ", ".join(f"`{n}`" for n in bare) + ".", ""]

    if "events" in schema:
        events = schema["events"]
        rate = _schema._EVENT_RATE
        out += ["## `[[events]]`", "", _sentence(_meaning("events", events)).rstrip(".") + f" (at most "
                f"{events.max_items} tables). Each table names its `kind` and exactly one of `time` or `rate`.", "",
                "| key | value | meaning |", "|---|---|---|",
                "| `events[].kind` | a string, one of: " + ", ".join(f"`{k}`" for k in event_kinds) + " | the kind "
                "of event (below) |",
                # time has no Key of its own: check_events reads it as a slot of the schedule.
                "| `events[].time` | an integer in [0, episodes × steps − 1] | the slot at which the event happens |",
                f"| `events[].rate` | {_cell(_range(rate))} | {_cell(_meaning('events[].rate', rate))}: the event "
                "happens in each slot with this probability |",
                "", "| kind | keys | meaning |", "|---|---|---|"]
        for name, kind in event_kinds.items():
            doc = (kind.doc or "").strip().replace("``", "`")
            if not doc:
                raise ValueError(f"event kind {name} has no doc: every kind needs one line saying what it does")
            keys = []
            for k, k_kind in kind.keys.items():
                text = f"`{k}`: {_event_value(k_kind, schema)}"
                if k in kind.required:
                    text += f"; required: {kind.required[k]}"
                keys.append(text)
            if kind.fixed_time:
                doc += f"; needs a fixed `time` ({kind.fixed_time})"
            out.append("| " + " | ".join(_cell(c) for c in (f"`{name}`", "; ".join(keys) or "none", doc)) + " |")
        out.append("")
    return "\n".join(out).rstrip("\n") + "\n"


def _event_value(kind: str, schema: dict) -> str:
    """What an event key of schema kind ``kind`` holds, with the range check_events enforces."""
    # check_events checks a point as world.pt, an energy against _EVENT_ENERGY and a map as priority.map.
    keys = {"point": schema["world"]["pt"], "float": _schema._EVENT_ENERGY, "floats": schema["priority"]["map"]}
    if kind in keys:
        key = keys[kind]
        unit = f" {key.unit}" if key.unit else ""
        return f"{KINDS[key.kind]} in {key.range_text()}{unit}"
    if kind == "cell":
        return "a grid cell [x, y]"
    if kind == "uav":
        return 'a UAV: its index, "relay" or "random"'
    raise ValueError(f"event key kind {kind!r} is not described in the reference")
