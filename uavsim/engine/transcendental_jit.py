"""The compiled twin of :mod:`uavsim.physics.transcendental`: the same bits, faster.

The physics module evaluates ``log2`` and ``power`` in double-double
arithmetic with one numpy ufunc per ``+ - * /``: exact, but about 150 small
ufunc calls per ``log2``, which is most of the time of a small grid's slot.
Here the same operations, in the same order, run in one numba loop per array.

Why the bits are the same:
- The error-free transformations and double-double operations are the physics
  module's own functions (``two_sum`` ... ``dd_div``): their code objects are
  compiled as they are, with their calls bound to the compiled twins.
- ``series``, ``log2_dd`` and ``exp2_dd`` are written again as scalar loops,
  statement for statement; ``math.frexp`` and ``math.ldexp`` are the C
  library's, exact like numpy's.
- No ``fastmath``: without it numba's LLVM IR carries no ``contract``,
  ``reassoc`` or ``fast`` flags, so LLVM may neither fuse ``a * b + c`` into one
  FMA nor reorder a sum, and every operation is one IEEE-754 rounding, as in numpy.
  tests/engine/test_transcendental_jit.py checks the IR and the machine code for that.
- The tests compare the twin with the numpy reference on hundreds of thousands
  of inputs and with MPFR.

Importing this module registers the twin (``transcendental.use_compiled``).
"""

from __future__ import annotations

import hashlib
import math
import types
from pathlib import Path

import numba
import numpy as np

from uavsim.physics import transcendental as ref

#: Every function compiled without fastmath: see the module's docstring.
jit = numba.njit(cache=True, nogil=True)

# numba's on-disk cache is keyed on a function's own file, not on the files of what it calls: the
# loops below close over a digest of the physics module, which numba hashes into the cache key, so
# an edit there recompiles them instead of loading a stale twin.
_PHYSICS_DIGEST = hashlib.sha256(Path(ref.__file__).read_bytes()).hexdigest()


def _twin(fn, namespace: dict):
    """``fn``'s own code, compiled, with its global names looked up in ``namespace`` first."""
    scope = dict(vars(ref))
    scope.update(namespace)
    return numba.njit(nogil=True)(types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__))


_ops: dict = {}
for _name in ("two_sum", "fast_two_sum", "split", "two_prod", "dd_add", "dd_mul", "dd_div"):
    _ops[_name] = _twin(getattr(ref, _name), _ops)  # each sees the twins compiled before it
two_sum, fast_two_sum, two_prod = _ops["two_sum"], _ops["fast_two_sum"], _ops["two_prod"]
dd_add, dd_mul, dd_div = _ops["dd_add"], _ops["dd_mul"], _ops["dd_div"]

LOG_C_HI, LOG_C_LO, ATANH_HI, ATANH_LO = ref.LOG_C_HI, ref.LOG_C_LO, ref.ATANH_HI, ref.ATANH_LO
EXP_HI, EXP_LO, EXP2_C_HI, EXP2_C_LO = ref.EXP_HI, ref.EXP_LO, ref.EXP2_C_HI, ref.EXP2_C_LO
INV_LN2_HI, INV_LN2_LO, LN2_HI, LN2_LO = ref.INV_LN2_HI, ref.INV_LN2_LO, ref.LN2_HI, ref.LN2_LO
ATANH_DD, EXP_DD, TABLE_STEP = ref.ATANH_DD, ref.EXP_DD, ref.TABLE_STEP


@numba.njit(nogil=True)
def series(xh, xl, c_hi, c_lo, first_dd):
    """:func:`uavsim.physics.transcendental.series` for one element."""
    n = c_hi.shape[0]
    t = c_hi[n - 1]
    for k in range(n - 2, first_dd - 1, -1):
        t = t * xh + c_hi[k]
    ah, al = t, 0.0
    for k in range(first_dd - 1, -1, -1):
        ah, al = dd_mul(ah, al, xh, xl)
        ah, al = dd_add(ah, al, c_hi[k], c_lo[k])
    return ah, al


@numba.njit(nogil=True)
def log2_dd(x):
    """:func:`uavsim.physics.transcendental.log2_dd` for one element."""
    m, e = math.frexp(x)  # m in [0.5, 1)
    if m < 0.75:
        m = m * 2.0
        e = e - 1
    j = int(math.floor((m - 1.0) * TABLE_STEP + 0.5))  # -16..32
    c = 1.0 + j / TABLE_STEP
    dh, dl = two_sum(m, c)
    sh, sl = dd_div(m - c, 0.0, dh, dl)
    zh, zl = dd_mul(sh, sl, sh, sl)
    ph, pl = series(zh, zl, ATANH_HI, ATANH_LO, ATANH_DD)
    ph, pl = dd_mul(sh, sl, ph, pl)
    lh, ll = dd_add(LOG_C_HI[j + 16], LOG_C_LO[j + 16], 2.0 * ph, 2.0 * pl)
    lh, ll = dd_mul(lh, ll, INV_LN2_HI, INV_LN2_LO)
    return dd_add(float(e), 0.0, lh, ll)


@numba.njit(nogil=True)
def exp2_dd(th, tl):
    """:func:`uavsim.physics.transcendental.exp2_dd` for one element."""
    k = math.floor(th + 0.5)
    f = th - k
    i = int(math.floor(f * TABLE_STEP + 0.5))  # -32..32
    rh, rl = two_sum(f - i / TABLE_STEP, tl)
    gh, gl = dd_mul(rh, rl, LN2_HI, LN2_LO)
    eh, el = series(gh, gl, EXP_HI, EXP_LO, EXP_DD)
    eh, _ = dd_mul(EXP2_C_HI[i + 32], EXP2_C_LO[i + 32], eh, el)
    return math.ldexp(eh, int(k))


def _loops(digest: str):
    @jit
    def log2_array(x):
        digest  # noqa: B018 (in the cache key: see _PHYSICS_DIGEST)
        out = np.empty_like(x)
        for n in range(x.shape[0]):
            out[n] = log2_dd(x[n])[0]
        return out

    @jit
    def power_array(x, y):
        digest  # noqa: B018
        out = np.empty_like(x)
        for n in range(x.shape[0]):
            lh, ll = log2_dd(x[n])
            th, tl = dd_mul(lh, ll, y[n], 0.0)
            if abs(th) <= 1100.0:
                out[n] = exp2_dd(th, tl)
            else:
                out[n] = math.inf if th > 0 else 0.0
        return out

    return log2_array, power_array


log2_array, power_array = _loops(_PHYSICS_DIGEST)
ref.use_compiled(log2_array, power_array)
