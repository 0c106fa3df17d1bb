"""The compiled twin of log2 and power (uavsim.engine.transcendental_jit) gives the numpy reference's bits.

The numpy code of uavsim.physics.transcendental is the reference (and the path of anything that
imports the physics without the engine); the twin must equal it bit for bit on every input, and
MPFR as the reference does. Both paths run here: the numpy one with the twin unregistered.
"""

from __future__ import annotations

import re
import subprocess
import sys

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples
from test_transcendental import base, exponent, mpfr_log2, mpfr_pow, near_one, positive
from uavsim.engine import transcendental_jit as jit
from uavsim.physics import transcendental as ref

TINY = 5e-324  # the smallest subnormal
POWER_EXPONENTS = np.array([-2.0, -3.0, -4.0, -2.5, -3.5, 0.5, 2.0, -1.0, -2.7, 1.0, 0.0])


@pytest.fixture
def numpy_only():
    """The reference path: the twin unregistered for the test, registered again after it."""
    previous = ref.use_compiled()
    yield
    ref.use_compiled(*previous)


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def numpy_power(x, y):
    previous = ref.use_compiled()
    try:
        with np.errstate(over="ignore"):  # numpy's ldexp says so when a result is inf
            return ref.power(x, y)
    finally:
        ref.use_compiled(*previous)


