"""Parameter declarations: one typed, bounded, documented key of a scenario.

The core schema (:mod:`uavsim.scenario.schema`) and every plugin declare their keys
the same way, as :class:`Key` objects; a plugin does it in its
``uavsim_addparameters(parameters)`` hook (in the spirit of pytest's
``pytest_addoption``), and ``validate`` checks both with the same code and the
same messages.

Every number has a range in which the model's arithmetic stays exact and
finite (docs/guide/scenarios.md#bounds): :func:`Key.problem` refuses what lies
outside, names the violated side, and refuses subnormal floats.
"""

from __future__ import annotations

import copy
import math
import sys
from dataclasses import dataclass, field
from typing import Any, Callable

from uavsim.plugin.errors import show

#: The smallest normal double: a float of smaller non-zero magnitude loses precision (subnormal).
SMALLEST_NORMAL = sys.float_info.min


def available(names) -> str:
    """``(available: a, b)``: the end of every "no such name" message; ``none`` when nothing is there."""
    return f"(available: {', '.join(map(str, names)) or 'none'})"


def number_text(x) -> str:
    """A bound as people write it: ``0``, ``0.5``, ``1e9``, ``1099511627776``."""
    if isinstance(x, int) and abs(x) >= 10**6 and str(abs(x)).rstrip("0") == "1":
        return f"{'-' if x < 0 else ''}1e{len(str(abs(x))) - 1}"
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e6:
        return str(int(x))
    text = repr(x)
    if "e" in text:  # 1e-06 -> 1e-6, 1e+09 -> 1e9
        mantissa, exponent = text.split("e")
        return f"{mantissa}e{int(exponent)}"
    if isinstance(x, float) and abs(x) >= 1e6 and abs(x) == 10 ** round(math.log10(abs(x))):
        return f"{'-' if x < 0 else ''}1e{round(math.log10(abs(x)))}"
    return text


KINDS = {
    "int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
    "pair": "a positive integer or a list of two", "point": "a list of three numbers [x, y, z]",
    "floats": "a list of numbers", "strings": "a list of strings", "table": "a table",
    "events": "a list of [[events]] tables", "cells": "a list of grid cells [[x, y], ...]",
    "vector": "a list of two numbers [x, y]",
}


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@dataclass(frozen=True)
class Key:
    """One scenario key: type, default, one line of doc, unit and range.

    ``low``/``high`` bound every number the key holds (each element of a list);
    ``low_open``/``high_open`` make a bound strict. A violated bound is named
    alone (``must be > 0``, ``must be <= 1e9``) unless ``interval`` asks for the
    whole interval (``must be in [0, 1]``), as for probabilities.
    ``zero_or_low``: 0 is allowed besides ``[low, high]`` (e.g. ``dynamics.speed``).
    ``check(value)`` adds a reason of its own, ``relation(value, table)`` a
    check against the other keys of the same table (e.g. ``epsilon_min <=
    epsilon``), and ``shared`` names a core table where the key may also be
    given (``"learning"``: the old home of the Q-learning parameters).
    """

    kind: str  # one of KINDS
    default: Any
    doc: str
    unit: str = ""
    check: Callable[[Any], str | None] | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    interval: bool = False
    zero_or_low: bool = False
    relation: Callable[[Any, dict], str | None] | None = None
    shared: str | None = None
    max_items: int | None = None  # longest list (strings: longest text)

    def range_text(self) -> str:
        """The range as the docs and ``uavsim plugins`` show it."""
        if self.low is None and self.high is None:
            return ""
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        text = f"{lo}{number_text(self.low) if self.low is not None else '-inf'}, " \
               f"{number_text(self.high) if self.high is not None else 'inf'}{hi}"
        return f"0 or in {text}" if self.zero_or_low else text

    def _bound_problem(self, x) -> str | None:
        if self.zero_or_low and x == 0:
            return None
        below = self.low is not None and (x < self.low or (self.low_open and x == self.low))
        above = self.high is not None and (x > self.high or (self.high_open and x == self.high))
        if not (below or above):
            return None
        if self.zero_or_low:
            return f"must be {self.range_text()}"
        if self.interval:
            return f"must be in {self.range_text()}"
        if below:
            return f"must be {'>' if self.low_open else '>='} {number_text(self.low)}"
        return f"must be {'<' if self.high_open else '<='} {number_text(self.high)}"

    def problem(self, value) -> str | None:
        """Why a value of the right type is out of range, or None."""
        if value is None:
            return None
        if self.max_items is not None and isinstance(value, (list, str)) and len(value) > self.max_items:
            what = "characters" if isinstance(value, str) else "entries"
            return f"must have at most {self.max_items} {what}, got {len(value)}"
        numbers = [value] if _is_number(value) else \
            [x for x in _flat(value) if _is_number(x)] if isinstance(value, list) else []
        for x in numbers:
            reason = self._bound_problem(x)
            if reason:
                return reason
        return self.check(value) if self.check is not None else None

    def coerce(self, value, key: str = ""):
        """The value in canonical form; ValueError with the reason if its type is wrong."""
        return coerce(self.kind, value, key)


