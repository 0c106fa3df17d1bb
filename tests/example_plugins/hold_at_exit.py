"""Holds the process at its very end, while the interpreter frees its modules (for the late-SIGTERM test).

When the interpreter clears this module, ``_hold`` goes first and its
``__del__`` writes ``UAVSIM_HOLD_READY``, then waits for ``UAVSIM_HOLD_GO`` to
exist: a signal sent in between arrives after the command has returned, its
final manifest written, when the interpreter has put the default handlers back.
"""
import os
import time


class _Hold:
    # The builtins may be gone by then: everything is bound in advance.
    def __del__(self, _open=os.open, _close=os.close, _exists=os.path.exists, _get=os.environ.get,
                _sleep=time.sleep, _now=time.monotonic, _flags=os.O_CREAT | os.O_WRONLY):
        ready, go = _get("UAVSIM_HOLD_READY"), _get("UAVSIM_HOLD_GO")
        if not ready or not go:
            return
        _close(_open(ready, _flags))
        deadline = _now() + 120  # a bound for a test that went wrong, not a timing
        while not _exists(go) and _now() < deadline:
            _sleep(0.01)


_hold = _Hold()
