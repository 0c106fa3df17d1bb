"""``log2`` and ``power`` with the same bits on every machine.

numpy's float64 ``log2`` and ``power`` are CPU-dispatched: on a CPU with
AVX-512 (numpy's ``X86_V4``) they run Intel's SVML, elsewhere the C library's
code, and the two differ in the last bit for some inputs. With them the rate maps, and
the throughput sums in ``episodes.csv``, would depend on the CPU
(``numpy.lib.introspect.opt_func_info(func_name="log2")`` lists the targets).

Here both are evaluated in double-double arithmetic (about 104 bits), built
only from ``+ - * /`` in a fixed order, each one exactly rounded IEEE-754
operation, then rounded once to float64. They are plain numpy: each ``+ - * /``
is its own ufunc over the array, so nothing reorders them or fuses a multiply and
an add into an FMA, and elementwise arithmetic rounds the same way at any SIMD
width (only numpy's transcendental ufuncs are dispatched to code that rounds
differently). The physics layer stays free of numba. The
result is the same bit pattern on every CPU, and it is the correctly rounded
value except for inputs whose exact result lies within about 2^-100 (relative)
of a halfway point between two doubles; the tests compare with MPFR and never
met one. ``frexp`` and ``ldexp`` only move the exponent, exactly.

Algorithms: Dekker's and Knuth's error-free transformations (two-sum, split,
two-product). ``log m = log c + 2 atanh((m - c) / (m + c))`` with ``c`` the
nearest multiple of 1/64 to the mantissa ``m`` in [0.75, 1.5) and ``log c``
from a table; ``2^f = 2^(i/64) exp(g)`` with ``2^(i/64)`` from a table and
``exp g`` by its Taylor series, after taking out the nearest power of two. Terms too small to matter beyond 2^-104 are summed in float64.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext

import numpy as np

#: Veltkamp's splitter 2^27 + 1: ``a`` = hi + lo with 26-bit halves, exactly.
SPLIT = 134217729.0
#: log c_j for c_j = 1 + j / 64, j = -16..32 (the mantissa's nearest table point)
TABLE_STEP = 64


def _dd(value: Decimal) -> tuple[float, float]:
    """``value`` as the unevaluated sum hi + lo of two doubles."""
    hi = float(value)
    return hi, float(value - Decimal(hi))


with localcontext() as _ctx:
    _ctx.prec = 60
    _LN2 = Decimal(2).ln()
    LN2_HI, LN2_LO = _dd(_LN2)
    INV_LN2_HI, INV_LN2_LO = _dd(1 / _LN2)
    _LOG_C = np.array([_dd((1 + Decimal(j) / TABLE_STEP).ln()) for j in range(-16, 33)])
    #: 1 / (2k + 1), k = 0..7: atanh(s) / s in z = s^2, |s| <= 2^-7.5 (truncation below 2^-106)
    _ATANH = np.array([_dd(Decimal(1) / (2 * k + 1)) for k in range(8)])
    #: 2^(i / 64), i = -32..32 (the nearest table point of the fraction of the exponent)
    _EXP2_C = np.array([_dd(Decimal(2) ** (Decimal(i) / TABLE_STEP)) for i in range(-32, 33)])
    #: 1 / n!, n = 0..11: exp(g) for |g| <= ln(2) / 128 (truncation below 2^-107)
    _EXP = np.array([_dd(Decimal(1) / math.factorial(n)) for n in range(12)])
LOG_C_HI, LOG_C_LO = np.ascontiguousarray(_LOG_C[:, 0]), np.ascontiguousarray(_LOG_C[:, 1])
ATANH_HI, ATANH_LO = np.ascontiguousarray(_ATANH[:, 0]), np.ascontiguousarray(_ATANH[:, 1])
EXP_HI, EXP_LO = np.ascontiguousarray(_EXP[:, 0]), np.ascontiguousarray(_EXP[:, 1])
EXP2_C_HI, EXP2_C_LO = np.ascontiguousarray(_EXP2_C[:, 0]), np.ascontiguousarray(_EXP2_C[:, 1])
#: Series terms from these on are summed in float64: their rounding stays below 2^-104 of the whole.
ATANH_DD, EXP_DD = 4, 6


# Each function works elementwise on float64 arrays: every ``+ - * /`` is one numpy ufunc, one
# IEEE-754 rounding per element in the order written, whatever SIMD width numpy picks (only the
# transcendental ufuncs are dispatched to code that rounds differently).


def two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def fast_two_sum(a, b):  # |a| >= |b|
    s = a + b
    return s, b - (s - a)


def split(a):
    t = SPLIT * a
    hi = t - (t - a)
    return hi, a - hi


def two_prod(a, b):
    p = a * b
    ah, al = split(a)
    bh, bl = split(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def dd_add(ah, al, bh, bl):
    s, e = two_sum(ah, bh)
    t, f = two_sum(al, bl)
    s, e = fast_two_sum(s, e + t)
    return fast_two_sum(s, e + f)


def dd_mul(ah, al, bh, bl):
    p, e = two_prod(ah, bh)
    return fast_two_sum(p, e + (ah * bl + al * bh))


def dd_div(ah, al, bh, bl):
    q1 = ah / bh
    ph, pl = dd_mul(bh, bl, q1, 0.0)
    rh, rl = dd_add(ah, al, -ph, -pl)
    q2 = rh / bh
    ph, pl = dd_mul(bh, bl, q2, 0.0)
    rh, rl = dd_add(rh, rl, -ph, -pl)
    q3 = rh / bh
    q1, q2 = fast_two_sum(q1, q2)
    return dd_add(q1, q2, q3, 0.0)


def series(xh, xl, c_hi, c_lo, first_dd):
    """``sum_k c_k x^k`` by Horner's rule: float64 for ``k >= first_dd``, double-double below."""
    n = c_hi.shape[0]
    t = np.full_like(xh, c_hi[n - 1])
    for k in range(n - 2, first_dd - 1, -1):
        t = t * xh + c_hi[k]
    ah, al = t, np.zeros_like(xh)
    for k in range(first_dd - 1, -1, -1):
        ah, al = dd_mul(ah, al, xh, xl)
        ah, al = dd_add(ah, al, c_hi[k], c_lo[k])
    return ah, al


