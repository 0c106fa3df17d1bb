"""A reward strategy that counts how often its factory is called (``BUILT``), to check the engine builds
each strategy once per unit it runs, not again for labels or manifests."""

import numpy as np

import uavsim

BUILT: list = []


def _factory(params):
    BUILT.append(dict(params))
    return lambda rate, previous, moved: np.asarray(rate - previous, dtype=np.float64)


@uavsim.hookimpl
def uavsim_strategies():
    return [uavsim.Strategy("reward", "counted", _factory, "r(t) - r(t-1), its factory calls counted")]
