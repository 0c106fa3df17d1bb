"""uavsim: simulate UAV networks that borrow spectrum from a primary network.

The engine (this package) knows time, world, physics, the emergency centre's
orchestration, metrics and scenarios; every strategy is a plugin (see
:mod:`uavsim.hookspec`). Start with :func:`simulate` or :func:`compare`.
"""

from uavsim.version import __version__  # noqa: E402

from uavsim.api import compare, manifest, open_session, simulate  # noqa: E402
from uavsim.hookspec import hookimpl  # noqa: E402
from uavsim.io.params import Key, ParameterSet  # noqa: E402
from uavsim.registry import EXTENSION_POINTS, DisasterModel, Situation, Strategy  # noqa: E402
from uavsim.io.scenario import ScenarioError, load  # noqa: E402

load_scenario = load

__all__ = [
    "EXTENSION_POINTS", "DisasterModel", "Key", "ParameterSet", "ScenarioError", "Situation", "Strategy", "compare", "hookimpl", "load",
    "load_scenario", "manifest", "open_session", "simulate", "__version__",
]
