"""Rewards (eq:reward), compiled over lanes and UAVs."""

from __future__ import annotations

import numba
import numpy as np

from uavsim import Kernel, Strategy, hookimpl

#: Rates closer than this, relatively, count as equal (docs/model.md#reward).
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
    """The paper's three cases, completed (docs/model.md#reward).

    moved and ``r(t) > r(t-1)``: ``beta1``; moved otherwise (equal within
    1e-12 relative, or lower): ``beta3``; stayed: ``beta2``.
    """
    # A declared kernel (uavsim.Kernel), so that the engine fuses it with the slot.
    return Kernel(rate_change_kernel, (float(beta1), float(beta2), float(beta3), RELATIVE_TOLERANCE))


@numba.njit(cache=True, nogil=True)
def throughput_kernel(move_cost, rate, previous, moved):
    out = np.empty(rate.shape)
    lanes, uavs = rate.shape
    for i in range(lanes):
        for n in range(uavs):
            out[i, n] = rate[i, n] - move_cost if moved[i, n] else rate[i, n]
    return out


def throughput(move_cost: float):
    """The score as the reward (docs/model.md#reward): ``r(t)``, less ``move_cost`` in a slot the UAV moved.

    Summed over an episode it is the UAV's ``throughput`` (docs/model.md#metrics) less ``move_cost`` times
    its ``moves``: with ``move_cost = 0`` the return a learner maximises is the score ``compare`` prints.
    """
    return Kernel(throughput_kernel, (float(move_cost),))


#: Rewards stay small enough that a run's sum, and Q-values up to beta / (1 - gamma), are finite and exact.
MAX_REWARD = 1e6


# -- best-so-far: the authors' code (gain_util_jain.reward_val_single) ------------------------------------------------

#: The cases of ``best-so-far`` and the authors' constants: (key, default, when).
BEST_SO_FAR_CASES = (
    ("moved_above", 10.0, "moved and r(t) above the best rate so far in the episode"),
    ("stayed_equal", 2.0, "stayed and r(t) equal to the best so far"),
    ("moved_equal", 4.0, "moved and r(t) equal to the best so far"),
    ("stayed_below", -0.2, "stayed and r(t) below the best so far"),
    ("moved_below", -0.5, "moved and r(t) below the best so far"),
    # The authors' code has no case for it (the reward stays 0); it only happens in an episode's
    # first slot, where the best so far is 0 (their max over no slots is a vector of zeros).
    ("stayed_above", 0.0, "stayed and r(t) above the best so far (in the authors' code: an episode's first slot only)"),
)


@numba.njit(cache=True, nogil=True)
def best_so_far_kernel(moved_above, stayed_equal, moved_equal, stayed_below, moved_below, stayed_above, tol, best,
                       rate, previous, moved):
    """The authors' reward: ``r(t)`` against ``best``, the highest rate of this episode's earlier slots
    (0 before the first), and whether the UAV moved; then ``best <- max(best, r(t))``.

    Equal means within ``tol`` relative, as in :func:`rate_change_kernel`.
    ``previous`` (``r(t-1)``) is not used: the comparison is with the best so far.
    """
    out = np.empty(rate.shape)
    lanes, uavs = rate.shape
    for i in range(lanes):
        for n in range(uavs):
            r, b = rate[i, n], best[i, n]
            margin = tol * max(abs(r), abs(b))
            if r - b > margin:
                out[i, n] = moved_above if moved[i, n] else stayed_above
            elif b - r > margin:
                out[i, n] = moved_below if moved[i, n] else stayed_below
            else:
                out[i, n] = moved_equal if moved[i, n] else stayed_equal
            if r > b:
                best[i, n] = r
    return out


class BestSoFar:
    """A reward with memory through an episode (uavsim.plugin.protocol, ``reward``): the best rate so far.

    ``begin_episode(lanes, uavs)`` returns the episode's reward, a :class:`uavsim.Kernel` binding a
    fresh ``best`` array of zeros, so the fused slot end updates it in place.
    """

    def __init__(self, constants) -> None:
        self.constants = tuple(float(c) for c in constants)

    def begin_episode(self, lanes: int, uavs: int) -> Kernel:
        return Kernel(best_so_far_kernel, self.constants + (RELATIVE_TOLERANCE, np.zeros((lanes, uavs))))


@hookimpl
def uavsim_addparameters(parameters):
    for name, default, doc in (("beta1", 1.0, "reward: moved and the rate rose (eq:reward)"),
                               ("beta2", 0.0, "reward: stayed (eq:reward)"),
                               ("beta3", -1.0, "reward: moved and the rate did not rise (eq:reward)")):
        parameters.add("rate-change", name, "float", default, doc, low=-MAX_REWARD, high=MAX_REWARD, interval=True,
                       shared="learning")
    parameters.add("throughput", "move_cost", "float", 0.0,
                   "reward: subtracted from r(t) in a slot the UAV moved (in bit/s/Hz; 0: the reward is the rate)",
                   low=0.0, high=MAX_REWARD, interval=True)
    for name, default, doc in BEST_SO_FAR_CASES:
        parameters.add("best-so-far", name, "float", default, "reward: " + doc, low=-MAX_REWARD, high=MAX_REWARD,
                       interval=True)


@hookimpl
def uavsim_strategies():
    return [Strategy("reward", "rate-change", lambda p: rate_change(p["beta1"], p["beta2"], p["beta3"]),
                     "beta1 for a move that raised the rate, beta3 for other moves, beta2 for staying"),
            Strategy("reward", "best-so-far", lambda p: BestSoFar(p[name] for name, _, _ in BEST_SO_FAR_CASES),
                     "the authors' code: r(t) against the best rate so far in the episode and whether the UAV "
                     "moved (10, 2, 4, -0.2, -0.5)"),
            Strategy("reward", "throughput", lambda p: throughput(p["move_cost"]),
                     "the rate r(t), less move_cost for a move: an episode's return is its throughput score")]
