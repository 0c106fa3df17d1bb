"""How numbers are written for people: significant digits, thousands separated (the report, the table of means)."""

from __future__ import annotations

import numpy as np


def f(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, thousands separated."""
    x = float(x)
    if x == 0 or not np.isfinite(x):
        return f"{x:g}"
    decimals = max(0, digits - 1 - int(np.floor(np.log10(abs(x)))))
    return f"{x:,.{decimals}f}"