def log2_dd(x):
    """log2 of positive finite ``x`` (a float64 array) as a double-double ``(hi, lo)``."""
    m, e = np.frexp(x)  # m in [0.5, 1)
    low = m < 0.75
    m = np.where(low, m * 2.0, m)
    e = np.where(low, e - 1, e)
    j = np.floor((m - 1.0) * TABLE_STEP + 0.5).astype(np.int64)  # -16..32
    c = 1.0 + j / TABLE_STEP
    # s = (m - c) / (m + c); m - c is exact (Sterbenz), log m = log c + 2 atanh s
    dh, dl = two_sum(m, c)
    sh, sl = dd_div(m - c, 0.0, dh, dl)
    zh, zl = dd_mul(sh, sl, sh, sl)
    ph, pl = series(zh, zl, ATANH_HI, ATANH_LO, ATANH_DD)
    ph, pl = dd_mul(sh, sl, ph, pl)
    lh, ll = dd_add(LOG_C_HI[j + 16], LOG_C_LO[j + 16], 2.0 * ph, 2.0 * pl)
    lh, ll = dd_mul(lh, ll, INV_LN2_HI, INV_LN2_LO)
    return dd_add(e.astype(np.float64), 0.0, lh, ll)


def exp2_dd(th, tl):
    """``2 ** (th + tl)`` rounded to float64, for ``|th| <= 1100``."""
    k = np.floor(th + 0.5)
    f = th - k  # exact: k is th's nearest integer; |f| <= 1/2
    i = np.floor(f * TABLE_STEP + 0.5).astype(np.int64)  # -32..32
    # 2^(f + tl) = 2^(i/64) exp(g), g = (f - i/64 + tl) ln 2; f - i/64 is exact (Sterbenz)
    rh, rl = two_sum(f - i / TABLE_STEP, tl)
    gh, gl = dd_mul(rh, rl, LN2_HI, LN2_LO)
    eh, el = series(gh, gl, EXP_HI, EXP_LO, EXP_DD)
    eh, _ = dd_mul(EXP2_C_HI[i + 32], EXP2_C_LO[i + 32], eh, el)
    return np.ldexp(eh, k.astype(np.int64))


#: The compiled twin, ``(log2_impl, power_impl)``, or ``None`` for the numpy code above.
_compiled: tuple | None = None


def use_compiled(log2_impl=None, power_impl=None) -> tuple | None:
    """Let :func:`log2` and :func:`power` call a compiled twin of this module's arithmetic.

    ``log2_impl(x)`` takes a contiguous 1-D float64 array of positive finite
    numbers; ``power_impl(x, y)`` two of the same length (``y`` finite). Both
    return a new float64 array and must give the same bits as :func:`log2_dd`
    and :func:`exp2_dd` here, which stay the reference and the fallback:
    :mod:`uavsim.engine.transcendental_jit` registers numba's twin when the
    engine is imported, and tests/engine/test_transcendental_jit.py proves it equal
    bit for bit. The inputs are checked here first, whoever computes.
    ``use_compiled()`` goes back to numpy. Returns the pair it replaced.
    """
    global _compiled
    if (log2_impl is None) != (power_impl is None):
        raise ValueError("use_compiled needs both log2_impl and power_impl, or neither")
    previous, _compiled = _compiled, (None if log2_impl is None else (log2_impl, power_impl))
    return previous


def _checked(x, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(x) & (x > 0)):
        raise ValueError(f"{what} needs positive finite numbers")
    return x


def log2(x) -> np.ndarray:
    """``log2(x)`` for positive finite ``x`` (any shape), the same bits on every machine."""
    x = _checked(x, "log2")
    if _compiled is not None:
        return _compiled[0](np.ascontiguousarray(x.reshape(-1))).reshape(x.shape)
    return log2_dd(x.reshape(-1))[0].reshape(x.shape)


def power(x, y) -> np.ndarray:
    """``x ** y`` for positive finite ``x`` and finite ``y`` (broadcast), the same bits on every machine.

    ``2 ** (y log2 x)``, with ``y log2 x`` in double-double. Results in
    float64's normal range are correctly rounded (see the module); beyond it
    they are ``inf`` or ``0`` (or a subnormal rounded twice).
    """
    x = _checked(x, "power")
    y = np.asarray(y, dtype=np.float64)
    if not np.all(np.isfinite(y)):
        raise ValueError("power needs a finite exponent")
    shape = np.broadcast_shapes(x.shape, y.shape)
    xs, ys = np.broadcast_to(x, shape).reshape(-1), np.broadcast_to(y, shape).reshape(-1)
    if _compiled is not None:
        return _compiled[1](np.ascontiguousarray(xs), np.ascontiguousarray(ys)).reshape(shape)
    lh, ll = log2_dd(xs)
    th, tl = dd_mul(lh, ll, ys, 0.0)
    inside = np.abs(th) <= 1100.0
    out = np.where(th > 0, np.inf, 0.0)
    if inside.any():
        out[inside] = exp2_dd(th[inside], tl[inside])
    return out.reshape(shape)
