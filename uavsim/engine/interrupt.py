"""Ctrl-C and SIGTERM, taken at safe points, and never more than 2 s late.

A signal handler that raised at once could interrupt numba's own machinery in
the middle of a compiled call and turn the interruption into an unrelated
error. The command line therefore only notes the signal here; the engine
calls :func:`check` between episodes, every few slots and between units of
work, where raising ``KeyboardInterrupt`` unwinds cleanly.

Some phases have no such point: a numba compilation, a large allocation, a
figure's layout. A watchdog therefore ends the process :data:`GRACE_S`
seconds after the signal if it has not unwound by then. It waits for an
atomic write in progress to finish (:data:`uavsim.io.atomic.WRITING`), ends the
worker processes, and exits with 128 + the signal: the files already written
are complete, and the manifest lists the finished runs for ``--resume``.

Once the command has returned, the interpreter's own teardown (which puts the
default handlers back before it frees the modules) ignores both signals: a
stop that comes after the final manifest changes nothing and the exit code
stays the command's (0), never a death by the signal.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
import time

GRACE_S = 1.5  # the watchdog's delay: the process is gone within 2 s of the signal
_seen: dict = {}
_STOPS = (signal.SIGINT, signal.SIGTERM)
children: set[int] = set()  # worker processes to end with us (pids)


def _note(number, frame) -> None:
    first = "number" not in _seen
    _seen["number"] = number
    if first:
        threading.Thread(target=_watchdog, args=(number,), daemon=True, name="uavsim-interrupt").start()


def _watchdog(number: int) -> None:
    from uavsim.io.atomic import WRITING

    time.sleep(GRACE_S)
    if _seen.get("finished"):
        return  # the command completed (its manifest says so): it exits 0 by itself
    deadline = time.monotonic() + 0.4
    while WRITING.is_set() and time.monotonic() < deadline:
        time.sleep(0.005)
    end_children()
    try:
        if not _seen.get("reported"):
            sys.stderr.write(message() + "\n")
        sys.stderr.flush()
    finally:
        os._exit(128 + int(number))


def end_children() -> None:
    """SIGKILL the worker processes still registered."""
    for pid in list(children):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    children.clear()


def message() -> str:
    """What an interrupted command says: ``--resume`` only for a command that has it."""
    if _seen.get("resumable", True):
        return ("uavsim: interrupted; only complete files were written, and manifest.json lists the finished runs: "
                "continue with --resume")
    return "uavsim: interrupted; no half-written file was left"


def install(resumable: bool = True) -> None:
    """Route SIGINT and SIGTERM to :func:`check` (the command line does this).

    ``resumable``: whether the command has ``--resume`` (what the watchdog's message says).
    """
    _seen.clear()
    _seen["resumable"] = resumable
    signal.signal(signal.SIGINT, _note)
    signal.signal(signal.SIGTERM, _note)
    if not _installed:
        _installed.append(True)
        atexit.register(_ignore_stops)


_installed: list = []


def _ignore_stops() -> None:
    """At the interpreter's exit (after the command returned): a late signal is ignored, not fatal."""
    if threading.current_thread() is threading.main_thread():
        for number in _STOPS:
            try:
                signal.signal(number, signal.SIG_IGN)
            except (OSError, ValueError):
                pass


def requested() -> bool:
    """Whether a stop was asked for."""
    return "number" in _seen


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a stop was asked for."""
    if "number" in _seen:
        raise KeyboardInterrupt


def finished() -> None:
    """Everything is written: a stop asked for from now on is too late to change anything."""
    _seen["finished"] = True


def reported() -> None:
    """The command has said it was interrupted: the watchdog only ends the process."""
    _seen["reported"] = True


def exit_code() -> int:
    """128 + the signal that stopped us (SIGINT if none was noted)."""
    return 128 + int(_seen.get("number", signal.SIGINT))
