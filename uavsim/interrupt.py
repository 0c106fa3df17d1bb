"""Ctrl-C and SIGTERM, taken at safe points.

A signal handler that raised at once could interrupt numba's own machinery in
the middle of a compiled call and turn the interruption into an unrelated
error. The command line therefore only notes the signal here; the engine
calls :func:`check` between episodes and between units of work, where
raising ``KeyboardInterrupt`` unwinds cleanly.
"""

from __future__ import annotations

import signal

_seen: dict = {}


def _note(number, frame) -> None:
    _seen["number"] = number


def install() -> None:
    """Route SIGINT and SIGTERM to :func:`check` (the command line does this)."""
    _seen.clear()
    signal.signal(signal.SIGINT, _note)
    signal.signal(signal.SIGTERM, _note)


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a stop was asked for."""
    if "number" in _seen:
        raise KeyboardInterrupt


def exit_code() -> int:
    """128 + the signal that stopped us (SIGINT if none was noted)."""
    return 128 + int(_seen.get("number", signal.SIGINT))
