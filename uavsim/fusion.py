"""The end of a slot as one compiled call, with the strategies' own kernels inside.

At the end of every slot the engine runs, in this order: the sensing half
(:func:`uavsim.slotkernels.sensing_phase`), the reward strategy, the mobility
strategy's learn-then-act, and the next slot's start
(:func:`uavsim.slotkernels.end_slot`). Called one by one from Python they cost four
numba dispatches and their glue per slot, about as much as the work itself.

When both strategies hand the engine *compiled* per-slot functions, the
four are compiled into one kernel here. A strategy is compiled when its
per-slot callable is a :func:`functools.partial` of a module-level
``numba.njit`` function, with keyword-free leading arguments:

* the reward: ``partial(kernel, *fixed)`` called as ``(rate, previous, moved)``
  returning the rewards ``(lanes, uavs)``;
* the mobility agent's ``learn_act`` attribute (read at every episode start):
  ``partial(kernel, *fixed)`` called as ``(t, state, action, reward,
  next_state, mask, alive)`` returning the actions of slot ``t + 1``.

Anything else (a plain Python function, a closure, a bound method) runs on
the unfused path, with the same results: the fused kernel calls the very
same functions in the same order.

The fused kernel is cached on disk by numba like every other kernel. Its
cache name carries a hash of the source files of both strategy kernels, so
that editing a plugin's kernel compiles a new fused kernel instead of
reusing a stale one (numba itself only watches the file of the function it
caches). A kernel that calls compiled helpers from *other* files is not
covered by that hash; see the README's plugin guide.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import sys
import types

import numba
from numba.core.registry import CPUDispatcher

from uavsim import slotkernels

#: Set to False to run every slot on the unfused path (for checks and debugging).
ENABLED = True


def _slot_end(maps, I, B, F, spectrum, tx_cost, slots_75, available, next_state, move_cost, relay,
              reward_args, mobility_args, t):
    """Sensing half, reward, learn-then-act and the next slot's start for every lane (SPEC 6).

    ``reward_kernel`` and ``mobility_kernel`` are globals of each fused copy
    of this function (see :func:`slot_end`). The slot's actions are read
    from, and the next slot's written to, ``I[ACTION]`` (returning an array
    would cost a Python call per slot). Returns ``(deaths, bad)``.
    """
    died = slotkernels.sensing_phase(maps, I, B, F, spectrum, tx_cost, slots_75, t)
    reward = reward_kernel(*(reward_args + (F[slotkernels.RATE], F[slotkernels.PREV_RATE], B[slotkernels.MOVED])))  # noqa: F821
    action = mobility_kernel(*(mobility_args + (t, I[slotkernels.BEFORE], I[slotkernels.ACTION], reward,  # noqa: F821
                                                I[slotkernels.STATE], B[slotkernels.LEARNS], B[slotkernels.ALIVE])))
    I[slotkernels.ACTION] = action
    bad, died_moving = slotkernels.end_slot(I, B, F, available, next_state, move_cost, relay, tx_cost, spectrum, reward,
                                      action)
    return died + died_moving, bad


def compiled(fn):
    """``(kernel, fixed_args)`` if ``fn`` is a partial of a module-level numba function, else None."""
    if not isinstance(fn, functools.partial) or fn.keywords or not isinstance(fn.func, CPUDispatcher):
        return None
    kernel = fn.func
    py = kernel.py_func
    if getattr(sys.modules.get(py.__module__), py.__name__, None) is not kernel:
        return None  # defined inside a function: its source file does not name it, so it cannot be hashed
    return kernel, tuple(fn.args)


def _source_hash(*kernels) -> str:
    h = hashlib.sha256()
    for k in kernels:
        h.update(k.py_func.__module__.encode() + b":" + k.py_func.__qualname__.encode() + b"\0")
        try:
            with open(inspect.getsourcefile(k.py_func), "rb") as f:
                h.update(f.read())
        except (OSError, TypeError):
            h.update(k.py_func.__code__.co_code)
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def slot_end(reward_kernel, mobility_kernel):
    """The fused end-of-slot kernel for this pair of strategy kernels (compiled once, cached on disk)."""
    tag = _source_hash(reward_kernel, mobility_kernel)
    glob = dict(globals(), reward_kernel=reward_kernel, mobility_kernel=mobility_kernel)
    fn = types.FunctionType(_slot_end.__code__, glob, f"slot_end_{tag}")
    # numba names the cache file after the qualified name, and keys it on this file's source.
    fn.__qualname__ = fn.__name__
    fn.__doc__ = _slot_end.__doc__
    return numba.njit(cache=True, nogil=True)(fn)


def fuse(reward, learn_act):
    """``(kernel, reward_args, mobility_args)`` for the slot's end, or None unless both strategies are compiled.

    ``kernel(maps, I, B, F, spectrum, tx_cost, slots_75, available, next_state,
    move_cost, relay, reward_args, mobility_args, t)`` returns ``(deaths,
    bad)`` and leaves the next actions in ``I[ACTION]``, as the unfused calls
    would.
    """
    if not ENABLED:
        return None
    r, m = compiled(reward), compiled(learn_act)
    if r is None or m is None:
        return None
    return slot_end(r[0], m[0]), r[1], m[1]
