"""A third-party reward compiled with numba, which the engine fuses into its slot kernel.

The reward of a slot is ``scale * (r(t) - r(t-1))``: positive when the UAV's
rate rose, whether it moved or not. ``scale`` comes from the scenario's
``[plugin.rate-difference]`` table. The factory returns a ``uavsim.Kernel``
of a module-level ``numba.njit`` function: that declaration lets the engine
compile it into one call with the rest of the slot (see ``uavsim.engine.fusion``);
any other callable of the same signature works too, on the slower unfused path.
"""

import numba
import numpy as np

import uavsim


@numba.njit(cache=True)
def rate_difference_kernel(scale, rate, previous, moved):
    out = np.empty(rate.shape)
    for i in range(rate.shape[0]):
        for n in range(rate.shape[1]):
            out[i, n] = scale * (rate[i, n] - previous[i, n])
    return out


def rate_difference_numpy(scale: float):
    """The same reward in plain numpy: no compiler needed, on the unfused path."""
    return lambda rate, previous, moved: scale * (rate - previous)


@uavsim.hookimpl
def uavsim_strategies():
    return [
        uavsim.Strategy("reward", "rate-difference",
                        lambda params: uavsim.Kernel(rate_difference_kernel, (float(params["scale"]),)),
                        "scale * (r(t) - r(t-1)), moved or not"),
        uavsim.Strategy("reward", "rate-difference-numpy",
                        lambda params: rate_difference_numpy(float(params["scale"])),
                        "rate-difference written with numpy (unfused)"),
    ]


@uavsim.hookimpl
def uavsim_addparameters(parameters):
    # Declared keys are checked by `uavsim validate` like the core ones; undeclared ones are refused.
    for owner in ("rate-difference", "rate-difference-numpy"):
        parameters.add(owner, "scale", "float", 1.0, "reward per unit of rate change", low=-1e6, high=1e6,
                       interval=True)
