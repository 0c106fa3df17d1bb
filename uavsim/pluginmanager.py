"""Finding plugins: the ``uavsim`` entry-point group, ``-p module`` and scenarios.

As in pytest, uavsim's own features are plugins on the hooks it offers to
others: the built-in strategies arrive through the entry-point group like any
third-party package, and the per-episode metrics collector is an internal
plugin registered here.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.metadata
from typing import Iterable

import pluggy

from . import hookspec, metrics
from .registry import DisasterModel, Strategy, StrategyRegistry


class PluginError(Exception):
    """A plugin could not be loaded or offers something inconsistent."""


def make_plugin_manager(extra: Iterable[str] = (), entry_points: bool = True) -> pluggy.PluginManager:
    """A plugin manager with the hookspecs, entry-point plugins and the modules ``extra``."""
    pm = pluggy.PluginManager(hookspec.PROJECT)
    pm.add_hookspecs(hookspec)
    pm.register(metrics, name="uavsim.metrics")
    if entry_points:
        try:
            for ep in _entry_points():
                if pm.get_plugin(ep.name) is None and not pm.is_blocked(ep.name):
                    pm.register(ep.load(), name=ep.name)
        except Exception as exc:  # a broken third-party package must not look like our bug
            raise PluginError(f"loading entry-point plugins of group 'uavsim' failed: {exc}") from exc
    for name in extra:
        load_module_plugin(pm, name)
    return pm


@functools.lru_cache(maxsize=1)
def _entry_points() -> tuple:
    """The installed ``uavsim`` entry points, looked up once per process (the scan reads every package's metadata)."""
    return tuple(importlib.metadata.entry_points(group=hookspec.PROJECT))


def load_module_plugin(pm: pluggy.PluginManager, name: str) -> None:
    """Import the module ``name`` and register it (``-p name``); idempotent."""
    if pm.get_plugin(name) is not None or pm.is_blocked(name):
        return
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        raise PluginError(f"plugin {name!r} could not be imported: {exc}") from exc
    except Exception as exc:  # the plugin's own code failed: say so on one line
        raise PluginError(f"plugin {name!r} failed while importing: {type(exc).__name__}: {exc}") from exc
    if pm.is_registered(module):
        return
    pm.register(module, name=name)


def _offered(hook, kind: type, add) -> None:
    """Hand each ``kind`` object that ``hook``'s implementations return to ``add``, with its plugin's name."""
    for impl in hook.get_hookimpls():
        for item in impl.function() or []:
            if not isinstance(item, kind):
                raise PluginError(f"plugin {impl.plugin_name!r}: {hook.name} must return {kind.__name__} objects")
            try:
                add(dataclasses.replace(item, plugin=impl.plugin_name))
            except ValueError as exc:
                raise PluginError(str(exc)) from None


def build_registry(pm: pluggy.PluginManager) -> StrategyRegistry:
    """Ask every plugin for its strategies and modes, remembering who offered what."""
    registry = StrategyRegistry()
    _offered(pm.hook.uavsim_strategies, Strategy, registry.add)
    _offered(pm.hook.uavsim_disaster_models, DisasterModel, registry.add_disaster)
    for impl in pm.hook.uavsim_modes.get_hookimpls():
        try:
            registry.add_modes(impl.function() or {}, impl.plugin_name)
        except ValueError as exc:
            raise PluginError(str(exc)) from None
    return registry
