"""Old import paths of the modules that moved into folders by concern (0.2), kept for one release.

``import uavsim.protocol`` still works and warns with a :class:`DeprecationWarning` naming the new
path; the module it gives forwards every attribute to the new module. Nothing in uavsim or its
plugins imports an old path.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: old module -> new module
MOVED = {
    "uavsim.protocol": "uavsim.plugin.protocol",
    "uavsim.hookspec": "uavsim.plugin.hookspec",
    "uavsim.registry": "uavsim.plugin.registry",
    "uavsim.pluginmanager": "uavsim.plugin.manager",
    "uavsim.io.params": "uavsim.plugin.params",
    "uavsim.io.scenario": "uavsim.scenario.schema",
    "uavsim.budget": "uavsim.scenario.budget",
    "uavsim.slotkernels": "uavsim.engine.slotkernels",
    "uavsim.slotrunner": "uavsim.engine.slotrunner",
    "uavsim.fusion": "uavsim.engine.fusion",
    "uavsim.lanestate": "uavsim.engine.lanestate",
    "uavsim.channelmaps": "uavsim.engine.channelmaps",
    "uavsim.emergency_centre": "uavsim.engine.emergency_centre",
    "uavsim.events": "uavsim.engine.events",
    "uavsim.metrics": "uavsim.engine.metrics",
    "uavsim.interrupt": "uavsim.engine.interrupt",
    "uavsim.stepping": "uavsim.engine.stepping",
    "uavsim.trace": "uavsim.record.trace",
    "uavsim.positions": "uavsim.record.positions",
    "uavsim.figures": "uavsim.viz.figures",
    "uavsim.style": "uavsim.viz.style",
    "uavsim.redraw": "uavsim.viz.redraw",
    "uavsim.animate": "uavsim.viz.animate",
}


class _OldPath(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old path and loads a module that forwards to the new one."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return None  # a fresh module object; the new module keeps its own identity

    def exec_module(self, module):
        new = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} moved to {new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        target = importlib.import_module(new)
        module.__dict__.update({k: v for k, v in vars(target).items() if not k.startswith("__")})
        module.__getattr__ = lambda name: getattr(target, name)
        module.__doc__ = f"Moved to :mod:`{new}`."


def install() -> None:
    if not any(isinstance(f, _OldPath) for f in sys.meta_path):
        sys.meta_path.append(_OldPath())
