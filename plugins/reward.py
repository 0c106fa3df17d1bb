"""Rewards (eq:reward), vectorised over lanes and UAVs."""

from __future__ import annotations

import numpy as np

from uavsim import Strategy, hookimpl

#: Rates closer than this, relatively, count as equal (SPEC 5).
RELATIVE_TOLERANCE = 1e-12


def rate_change(beta1: float, beta2: float, beta3: float):
    """The paper's three cases, completed (SPEC 5).

    moved and ``r(t) > r(t-1)``: ``beta1``; moved otherwise: ``beta3``;
    stayed: ``beta2``.
    """

    def reward(rate, previous, moved):
        scale = np.maximum(np.abs(rate), np.abs(previous))
        rose = rate - previous > RELATIVE_TOLERANCE * scale
        return np.where(moved, np.where(rose, beta1, beta3), beta2)

    return reward


@hookimpl
def uavsim_strategies():
    return [Strategy("reward", "rate-change", lambda p: rate_change(p["beta1"], p["beta2"], p["beta3"]),
                     "beta1 for a move that raised the rate, beta3 for other moves, beta2 for staying")]
