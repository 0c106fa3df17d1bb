"""uavsim: simulate UAV networks that borrow spectrum from a primary network.

The engine knows time, world, physics, the emergency centre's orchestration,
metrics and scenarios; every strategy is a plugin. A plugin needs only the
names exported here, from :mod:`uavsim.protocol` (the hooks are in
:mod:`uavsim.hookspec`). Start with :func:`simulate` or :func:`compare`; :func:`run_sweep` runs a sweep on Dask
and :func:`load_sweep` reads its dataset.

The engine's entry points (:func:`simulate`, :func:`compare`, ...) are loaded
on first use, so that ``import uavsim.physics`` needs neither SimPy nor numba.
"""

from uavsim.io.params import show  # a value for a one-line message, cut to 60 characters
from uavsim.io.scenario import load, uav_columns
from uavsim.protocol import (DOWN, EXTENSION_POINTS, LEFT, RIGHT, STAY, UP, DisasterModel, EpisodeRecord, Kernel, Key,
                             Mobility, MobilityOptions, MobilitySpec, ParameterSet, Policy, ScenarioError, Situation,
                             SlotView, Strategy, hookimpl)
from uavsim.version import __version__

load_scenario = load
_API = ("compare", "manifest", "open_session", "simulate")


def __getattr__(name: str):
    # PEP 562: the engine (SimPy, numba) is imported when an entry point is first asked for.
    if name in _API:
        from uavsim import api
        return getattr(api, name)
    if name == "load_sweep":
        from uavsim.io.dataset import load_sweep
        return load_sweep
    if name == "run_sweep":
        from uavsim.sweep.runner import sweep
        return sweep
    raise AttributeError(f"module 'uavsim' has no attribute {name!r}")


__all__ = [
    "DOWN", "EXTENSION_POINTS", "LEFT", "RIGHT", "STAY", "UP", "DisasterModel", "EpisodeRecord", "Kernel", "Key",
    "Mobility", "MobilityOptions", "MobilitySpec", "ParameterSet", "Policy", "ScenarioError", "Situation", "SlotView",
    "Strategy", "compare", "hookimpl", "load", "load_scenario", "load_sweep", "manifest", "open_session", "run_sweep",
    "show", "simulate", "uav_columns", "__version__",
]
