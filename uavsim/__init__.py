"""uavsim: simulate UAV networks that borrow spectrum from a primary network.

The engine knows time, world, physics, the emergency centre's orchestration,
metrics and scenarios; every strategy is a plugin. A plugin needs only the
names exported here, from :mod:`uavsim.plugin.protocol` (the hooks are in
:mod:`uavsim.plugin.hookspec`). Start with :func:`simulate` or :func:`compare`; :func:`run_sweep` runs a sweep on Dask
and :func:`load_sweep` reads its dataset.

The engine's entry points (:func:`simulate`, :func:`compare`, ...) are loaded
on first use, so that ``import uavsim.physics`` needs neither SimPy nor numba.
"""

from uavsim.plugin.errors import InvalidAction, ScenarioError, StrategyError, UsageError
from uavsim.plugin.errors import show  # a value for a one-line message, cut to 60 characters
from uavsim.scenario import schema as _schema
from uavsim.scenario.options import RunOptions
from uavsim.scenario.schema import uav_columns
from uavsim.io.untrusted import UntrustedFile, npz_headers, read_npz  # .npz files read with every size checked
from uavsim.plugin.protocol import (DOWN, EXTENSION_POINTS, LEFT, RIGHT, STAY, UP, AllocationWeights, DisasterModel,
                                    EpisodeRecord, Kernel, Key, Mobility, MobilityAgent, MobilityOptions, MobilitySpec,
                                    ParameterSet, Policy, Situation, SlotView, Strategy, hookimpl)
from uavsim.version import __version__


def load(scenario=None, registry=None) -> "_schema.Scenario":
    """Load and check a scenario: a TOML path, a dict, or ``None`` (the default scenario). The resolved scenario
    is a frozen object read by attribute (``s.world.grid``); ``s.to_dict()`` is the plain dict.

    ``registry`` holds the plugins' parameter declarations; ``None`` discovers the installed
    plugins (entry-point group ``uavsim``) once and uses theirs.
    """
    if registry is None:
        from uavsim.plugin.manager import default_registry
        registry = default_registry()
    return _schema.load(scenario, registry=registry)


#: Another name for :func:`load`.
load_scenario = load
_API = ("compare", "manifest", "open_session", "run_into", "simulate")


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
    "DOWN", "EXTENSION_POINTS", "LEFT", "RIGHT", "STAY", "UP", "AllocationWeights", "DisasterModel", "EpisodeRecord", "InvalidAction",
    "Kernel", "Key", "Mobility", "MobilityAgent", "MobilityOptions", "MobilitySpec", "ParameterSet", "Policy", "RunOptions",
    "ScenarioError", "Situation", "SlotView", "Strategy", "StrategyError", "UntrustedFile", "UsageError", "compare", "hookimpl", "load",
    "load_scenario", "load_sweep", "manifest", "npz_headers", "open_session", "read_npz", "run_into", "run_sweep",
    "show", "simulate", "uav_columns", "__version__",
]
