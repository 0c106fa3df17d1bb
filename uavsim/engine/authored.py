"""Calling a plugin author's code where the engine builds and runs strategies, agents and disaster models.

As pluggy blames the plugin whose hook failed, any mistake there is one line naming the plugin,
what it was building or calling and what went wrong (exit 1), never an "internal error".
"""

from __future__ import annotations

from uavsim.plugin.errors import StrategyError
from uavsim.plugin.params import ScenarioError

#: Exceptions that pass through unchanged: a strategy refusing its parameters stays the user's input
#: error, a StrategyError already names its plugin, and running out of memory is no author's mistake.
PASS = (ScenarioError, StrategyError, MemoryError)


def failure(plugin: str, what: str, call: str, exc: BaseException) -> StrategyError:
    """The one line of ``exc`` raised by ``call`` of the plugin's ``what``."""
    text = str(exc).strip().splitlines()
    return StrategyError(f"plugin {plugin!r}: {what}: {call} failed: {type(exc).__name__}: "
                         f"{text[0][:200] if text else ''}")


def authored(plugin: str, what: str, call: str, make, *args):
    """``make(*args)``: a plugin author's code. A failure is one line naming the plugin, ``what`` and ``call``.

    A :class:`ScenarioError` (a strategy refusing its parameters) stays the user's input error.
    """
    try:
        return make(*args)
    except PASS:
        raise
    except Exception as exc:
        raise failure(plugin, what, call, exc) from None
