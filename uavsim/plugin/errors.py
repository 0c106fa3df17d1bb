"""The exceptions of the Python API, besides :class:`uavsim.ScenarioError` (a bad scenario or override).

:class:`UsageError` is a bad argument to a function of uavsim: a value of the
wrong type (``parallel_env(sets=5)``, ``reset(seed=1.9)``) or out of range
(``reset(seed=-1)``, ``jobs=0``). It is both a ``ValueError`` and a
``TypeError``, so that code catching either of Python's own also catches it,
and its message says which argument and why, on one line.
:class:`InvalidAction` is a :class:`UsageError` of ``UavEnv.step``: actions
that are not a dict, an unknown agent, an action that is not an integer of
``Discrete(5)``. Nothing is ever rounded or truncated: 2.5 is refused, not
taken as 2.
:class:`StrategyError` is a plugin's strategy at fault while the engine runs it
(a bare int where regions are expected, an agent without ``act``): the author's
mistake, not the caller's.
"""

from __future__ import annotations

import numbers


class UsageError(ValueError, TypeError):
    """A bad argument to uavsim's API: the message names it and says why."""


class InvalidAction(UsageError):
    """Actions ``UavEnv.step`` cannot take: not a dict, an unknown agent, or not an integer 0..4."""


class StrategyError(RuntimeError):
    """A plugin's strategy returned what the model cannot use, or raised: one line naming the plugin,
    the extension point and the strategy (``plugin 'NAME': POINT strategy 'S': REASON``)."""


def is_integer(value) -> bool:
    """An integer (Python's or numpy's, a 0-d integer array), not a bool and not a float of integral value."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return False
    if isinstance(value, numbers.Integral):
        return True
    return getattr(value, "shape", None) == () and getattr(getattr(value, "dtype", None), "kind", "") in "iu" \
        and getattr(value, "dtype", None) is not None


def check_integer(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int, or :class:`UsageError` when it is no integer or outside ``[low, high]``."""
    if not is_integer(value):
        raise UsageError(f"{name} must be an integer, got {type(value).__name__} {value!r:.60}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f"{low}..{high}" if low is not None and high is not None else \
            f">= {low}" if low is not None else f"<= {high}"
        raise UsageError(f"{name} must be {bounds}, got {value}")
    return value
