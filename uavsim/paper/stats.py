"""Small statistics and number formatting of the paper layer (report, sensitivity).

Per-run values are the samples: a mean over runs with a Student-t 95%
interval, and first-k against last-k episodes paired by run.
"""

from __future__ import annotations

import numpy as np

from uavsim.viz.figures import mean_band
from uavsim.viz.numbers import f  # noqa: F401  (the number format of the paper's report, shared with viz)


def ci(v, level: float = 0.95) -> tuple[float, float]:
    """Mean of per-run values and the half-width of its Student-t interval at ``level`` (0 with one run)."""
    m, h = mean_band(np.asarray(v, dtype=float).reshape(-1, 1), level)
    return float(m[0]), float(h[0])


def window(E: int, k: int) -> int:
    return max(1, min(k, E // 2))


def change(v: np.ndarray, k: int = 3) -> dict:
    """First-k vs last-k episodes of ``v`` ``(runs, episodes)``: means and the paired change with its CI."""
    k = window(v.shape[1], k)
    first, last = v[:, :k].mean(axis=1), v[:, -k:].mean(axis=1)
    d, h = ci(last - first)
    return {"k": k, "first": float(first.mean()), "last": float(last.mean()), "diff": d, "half": h,
            "up": d - h > 0 and d != 0, "down": d + h < 0 and d != 0}


def direction(c: dict) -> str:
    return "rises" if c["up"] else "falls" if c["down"] else "no significant change"


def pm(c: dict, digits=3, scale=1.0) -> str:
    return f"{f(c['diff'] * scale, digits)} ± {f(c['half'] * scale, 2)}"


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float, bool]:
    """``b - a`` of per-run values: mean, 95% half-width, and whether the interval excludes 0."""
    d, h = ci(b - a)
    return d, h, abs(d) > h and d != 0
