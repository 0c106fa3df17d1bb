"""Rewards (eq:reward), compiled over lanes and UAVs."""

from __future__ import annotations

import numba
import numpy as np

from uavsim import Kernel, Strategy, hookimpl

#: Rates closer than this, relatively, count as equal (SPEC 5).
RELATIVE_TOLERANCE = 1e-12


@numba.njit(cache=True, nogil=True)
def rate_change_kernel(beta1, beta2, beta3, tol, rate, previous, moved):
    out = np.empty(rate.shape)
    lanes, uavs = rate.shape
    for i in range(lanes):
        for n in range(uavs):
            if not moved[i, n]:
                out[i, n] = beta2
            elif rate[i, n] - previous[i, n] > tol * max(abs(rate[i, n]), abs(previous[i, n])):
                out[i, n] = beta1
            else:
                out[i, n] = beta3
    return out


def rate_change(beta1: float, beta2: float, beta3: float):
    """The paper's three cases, completed (SPEC 5).

    moved and ``r(t) > r(t-1)``: ``beta1``; moved otherwise (equal within
    1e-12 relative, or lower): ``beta3``; stayed: ``beta2``.
    """
    # A declared kernel (uavsim.Kernel), so that the engine fuses it with the slot.
    return Kernel(rate_change_kernel, (float(beta1), float(beta2), float(beta3), RELATIVE_TOLERANCE))


#: Rewards stay small enough that a run's sum, and Q-values up to beta / (1 - gamma), are finite and exact.
MAX_REWARD = 1e6


@hookimpl
def uavsim_addparameters(parameters):
    for name, default, doc in (("beta1", 1.0, "reward: moved and the rate rose (eq:reward)"),
                               ("beta2", 0.0, "reward: stayed (eq:reward)"),
                               ("beta3", -1.0, "reward: moved and the rate did not rise (eq:reward)")):
        parameters.add("rate-change", name, "float", default, doc, low=-MAX_REWARD, high=MAX_REWARD, interval=True,
                       shared="learning")


@hookimpl
def uavsim_strategies():
    return [Strategy("reward", "rate-change", lambda p: rate_change(p["beta1"], p["beta2"], p["beta3"]),
                     "beta1 for a move that raised the rate, beta3 for other moves, beta2 for staying")]
