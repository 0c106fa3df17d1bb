"""The resolved scenario as a frozen, typed object: ``s.world.grid``, ``s.steps``, ``s.plugin.wildfire.spread``.

The classes are generated from a *shape*: the tables and keys of the schema
(:data:`uavsim.scenario.schema.SCHEMA`) and of the plugins' declarations
(:class:`uavsim.plugin.params.ParameterSet`), so that the key list is written
once, in the schema. The validator (:func:`uavsim.scenario.schema.resolve`)
checks a plain dict and gives every message; only a checked dict becomes an
object here.

Every table is a frozen, slotted dataclass (a :class:`Section`); lists become
tuples, so that nothing inside can change and an object hashes.
:meth:`Section.to_dict` gives back the plain nested dict, with its keys in the
order the validator left them, for the manifest, the fingerprints and JSON.

A shape is a tuple ``(class name, ((key, kind or sub-shape, default), ...))``:
a kind (``"int"``, ``"pair"``...) marks a value, a tuple a table, ``("*list",
shape)`` a list of tables (``[[events]]``) and ``("*modes", shape)`` the tables
named by a mode number (``[mode_strategies.N]``).
"""

from __future__ import annotations

import dataclasses
import functools
import keyword
from typing import Any

#: The Python type of each kind of :class:`uavsim.plugin.params.Key`, for the generated annotations.
TYPES = {"int": int, "float": float, "str": str, "bool": bool, "pair": tuple[int, int],
         "point": tuple[float, float, float] | None, "vector": tuple[float, float] | None,
         "floats": tuple[float, ...] | None, "strings": tuple[str, ...], "cells": tuple[tuple[int, int], ...] | None,
         "any": Any}


def attribute(key: str) -> str:
    """The attribute of a key: ``rate-change`` is ``rate_change`` (a strategy's name may hold hyphens)."""
    return key.replace("-", "_")


def frozen(value):
    """``value`` with every list a tuple (TOML values hold no tuples, so :func:`plain` undoes it exactly)."""
    if isinstance(value, list):
        return tuple(frozen(x) for x in value)
    return value


def plain(value):
    """The inverse of :func:`frozen`, and of a :class:`Section`: JSON-ready lists and dicts."""
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, tuple):
        return [plain(x) for x in value]
    return value


class Section:
    """One table of a scenario: read its keys as attributes; :meth:`to_dict` for the plain dict.

    ``key in section`` tells whether the scenario holds that key (a ``[plugin.NAME]`` table
    holds only the keys it was given; the attributes of the others give their declared defaults).
    """

    __slots__ = ()
    _shape: tuple
    _attrs: tuple  # (key, attribute) for every field, in the shape's order

    def to_dict(self) -> dict:
        """The plain nested dict (lists, dicts, in the validator's key order), as JSON and the manifest hold it."""
        by_key = dict(self._attrs)
        return {k: plain(getattr(self, by_key[k])) for k in self._keys}

    def replace(self, **changes) -> "Section":
        """A copy with ``changes`` (by attribute), unchecked: use :func:`uavsim.scenario.schema.apply_overrides`
        to change a scenario the way ``--set`` does, with every check."""
        new = dataclasses.replace(self, **changes)
        given = [k for k, a in self._attrs if a in changes and k not in self._keys]
        return dataclasses.replace(new, _keys=self._keys + tuple(given)) if given else new

    def __contains__(self, key: str) -> bool:
        return key in self._keys

    def items(self) -> list[tuple[str, Any]]:
        """``(key, value)`` of every key the table holds, in order (``[strategies]``, ``[learning]``...)."""
        by_key = dict(self._attrs)
        return [(k, getattr(self, by_key[k])) for k in self._keys]

    def table(self, name: str) -> "Section":
        """The table ``name`` (a ``[plugin.NAME]`` by a strategy's name, which may hold hyphens), whether the
        scenario gives it or not (then every key has its declared default)."""
        by_key = dict(self._attrs)
        if name not in by_key:
            raise KeyError(name)
        return getattr(self, by_key[name])

    def _values(self) -> tuple:
        return tuple(getattr(self, a) for _, a in self._attrs)

    def __eq__(self, other):
        if not isinstance(other, Section) or other._shape != self._shape:
            return NotImplemented
        return set(self._keys) == set(other._keys) and self._values() == other._values()

    def __hash__(self):
        return hash((frozenset(self._keys), self._values()))

    def __reduce__(self):  # the classes are made at run time: a copy (a Dask worker's) makes them again
        return build, (self._shape, self.to_dict())

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


