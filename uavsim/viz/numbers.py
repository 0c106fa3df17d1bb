"""How numbers are written for people: significant digits, thousands separated (the report, the table of means)."""

from __future__ import annotations

from decimal import Decimal

import numpy as np


def f(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, thousands separated."""
    x = float(x)
    if x == 0 or not np.isfinite(x):
        return f"{x:g}"
    # The exact decimal exponent of x, not floor(log10 |x|): numpy's log10 is CPU-dispatched, and at a power
    # of ten one ulp below would print a digit more on one machine than on another.
    decimals = max(0, digits - 1 - Decimal(abs(x)).adjusted())
    return f"{x:,.{decimals}f}"