def _flat(value):
    for x in value:
        if isinstance(x, list):
            yield from _flat(x)
        else:
            yield x


def _finite(x):
    if isinstance(x, float):
        if not math.isfinite(x):
            raise ValueError(f"must be finite, got {x!r}")
        if 0 < abs(x) < SMALLEST_NORMAL:
            raise ValueError(f"must not be subnormal (0 < |x| < 2.2e-308), got {x!r}")
    return x


def coerce(kind: str, value: Any, key: str = ""):
    """Return ``value`` in canonical form for ``kind``, or raise ValueError with a reason."""
    bad = ValueError(f"must be {KINDS[kind]}, got {type(value).__name__} {show(value)}")
    if kind == "int":
        if not _is_int(value):
            raise bad
        return value
    if kind == "float":
        if not _is_number(value):
            raise bad
        return float(_finite(value)) if isinstance(value, float) else _float_of_int(value)
    if kind == "str":
        if not isinstance(value, str):
            raise bad
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad
        return value
    if kind == "pair":
        if _is_int(value):
            if value <= 0:
                raise ValueError(f"must be positive, got {show(value)}")
            if key == "regions":
                side = math.isqrt(value)
                if side * side != value:
                    raise ValueError(f"{show(value)} regions is not a perfect square; give [Mx, My] instead")
                return [side, side]
            return [value, value]
        if isinstance(value, list) and len(value) == 2 and all(_is_int(x) for x in value):
            return list(value)
        raise bad
    if kind in ("point", "vector"):
        if value is None:
            return None
        size = 3 if kind == "point" else 2
        if isinstance(value, list) and len(value) == size and all(_is_number(x) for x in value):
            return [_float_of_any(x) for x in value]
        raise bad
    if kind == "floats":
        if value is None:
            return None
        if isinstance(value, list) and all(_is_number(x) for x in value):
            return [_float_of_any(x) for x in value]
        raise bad
    if kind == "strings":
        if isinstance(value, list) and all(isinstance(x, str) for x in value):
            return list(value)
        raise bad
    if kind == "cells":
        if value is None:
            return None
        if isinstance(value, list) and all(isinstance(c, list) and len(c) == 2 and all(_is_int(x) for x in c)
                                           for c in value):
            return [list(c) for c in value]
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


def _float_of_int(v: int) -> float:
    try:
        return float(v)
    except OverflowError:
        raise ValueError(f"must be finite, got an integer of {len(str(v))} digits") from None


def _float_of_any(x) -> float:
    return float(_finite(x)) if isinstance(x, float) else _float_of_int(x)


@dataclass
class ParameterSet:
    """The parameters plugins declare, by owner (a strategy or disaster model name: its ``[plugin.NAME]`` table).

    Plugins fill it in their ``uavsim_addparameters(parameters)`` hook with
    :meth:`add`; the scenario checks ``[plugin.NAME]`` tables (and shared
    tables such as ``[learning]``) against it.
    """

    owners: dict[str, dict[str, Key]] = field(default_factory=dict)
    plugin_of: dict[str, str] = field(default_factory=dict)  # owner -> plugin that declared its keys

    def add(self, owner: str, name: str, kind: str, default, doc: str, *, unit: str = "",
            low=None, high=None, low_open: bool = False, high_open: bool = False, interval: bool = False,
            zero_or_low: bool = False, check=None, relation=None, shared: str | None = None,
            max_items: int | None = None) -> None:
        """Declare key ``name`` of table ``[plugin.<owner>]``.

        ``kind`` is one of ``int``, ``float``, ``str``, ``bool``, ``floats``, ``strings``,
        ``cells``, ``vector``, ``point``; every number needs its range (``low``/``high``), so
        that nothing infinite, huge or subnormal reaches the model. ``doc`` is one line.
        ``shared="learning"`` also accepts the key in the core ``[learning]`` table (for the
        keys that lived there before plugins declared their own).
        """
        if kind not in KINDS or kind in ("table", "events", "pair"):
            raise ValueError(f"parameter {owner}.{name}: unknown kind {kind!r}")
        if kind in ("int", "float", "floats", "vector", "point") and (low is None or high is None):
            raise ValueError(f"parameter {owner}.{name}: a number needs both bounds (low and high)")
        if not doc or "\n" in doc:
            raise ValueError(f"parameter {owner}.{name}: needs one line of doc")
        keys = self.owners.setdefault(owner, {})
        if name in keys:
            raise ValueError(f"parameter {owner}.{name} is declared twice")
        keys[name] = Key(kind, default, doc, unit, check=check, low=low, high=high, low_open=low_open,
                         high_open=high_open, interval=interval, zero_or_low=zero_or_low, relation=relation,
                         shared=shared, max_items=max_items)

    def shared(self, table: str) -> dict[str, tuple[str, Key]]:
        """Keys that may also be given in the core table ``table``: name -> (owner, key)."""
        out: dict[str, tuple[str, Key]] = {}
        for owner, keys in self.owners.items():
            for name, key in keys.items():
                if key.shared == table:
                    out.setdefault(name, (owner, key))
        return out
