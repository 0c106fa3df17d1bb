"""The end of a slot as one compiled call, with the strategies' own kernels inside.

At the end of every slot the engine runs, in this order: the sensing half
(:func:`uavsim.engine.slotkernels.sensing_phase`), the reward strategy, the mobility
strategy's learn-then-act, and the next slot's start
(:func:`uavsim.engine.slotkernels.end_slot`). Called one by one from Python they cost four
numba dispatches and their glue per slot, about as much as the work itself.

When both strategies declare a compiled kernel (a :class:`uavsim.plugin.protocol.Kernel`:
a module-level ``numba.njit`` function with its fixed leading arguments), the
four are compiled into one kernel here:

* the reward strategy's factory returns the ``Kernel``, called as
  ``(rate, previous, moved)`` and returning the rewards ``(lanes, uavs)``;
* the mobility agent's ``kernel()`` (called at every episode start) returns
  the ``Kernel``, called as ``(t, state, action, reward, next_state, mask,
  alive)`` and returning the actions of slot ``t + 1``.

Without a declared kernel the slot runs on the unfused path, with the same
results: the fused kernel calls the very same functions in the same order.
:func:`check` refuses a declaration that cannot be fused, and a kernel whose
result has the wrong type, before the first slot.

The fused kernel is cached on disk by numba like every other kernel. Its
cache name carries a hash of the source files of both strategy kernels and
of every compiled function they call, in any file, followed call by call
(numba itself only watches the file of the function it caches), so that
editing any of them compiles a new fused kernel instead of reusing a stale one.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import sys
import types

import numba
import numpy as np
from numba.core import types as nbtypes
from numba.core.errors import NumbaError
from numba.core.registry import CPUDispatcher
from numba.experimental import structref

from uavsim.engine import slotkernels
from uavsim.plugin.protocol import Kernel

#: Set to False to run every slot on the unfused path (for checks and debugging).
ENABLED = True


@structref.register
class FusedArgsType(nbtypes.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, nbtypes.unliteral(typ)) for name, typ in fields)


class FusedArgs(structref.StructRefProxy):
    """The fused slot end's one argument beside ``t``: the batch's :class:`uavsim.engine.slotkernels.SlotArrays`
    ``S`` and both strategy kernels' fixed arguments, bound at an episode's start (:func:`fused_args`).

    One bundle because numba types every argument of every call from Python: a tuple that holds a
    structref (a strategy's own bundle, as q-learning's) costs about 30 us a call to type, measured,
    and this bundle about 1 us, less than the ``SlotArrays`` and two tuples it carries.
    """


structref.define_proxy(FusedArgs, FusedArgsType, ["S", "reward_args", "mobility_args"])


@numba.njit(cache=True)
def _new_fused_args(S, reward_args, mobility_args):
    return FusedArgs(S, reward_args, mobility_args)


def fused_args(S, reward_args: tuple, mobility_args: tuple) -> FusedArgs:
    """The :class:`FusedArgs` of the batch's ``S`` and the kernels' fixed arguments (the objects themselves)."""
    return _new_fused_args(S, tuple(reward_args), tuple(mobility_args))


def _slot_end(A, t):
    """Sensing half, reward, learn-then-act and the next slot's start for every lane (docs/model.md#time).

    ``A`` is a :class:`FusedArgs`: ``A.S`` the batch's :class:`uavsim.engine.slotkernels.SlotArrays`, the
    argument of every slot kernel. ``reward_kernel`` and ``mobility_kernel`` are globals of each fused copy
    of this function (see :func:`slot_end`); they are called as the plugin protocol says
    (:class:`uavsim.plugin.protocol.Kernel`). The slot's actions are read
    from, and the next slot's written to, ``I[ACTION]`` (returning an array
    would cost a Python call per slot). Returns ``(deaths, bad)``.
    """
    S = A.S
    died = slotkernels.sensing_phase(S, t)
    reward = reward_kernel(*(A.reward_args + slotkernels.reward_inputs(S)))  # noqa: F821
    inputs = slotkernels.mobility_inputs(S, t, S.I[slotkernels.ACTION], reward)
    action = mobility_kernel(*(A.mobility_args + inputs))  # noqa: F821
    S.I[slotkernels.ACTION] = action
    bad, died_moving = slotkernels.end_slot(S, reward, action)
    return died + died_moving, bad


def bound(kernel, *args):
    """``kernel``'s compiled entry point for these arguments' types, with them bound: call it with ``t``.

    The fused slot end is called once a slot with the same argument (its :class:`FusedArgs`) and
    an int ``t``: numba's dispatcher would type every argument on every call (a structref through
    a Python call) only to find the same overload. Here
    it is looked up once, at the episode's start; the compiled code and its results are the same.
    """
    key = (kernel, *map(_fingerprint, args))
    entry = _ENTRY_POINTS.get(key)
    if entry is None:  # numba's typing in Python costs about 0.1 ms an argument: once per kernel and types
        sig = tuple(kernel.typeof_pyval(a) for a in args) + (numba.typeof(0),)
        entry = _ENTRY_POINTS[key] = kernel.compile(sig)
    return functools.partial(entry, *args)


#: (fused kernel, the arguments' type fingerprints) -> its compiled entry point (see :func:`bound`)
_ENTRY_POINTS: dict = {}


def _fingerprint(value):
    """``value``'s numba type: a structref's own, else ``numba.typeof`` (public; called once per episode and
    argument, so its Python cost does not matter)."""
    numba_type = getattr(value, "_numba_type_", None)
    return numba_type if numba_type is not None else numba.typeof(value)


class KernelError(ValueError):
    """A declared kernel that the engine cannot use; the message says why."""


def compiled(declared):
    """``(kernel, fixed_args)`` of a declared :class:`Kernel`, or None when nothing is declared.

    Raises :class:`KernelError` if the declaration is not a ``Kernel`` of a
    module-level ``numba.njit`` function.
    """
    if declared is None:
        return None
    if not isinstance(declared, Kernel):
        raise KernelError(f"declares {type(declared).__name__} as its kernel; expected a uavsim.Kernel or None")
    kernel = declared.function
    if not isinstance(kernel, CPUDispatcher):
        raise KernelError(f"declares a kernel {getattr(kernel, '__name__', kernel)!r} that is not a numba.njit function")
    py = kernel.py_func
    if getattr(sys.modules.get(py.__module__), py.__name__, None) is not kernel:
        # defined inside a function: its source file does not name it, so it cannot be hashed
        raise KernelError(f"declares a kernel {py.__qualname__!r} that is not a module-level function")
    return kernel, tuple(declared.args)


def _called(kernel) -> list:
    """Every compiled function ``kernel`` calls, directly or through others, in any module (itself first)."""
    seen, order, todo = set(), [], [kernel]
    while todo:
        k = todo.pop()
        if id(k) in seen:
            continue
        seen.add(id(k))
        order.append(k)
        g, codes = k.py_func.__globals__, [k.py_func.__code__]
        names = set()
        while codes:  # names used by the function and the functions nested in it
            c = codes.pop()
            names.update(c.co_names)
            codes += [x for x in c.co_consts if isinstance(x, types.CodeType)]
        for name in sorted(names):
            obj = g.get(name)
            if isinstance(obj, CPUDispatcher):
                todo.append(obj)
            elif isinstance(obj, types.ModuleType):  # module.helper(...)
                todo += [getattr(obj, n) for n in sorted(names) if isinstance(getattr(obj, n, None), CPUDispatcher)]
    return order


def _source_hash(*kernels) -> str:
    h = hashlib.sha256()
    for k in kernels:
        h.update(k.py_func.__module__.encode() + b":" + k.py_func.__qualname__.encode() + b"\0")
        for helper in _called(k):
            h.update(helper.py_func.__module__.encode() + b":" + helper.py_func.__qualname__.encode() + b"\0")
            try:
                with open(inspect.getsourcefile(helper.py_func), "rb") as f:
                    h.update(f.read())
            except (OSError, TypeError):
                h.update(helper.py_func.__code__.co_code)
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def slot_end(reward_kernel, mobility_kernel):
    """The fused end-of-slot kernel for this pair of strategy kernels (compiled once, cached on disk)."""
    # The engine's own kernels are in the hash too: numba keys this cache on this file only.
    tag = _source_hash(reward_kernel, mobility_kernel, slotkernels.sensing_phase, slotkernels.end_slot)
    glob = dict(globals(), reward_kernel=reward_kernel, mobility_kernel=mobility_kernel)
    fn = types.FunctionType(_slot_end.__code__, glob, f"slot_end_{tag}")
    # numba names the cache file after the qualified name, and keys it on this file's source.
    fn.__qualname__ = fn.__name__
    fn.__doc__ = _slot_end.__doc__
    return numba.njit(cache=True, nogil=True)(fn)


def return_type(kernel, args: tuple):
    """The numba type ``kernel(*args)`` returns (compiling it for these argument types if needed).

    Raises :class:`KernelError` with numba's first line if it does not compile.
    """
    try:
        sig = tuple(numba.typeof(a) for a in args)
        kernel.compile(sig)
        return kernel.overloads[sig].signature.return_type
    except (NumbaError, TypeError) as exc:  # TypeError: the wrong number of arguments
        first = next((line.strip() for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        raise KernelError(f"kernel {kernel.py_func.__name__!r} does not compile with the engine's arrays: "
                          f"{first}") from None


def _kinds(args: tuple) -> tuple:
    """What numba's type of each argument depends on, read cheaply (numba.typeof costs ~5 us an array)."""
    return tuple((a.dtype, a.ndim, a.flags.c_contiguous, a.flags.f_contiguous) if type(a) is np.ndarray else type(a)
                 for a in args)


