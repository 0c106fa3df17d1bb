"""A third-party strategy plugin: greedy sensing allocation, and a mode that uses it.

Register it with ``uavsim run -p greedy_allocation`` (with this folder on
``PYTHONPATH``) or through an entry point in the ``uavsim`` group of your own
package. It is the README's plugin example, and the tests run it.
"""

import numpy as np

import uavsim


def greedy(sit, uavs, regions, weight):
    """Repeatedly give the pair (UAV, region) of largest weight; ties to the lower indices."""
    w = np.array(weight, dtype=float)
    out = [None] * len(uavs)
    for _ in range(len(uavs)):
        i, j = np.unravel_index(np.argmax(w), w.shape)
        out[i] = int(regions[j])
        w[i, :] = -np.inf
        w[:, j] = -np.inf
    return out


@uavsim.hookimpl
def uavsim_strategies():
    return [uavsim.Strategy("sensing_allocation", "greedy", lambda params: greedy,
                            "largest residual energy first, one pair at a time")]


@uavsim.hookimpl
def uavsim_modes():
    return {10: {"primary_region": "nearest-receiver", "sensing_regions": "priority",
                 "relay": "max-residual-energy", "sensing_allocation": "greedy",
                 "mobility": "q-learning", "reward": "rate-change"}}