class Modes(Section):
    """``[mode_strategies.N]``: :meth:`of` gives mode N's table (only the points it names are set), or None."""

    __slots__ = ("_shape", "_keys", "_tables")
    _attrs = ()

    def __init__(self, shape: tuple, tables: dict):
        object.__setattr__(self, "_shape", shape)
        object.__setattr__(self, "_keys", tuple(tables))
        object.__setattr__(self, "_tables", tables)

    def items(self) -> list[tuple[str, Section]]:
        return list(self._tables.items())

    def of(self, mode: int):
        """Mode ``mode``'s strategies table, or None if the scenario has none for it."""
        return self._tables.get(str(mode))

    def to_dict(self) -> dict:
        return {k: t.to_dict() for k, t in self._tables.items()}

    def _values(self) -> tuple:
        return tuple(self._tables.values())

    def __setattr__(self, name, value):
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")

    def __repr__(self):
        return f"Modes({self.to_dict()!r})"


@functools.lru_cache(maxsize=64)
def section_class(shape: tuple) -> type:
    """The frozen, slotted dataclass of one table ``shape`` (made once per shape)."""
    name, items = shape
    fields, attrs = [], []
    for key, sub, _ in items:
        attr = attribute(key)
        if not attr.isidentifier() or keyword.iskeyword(attr) or hasattr(Section, attr) or attr.startswith("_"):
            raise ValueError(f"scenario key {key!r} of table {name} cannot be an attribute")
        kind = TYPES.get(sub, Any) if isinstance(sub, str) else Any
        fields.append((attr, kind))
        attrs.append((key, attr))
    fields.append(("_keys", tuple, dataclasses.field(repr=False, compare=False)))
    cls = dataclasses.make_dataclass(name, fields, bases=(Section,), frozen=True, slots=True, eq=False)
    cls.__module__, cls._shape, cls._attrs = __name__, shape, tuple(attrs)
    return cls


_BY_ID: dict[int, tuple[tuple, type]] = {}  # the class of a shape object, without hashing the nested tuple again


def _class_of(shape: tuple) -> type:
    entry = _BY_ID.get(id(shape))
    if entry is None or entry[0] is not shape:
        entry = _BY_ID[id(shape)] = (shape, section_class(shape))
    return entry[1]


_EMPTY: dict[int, tuple[tuple, Section]] = {}


def _empty(shape: tuple) -> Section:
    """The table of ``shape`` that a scenario does not give (every key its default): one object, shared, since
    nothing can change it."""
    entry = _EMPTY.get(id(shape))
    if entry is None or entry[0] is not shape:
        entry = _EMPTY[id(shape)] = (shape, build(shape, {}))
    return entry[1]


def build(shape: tuple, table: dict):
    """The object of a checked plain ``table`` of ``shape``; a key it lacks takes the shape's default."""
    name, items = shape
    if name == "*modes":
        return Modes(shape, {k: build(items, t) for k, t in table.items()})
    values = {}
    for key, sub, default in items:
        if key in table:
            v = table[key]
            if isinstance(sub, tuple) and sub and sub[0] == "*list":
                v = tuple(build(sub[1], x) for x in v)
            elif isinstance(sub, tuple):
                v = build(sub, v)
            else:
                v = frozen(v)
        elif isinstance(sub, tuple) and sub[0] not in ("*list",):
            v = _empty(sub)
        else:
            v = default
        values[attribute(key)] = v
    known = {key for key, _, _ in items}  # a checked table holds no other key; a recorded one may
    return _class_of(shape)(**values, _keys=tuple(k for k in table if k in known))


def _type_text(kind: str, default) -> str:
    t = TYPES.get(kind, Any)
    text = t.__name__ if isinstance(t, type) else repr(t).replace("typing.", "")
    return f"{text} | None" if default is None and "None" not in text and text != "Any" else text


def stub(shape: tuple) -> str:
    """The classes of ``shape`` as a stub (``.pyi``) for editors and type checkers: one class per table."""
    classes: dict[str, list[str]] = {}

    def walk(sh) -> str:
        name, items = sh
        if name == "*modes":
            walk(items)
            return "Modes"
        lines = []
        for key, sub, default in items:
            if isinstance(sub, tuple) and sub[0] == "*list":
                text = f"tuple[{walk(sub[1])}, ...]"
            elif isinstance(sub, tuple):
                text = walk(sub)
            else:
                text = _type_text(sub, default)
            lines.append(f"    {attribute(key)}: {text}")
        classes.setdefault(name, lines or ["    pass"])
        return name

    walk(shape)
    body = "\n\n\n".join(f"class {name}(Section):\n" + "\n".join(lines) for name, lines in classes.items())
    return ('"""The scenario\'s classes, for editors and type checkers. Made by ``uavsim.scenario.typed.stub``\n'
            'from the schema and the shipped plugins\' declarations (tests/structure/test_scenario_attributes.py\n'
            'checks that it is up to date); at run time the classes are made from the same shape."""\n\n'
            "from typing import Any\n\nfrom uavsim.scenario.typed import Modes, Section\n\n\n" + body + "\n")