def log2_sample(rng, n: int) -> np.ndarray:
    """Positive finite doubles: the whole range, subnormals, near 1, every table entry and its edges."""
    mant = rng.uniform(0.5, 1.0, n)
    parts = [
        np.ldexp(mant, rng.integers(-1073, 1025, n)),  # every binade, subnormals included
        np.ldexp(mant[: n // 8], rng.integers(-1073, -1021, n // 8)),  # subnormals
        np.array([TINY, 2 * TINY, 3 * TINY, 2.0 ** -1022, np.nextafter(2.0 ** -1022, 0), np.finfo(float).max,
                  np.nextafter(np.finfo(float).max, 0)]),
        1.0 + np.arange(-2000, 2000) * np.finfo(float).eps / 2,  # the doubles around 1
        1.0 + rng.uniform(-1e-6, 1e-6, n // 8),
        1.0 + rng.uniform(0, 1e7, n // 4),  # 1 + an SNR (the channel's log2)
    ]
    # every table point c_j = 1 + j/64 of the mantissa in [0.75, 1.5), the midpoints between them
    # (where j is chosen) and the next doubles on both sides, in several binades
    j = np.arange(-16, 33)
    for point in (1.0 + j / 64, 1.0 + (j + 0.5) / 64):
        near = np.concatenate([point, np.nextafter(point, 0), np.nextafter(point, 2)])
        parts.append(np.ldexp(np.repeat(near, 9), np.tile(np.arange(-4, 5), near.size)))
        parts.append(np.repeat(near, 64) * (1.0 + rng.uniform(-1e-3, 1e-3, 64 * near.size)))
    x = np.concatenate(parts)
    return x[(x > 0) & np.isfinite(x)]


def power_sample(rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Distances in metres with the channel's path-loss exponents, every 2^(i/64) entry, overflow and underflow."""
    cell = rng.choice([1.0, 10.0, 25.0, 50.0, 100.0], n)
    grid = np.sqrt(rng.integers(1, 2 * 128 ** 2, n).astype(float)) * cell  # cell-centre distances
    d = np.concatenate([grid, rng.uniform(1.0, 2000.0, n), rng.uniform(1e-3, 1e5, n)])
    xs = [d, np.full(64 * 65, 2.0), rng.uniform(1e-3, 10.0, n // 4), np.full(n // 4, 10.0)]
    i = np.arange(-32, 33)
    ys = [rng.choice(POWER_EXPONENTS, d.size),
          (rng.integers(-1080, 1030, 64 * 65) + np.tile(i / 64, 64) + rng.uniform(-1e-3, 1e-3, 64 * 65)),
          rng.uniform(-8.0, 8.0, n // 4),
          rng.uniform(-340.0, 320.0, n // 4)]  # results beyond float64's range and subnormal ones
    return np.concatenate(xs), np.concatenate(ys)


def test_importing_the_engine_registers_the_twin():
    assert ref._compiled == (jit.log2_array, jit.power_array)


def test_the_physics_alone_keeps_the_numpy_path():
    code = ("import sys\nsys.modules['numba'] = None\n"
            "from uavsim.physics import channel, transcendental as t\n"
            "assert t._compiled is None\n"
            "print(float(channel.relay_rate(3.0, 5.0)).hex(), float(channel.path_gain(7.0, 10.0, 2.0)).hex())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == [float(jit.log2_array(np.array([1 + 15 / 9]))[0] / 2).hex(),
                   float(jit.power_array(np.array([70.0]), np.array([-2.0]))[0]).hex()]


def test_use_compiled_takes_both_or_neither():
    with pytest.raises(ValueError):
        ref.use_compiled(jit.log2_array)
    assert ref._compiled == (jit.log2_array, jit.power_array)


def test_the_public_functions_dispatch_to_the_twin_after_the_checks(monkeypatch):
    calls = []
    monkeypatch.setattr(ref, "_compiled", (lambda x: calls.append(x.shape) or jit.log2_array(x),
                                           lambda x, y: calls.append(y.shape) or jit.power_array(x, y)))
    assert ref.log2(np.array([[1.0, 4.0], [16.0, 0.25]])).tolist() == [[0.0, 2.0], [4.0, -2.0]]
    assert ref.power(np.array([1.0, 2.0, 4.0]), -2.0).tolist() == [1.0, 0.25, 0.0625]
    eight = ref.log2(8.0)
    assert eight.shape == () and eight == 3.0
    assert calls == [(4,), (3,), (1,)]
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError):
            ref.log2(bad)
        with pytest.raises(ValueError):
            ref.power(bad, 2.0)
    with pytest.raises(ValueError):
        ref.power(2.0, np.nan)
    assert len(calls) == 3


def test_log2_twin_equals_the_numpy_reference_bit_for_bit():
    x = log2_sample(np.random.default_rng(21), 200_000)
    assert x.size > 300_000
    assert np.array_equal(bits(jit.log2_array(x)), bits(ref.log2_dd(x)[0]))


def test_power_twin_equals_the_numpy_reference_bit_for_bit():
    x, y = power_sample(np.random.default_rng(21), 100_000)
    assert x.size > 300_000
    got, want = jit.power_array(x, y), numpy_power(x, y)
    assert np.isinf(want).any() and (want == 0).any() and ((want > 0) & (want < 2.0 ** -1022)).any()
    assert np.array_equal(bits(got), bits(want))


def test_public_functions_give_the_same_bits_on_both_paths(numpy_only):
    rng = np.random.default_rng(7)
    x = log2_sample(rng, 5_000).reshape(-1, 1)[:8000].reshape(4, -1)
    d, n = rng.uniform(1.0, 3000.0, (50, 50)), rng.choice(POWER_EXPONENTS, (50, 1))
    a, b = ref.log2(x), ref.power(d, n)
    ref.use_compiled(jit.log2_array, jit.power_array)
    assert np.array_equal(bits(ref.log2(x)), bits(a)) and np.array_equal(bits(ref.power(d, n)), bits(b))


def test_the_twin_is_correctly_rounded_on_channel_like_inputs():
    rng = np.random.default_rng(20)
    x = 1.0 + rng.uniform(0, 1e5, 20_000)
    d = rng.uniform(1.0, 2000.0, 20_000)
    assert jit.log2_array(x).tolist() == [mpfr_log2(v) for v in x]
    assert jit.power_array(d, np.full_like(d, -2.0)).tolist() == [mpfr_pow(v, -2.0) for v in d]


@settings(max_examples=examples(300), deadline=None)
@given(st.lists(st.one_of(positive, near_one, st.floats(min_value=TINY, max_value=2.0 ** -1022)),
                min_size=1, max_size=64))
def test_log2_twin_is_the_reference_and_mpfr(xs):
    x = np.array(xs)
    got = jit.log2_array(x)
    assert np.array_equal(bits(got), bits(ref.log2_dd(x)[0]))
    assert got.tolist() == [mpfr_log2(v) for v in xs]


@settings(max_examples=examples(300), deadline=None)
@given(st.lists(st.tuples(base, exponent), min_size=1, max_size=64))
def test_power_twin_is_the_reference_and_mpfr(pairs):
    x, y = np.array(pairs).T.copy()
    got = jit.power_array(x, y)
    assert np.array_equal(bits(got), bits(numpy_power(x, y)))
    assert got.tolist() == [mpfr_pow(a, b) for a, b in pairs]


@settings(max_examples=examples(300), deadline=None)
@given(st.lists(st.tuples(st.floats(min_value=TINY, max_value=1.7e308), st.floats(min_value=-2000.0, max_value=2000.0)),
                min_size=1, max_size=32))
def test_power_twin_is_the_reference_anywhere(pairs):
    # beyond float64's normal range too (inf, 0, subnormals): the same bits as numpy's path, whatever they are
    x, y = np.array(pairs).T.copy()
    assert np.array_equal(bits(jit.power_array(x, y)), bits(numpy_power(x, y)))


def test_no_fused_or_reordered_arithmetic_in_the_compiled_code():
    # Without fastmath numba's IR has no fast-math flags, so LLVM may not contract a*b+c into an FMA
    # nor reassociate; the machine code then has no FMA instruction either.
    # (numba inspects only code it compiled in this process, not code loaded from its cache: so fresh copies)
    fresh = [numba.njit(nogil=True)(d.py_func) for d in (jit.log2_array, jit.power_array)]
    fresh[0](np.array([3.0]))
    fresh[1](np.array([3.0]), np.array([-2.0]))
    flags = re.compile(r"\bf(?:add|sub|mul|div|neg)\s+(?:fast|contract|reassoc|nnan|ninf|nsz|arcp|afn)\b")
    dispatchers = [*fresh, jit.log2_dd, jit.exp2_dd, jit.series, *jit._ops.values()]
    arithmetic = 0
    for d in dispatchers:
        for ir in d.inspect_llvm().values():
            assert not flags.search(ir), d
            assert "llvm.fma" not in ir and "fmuladd" not in ir, d
            arithmetic += len(re.findall(r"= f(?:add|sub|mul|div) double", ir))
        for asm in d.inspect_asm().values():
            assert not re.search(r"\bv?f(?:n)?m(?:add|sub)\d", asm), d
    assert arithmetic > 100  # the check looked at the arithmetic itself
