"""Every exception of uavsim's contract with its users and plugin authors, and the one-line text they carry.

:class:`ScenarioError` is bad input: a scenario key, an override, an option or
a file, as ``source: key: reason`` on one line (the command line prints it as
``uavsim: error: ...`` and exits 2). The scenario, io and engine layers raise
it; it lives here, at the plugin layer, because plugins raise it too
(``uavsim_configure``, a factory refusing its parameters).
:class:`PluginError` is a plugin that cannot be loaded or offers something
inconsistent (exit 2); :class:`PluginFault` one whose own code is wrong (exit 1).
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
mistake, not the caller's. :func:`authored` calls a plugin's code so that
whatever it raises becomes that one line.
"""

from __future__ import annotations

import numbers
import sys


def show(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters: a 5,000-digit number must not flood a message."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond Python's digit limit for str()
        return f"an integer of more than {sys.get_int_max_str_digits()} digits"
    return text if len(text) <= limit else f"{text[:limit - 20]}...({len(text)} characters)"


def one_line(text: str) -> str:
    """``text`` with every non-printable character escaped, so that a message stays on one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class ScenarioError(ValueError):
    """An invalid scenario: ``source: key: reason``, always on one line."""

    def __init__(self, source: str, key: str, reason: str) -> None:
        self.source, self.key, self.reason = source, key, reason
        where = f"{one_line(source)}: {one_line(key)}" if key else one_line(source)
        super().__init__(f"{where}: {one_line(reason)}")

    def __reduce__(self):
        # Raised in a worker process, it must come back whole (not as "a worker process died").
        return type(self), (self.source, self.key, self.reason)


class PluginError(ScenarioError):
    """A plugin could not be loaded or offers something inconsistent (``source: key: reason``)."""


class PluginFault(PluginError):
    """A plugin's own code is wrong (a factory that cannot be called as the protocol says): the
    author's mistake, not the user's input, so the command exits 1, not 2."""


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


#: Exceptions that pass a plugin's code unchanged (:func:`authored`): a strategy refusing its parameters stays
#: the user's input error, a StrategyError already names its plugin, and running out of memory is no author's
#: mistake.
PASS = (ScenarioError, StrategyError, MemoryError)


def failed(call: str, exc: BaseException) -> str:
    """``CALL failed: TYPE: first line of the message``: what a plugin's ``call`` raised, short."""
    text = str(exc).strip().splitlines()
    return f"{call} failed: {type(exc).__name__}: {text[0][:200] if text else ''}"


def failure(plugin: str, what: str, call: str, exc: BaseException) -> StrategyError:
    """The one line of ``exc`` raised by ``call`` of the plugin's ``what``."""
    return StrategyError(f"plugin {plugin!r}: {what}: {failed(call, exc)}")


def authored(plugin: str, what: str, call: str, make, *args):
    """``make(*args)``: a plugin author's code (a factory, an agent's method, a disaster model).

    As pluggy blames the plugin whose hook failed, a mistake there is one line naming the plugin, what it
    was building or calling and what went wrong (exit 1), never an "internal error". A
    :class:`ScenarioError` (a strategy refusing its parameters) stays the user's input error.
    """
    try:
        return make(*args)
    except PASS:
        raise
    except Exception as exc:
        raise failure(plugin, what, call, exc) from None
