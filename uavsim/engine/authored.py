"""Calling a plugin author's code where the engine builds strategies, agents and disaster models.

As pluggy blames the plugin whose hook failed, any mistake there is one line naming the plugin,
what it was building and what went wrong (exit 1), never an "internal error".
"""

from __future__ import annotations

from uavsim.engine.emergency_centre import StrategyError
from uavsim.plugin.params import ScenarioError


def authored(plugin: str, what: str, call: str, make, *args):
    """``make(*args)``: a plugin author's code. A failure is one line naming the plugin, ``what`` and ``call``.

    A :class:`ScenarioError` (a strategy refusing its parameters) stays the user's input error.
    """
    try:
        return make(*args)
    except (ScenarioError, StrategyError, MemoryError):
        raise
    except Exception as exc:
        text = str(exc).strip().splitlines()
        raise StrategyError(f"plugin {plugin!r}: {what}: {call} failed: {type(exc).__name__}: "
                            f"{text[0][:200] if text else ''}") from None
