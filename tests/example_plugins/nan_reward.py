"""A buggy reward that returns nan: the engine must stop with exit 1 and write nothing of it."""
import numpy as np

import uavsim


@uavsim.hookimpl
def uavsim_strategies():
    return [uavsim.Strategy("reward", "nan-reward", lambda params: lambda rate, previous, moved: np.full(rate.shape, np.nan),
                            "a bug: every reward is nan")]