_CHECKED: set = set()  # (kernel, dtype, argument kinds) already found to return the right type


def returns_array(kernel, args: tuple, dtype, what: str) -> None:
    """Refuse a kernel that does not return a 2-D array of ``dtype`` for these arguments.

    Checked at every episode start; the answer is kept per kernel and argument kinds,
    so that only the first episode pays for numba's typing.
    """
    key = (kernel, np.dtype(dtype), _kinds(args))
    if key in _CHECKED:
        return
    rt = return_type(kernel, args)
    if not (isinstance(rt, numba.types.Array) and rt.ndim == 2 and rt.dtype == numba.from_dtype(np.dtype(dtype))):
        raise KernelError(f"kernel {kernel.py_func.__name__!r} returns {rt} as {what}; "
                          f"expected a 2-D {np.dtype(dtype).name} array (lanes, uavs)")
    _CHECKED.add(key)


def fuse(reward, mobility):
    """``(kernel, reward_args, mobility_args)`` for the slot's end, or None unless both strategies declare kernels.

    ``reward`` and ``mobility`` are the ``(kernel, fixed_args)`` pairs of
    :func:`compiled`. ``kernel(fused_args(S, reward_args, mobility_args), t)``, with ``S`` the batch's
    :class:`uavsim.engine.slotkernels.SlotArrays`, returns ``(deaths, bad)`` and leaves the next actions in ``I[ACTION]``,
    as the unfused calls would.
    """
    if not ENABLED or reward is None or mobility is None:
        return None
    return slot_end(reward[0], mobility[0]), reward[1], mobility[1]
