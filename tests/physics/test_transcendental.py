"""log2 and power of uavsim.physics.transcendental: correctly rounded, so the same bits on every machine.

The reference is MPFR (through gmpy2) at float64 precision: the correctly
rounded value is unique, so a function that equals it gives the same bits as
on any other machine, CPU or C library.
"""

from __future__ import annotations

import math

import gmpy2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples
from uavsim.physics.transcendental import log2, power

F64 = gmpy2.context(precision=53, emin=-1073, emax=1024, subnormalize=True)


def mpfr_log2(x: float) -> float:
    return float(F64.log2(x))


def mpfr_pow(x: float, y: float) -> float:
    return float(F64.pow(x, y))


positive = st.floats(min_value=5e-300, max_value=1e300, allow_nan=False, allow_infinity=False)
# the channel's inputs: 1 + an SNR (log2), distances in metres (power), path-loss exponents
near_one = st.floats(min_value=1.0, max_value=1e7)
base = st.floats(min_value=1e-3, max_value=1e5)
exponent = st.one_of(st.sampled_from([-2.0, -3.0, -4.0, -2.5, -3.5, 0.5, 2.0, -1.0]),
                     st.floats(min_value=-8.0, max_value=8.0))


def test_hand_values():
    # powers of two are exact: log2(2^k) = k
    assert log2(8.0) == 3.0 and log2(1.0) == 0.0 and log2(0.5) == -1.0 and log2(2.0 ** -1000) == -1000.0
    # 4^-2 = 1/16 and 2^10 = 1024 exactly; 10^-2 is the double nearest 0.01
    assert power(4.0, -2.0) == 0.0625 and power(2.0, 10.0) == 1024.0 and power(10.0, -2.0) == 0.01
    # x^0 = 1, x^1 = x; 9^0.5 = 3; 2^0.5 is the double nearest sqrt(2) (sqrt is correctly rounded)
    assert power(7.3, 0.0) == 1.0 and power(7.3, 1.0) == 7.3 and power(9.0, 0.5) == 3.0
    assert power(2.0, 0.5) == math.sqrt(2.0)
    # shapes: elementwise and broadcast like numpy
    assert log2(np.array([[1.0, 4.0], [16.0, 0.25]])).tolist() == [[0.0, 2.0], [4.0, -2.0]]
    assert power(np.array([1.0, 2.0, 4.0]), -2.0).tolist() == [1.0, 0.25, 0.0625]


@pytest.mark.parametrize("bad", [0.0, -1.0, np.inf, np.nan, [2.0, 0.0]])
def test_refuses_outside_the_domain(bad):
    with pytest.raises(ValueError):
        log2(bad)
    with pytest.raises(ValueError):
        power(bad, 2.0)


def test_refuses_a_nonfinite_exponent():
    with pytest.raises(ValueError):
        power(2.0, np.inf)


@settings(max_examples=examples(150), deadline=None)
@given(st.lists(st.one_of(positive, near_one), min_size=1, max_size=64))
def test_log2_is_correctly_rounded(xs):
    assert log2(np.array(xs)).tolist() == [mpfr_log2(x) for x in xs]


@settings(max_examples=examples(150), deadline=None)
@given(st.lists(st.tuples(base, exponent), min_size=1, max_size=64))
def test_power_is_correctly_rounded(pairs):
    x, y = np.array(pairs).T
    assert power(x, y).tolist() == [mpfr_pow(a, b) for a, b in pairs]


def test_many_channel_like_inputs_are_correctly_rounded():
    # A fixed sample the size of a few rate maps, where numpy's own log2 and power are off now and then.
    rng = np.random.default_rng(20)
    x = 1.0 + rng.uniform(0, 1e5, 20_000)
    d = rng.uniform(1.0, 2000.0, 20_000)
    assert log2(x).tolist() == [mpfr_log2(v) for v in x]
    assert power(d, -2.0).tolist() == [mpfr_pow(v, -2.0) for v in d]


def test_plain_numpy_no_compiler():
    # The physics layer is pure numpy: the double-double arithmetic is numpy's + - * /, one ufunc per
    # operation, so no compiler can fuse a multiply and an add (tests/plugin/test_protocol.py imports the
    # physics with numba blocked).
    import sys

    from uavsim.physics import transcendental as t

    assert "numba" not in {m.split(".")[0] for m in vars(t) if not m.startswith("_")}
    assert all(getattr(v, "__module__", "") != "numba" for v in vars(t).values())
    assert "numba" not in t.__doc__ or "free of numba" in t.__doc__
    assert sys.modules["uavsim.physics.transcendental"] is t
