"""Finding plugins: the ``uavsim`` entry-point group and ``-p module``; never a scenario.

As in pytest, uavsim's own features are plugins on the hooks it offers to
others: the built-in strategies arrive through the entry-point group like any
third-party package. (The engine hands each episode's record to its results
itself; observers then see it through ``uavsim_episode_end``.)

Trust: code is imported only from the entry points installed in the
environment and from ``-p`` on the command line. A scenario's ``plugins`` key
only names modules that must already be registered (see
:func:`missing_plugins`). Every failure of a plugin (import, registration, a
registration hook) is a :class:`PluginError` naming where the plugin came from.

pluggy only calls what ``@hookimpl`` marks, and only checks a marked function
against the hooks when asked: after every plugin is registered, a marked
function that is no hook of uavsim is refused (``check_pending``, with the
nearest hook's name), and a ``uavsim_*`` function left unmarked is named in a
warning, since pluggy would silently never call it.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib
import importlib.metadata
import inspect
import sys
from pathlib import Path
from typing import Iterable

import pluggy

from uavsim.plugin import hookspec
from uavsim.plugin.errors import PluginError, PluginFault
from uavsim.plugin.protocol import EXTENSION_POINTS, DisasterModel, Policy, Strategy
from uavsim.plugin.registry import StrategyRegistry

CMDLINE = "<command line>"
ENTRY_POINTS = "<entry point>"


#: How each kind of factory is called (the protocol's contract), for the check at registration.
FACTORY_CALLS = {Strategy: ("params",), DisasterModel: ("params", "regions", "rng")}


def factory_problem(item) -> str | None:
    """What is wrong with ``item.factory`` for the protocol's call, or None (read from its signature, not run)."""
    f, call = item.factory, FACTORY_CALLS[type(item)]
    what = f"factory({', '.join(call)})"
    if not callable(f):
        return f"its factory is a {type(f).__name__}, not callable as {what}"
    if isinstance(item, Strategy) and isinstance(f, type) and not any("__call__" in vars(k) for k in f.__mro__ if k is not object):
        hint = (f"; offer {f.__name__}.strategy({item.name!r}) (a uavsim.MobilityAgent) or `lambda params: {f.__name__}`"
                if getattr(item, "point", None) == "mobility" else "")
        return (f"its factory is the class {f.__name__}, whose objects are not callable: the engine calls {what} "
                f"and then calls what it returns{hint}")
    try:
        sig = inspect.signature(f)
    except (TypeError, ValueError):  # a builtin without a signature: nothing to check
        return None
    try:
        sig.bind(*call)
    except TypeError:
        return f"its factory{sig} cannot be called as {what}"
    return None


def failure_text(exc: BaseException) -> str:
    """What a plugin did wrong, on one short line."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r})"
    if isinstance(exc, KeyboardInterrupt):
        return "raised KeyboardInterrupt"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:200] if text else ''}"


def make_plugin_manager(extra: Iterable[str] = (), entry_points: bool = True) -> pluggy.PluginManager:
    """A plugin manager with the hookspecs, entry-point plugins and the modules ``extra`` (``-p``)."""
    pm = pluggy.PluginManager(hookspec.PROJECT)
    pm.add_hookspecs(hookspec)
    pm.origins = {}  # plugin name -> (source, key) for messages
    if entry_points:
        for ep in _entry_points():
            if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
                continue
            origin = (ENTRY_POINTS, ep.name)
            try:
                plugin = ep.load()
            except BaseException as exc:  # a broken third-party package must not look like our bug
                raise PluginError(*origin, f"failed while importing {ep.value!r}: {failure_text(exc)}") from None
            _register(pm, plugin, ep.name, origin)
    for name in extra:
        load_module_plugin(pm, name)
    check_hooks(pm)
    return pm


def _register(pm: pluggy.PluginManager, plugin, name: str, origin: tuple[str, str]) -> None:
    try:
        pm.register(plugin, name=name)
    except pluggy.PluginValidationError as exc:  # pluggy's reasons span lines: all of them, on one
        reason = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise PluginError(*origin, f"cannot be registered: PluginValidationError: {reason}") from None
    except Exception as exc:
        raise PluginError(*origin, f"cannot be registered: {failure_text(exc)}") from None
    pm.origins[name] = origin
    for function in unmarked_hooks(pm, plugin):
        _warn_unmarked(pm, origin, function)


def hook_names(pm: pluggy.PluginManager) -> list[str]:
    """The hooks of uavsim (those with a specification), sorted."""
    return sorted(n for n, caller in vars(pm.hook).items() if not n.startswith("_") and caller.has_spec())


def nearest_hook(pm: pluggy.PluginManager, name: str, listing: bool = True) -> str:
    """`` (did you mean 'uavsim_X'?)`` for the hook closest to ``name``, else (``listing``) uavsim's hooks."""
    prefix = f"{hookspec.PROJECT}_"
    known = hook_names(pm)
    # Compared without the prefix every name shares, which would make any two names look alike.
    close = difflib.get_close_matches(name.removeprefix(prefix), [k.removeprefix(prefix) for k in known], 1, 0.6)
    if close:
        return f" (did you mean {prefix + close[0]!r}?)"
    point = difflib.get_close_matches(name.removeprefix(prefix), list(EXTENSION_POINTS), 1, 0.6)
    if point:
        return (f" (there is no hook per extension point: uavsim_strategies returns the {point[0]} strategies, "
                f"Strategy({point[0]!r}, name, factory, description))")
    return f" (uavsim's hooks: {', '.join(known)})" if listing else ""


def check_hooks(pm: pluggy.PluginManager) -> None:
    """pluggy's ``check_pending``: a ``@hookimpl`` function that is no hook of uavsim, refused in one line
    naming its plugin, the function and the nearest hook (pluggy's own message names neither clearly)."""
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        name = pm.get_name(exc.plugin) or repr(exc.plugin)
        origin = pm.origins.get(name, (ENTRY_POINTS, name))
        unknown = sorted(hook for hook, caller in vars(pm.hook).items()
                         if not hook.startswith("_") and not caller.has_spec()
                         and any(i.plugin is exc.plugin and not i.optionalhook for i in caller.get_hookimpls()))
        if not unknown:  # pluggy found something else: its own words, on one line
            reason = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
            raise PluginError(*origin, f"cannot be registered: PluginValidationError: {reason}") from None
        raise PluginError(*origin, f"{unknown[0]} is marked @hookimpl but is no hook of uavsim"
                                   f"{nearest_hook(pm, unknown[0])}") from None


def unmarked_hooks(pm: pluggy.PluginManager, plugin) -> list[str]:
    """The plugin's functions named ``uavsim_*`` without ``@hookimpl``: pluggy never calls them.

    Of a module, only the functions it defines (not those it imports)."""
    prefix = f"{hookspec.PROJECT}_"
    module = inspect.ismodule(plugin)
    out = []
    for attr in sorted(vars(plugin) if module else dir(plugin)):
        if not attr.startswith(prefix):
            continue
        value = inspect.getattr_static(plugin, attr, None) if not module else vars(plugin)[attr]
        if not inspect.isroutine(value) and not isinstance(value, (staticmethod, classmethod)):
            continue
        if module and getattr(value, "__module__", None) != plugin.__name__:
            continue
        if pm.parse_hookimpl_opts(plugin, attr) is None:
            out.append(attr)
    return out


_WARNED: set = set()  # (plugin, function) warned about in this process: a sweep opens many sessions


def _warn_unmarked(pm: pluggy.PluginManager, origin: tuple[str, str], function: str) -> None:
    if (origin, function) in _WARNED:
        return
    _WARNED.add((origin, function))
    if function in hook_names(pm):
        why = "mark it @uavsim.hookimpl for uavsim to call it"
    else:
        why = (f"it is no hook of uavsim either{nearest_hook(pm, function, listing=False)}; if it is a helper, "
               "rename it without the uavsim_ prefix")
    print(f"uavsim: warning: {origin[0]}: {origin[1]}: {function} is not marked @hookimpl, so it is never called: "
          f"{why}", file=sys.stderr)


@functools.lru_cache(maxsize=1)
def _entry_points() -> tuple:
    """The installed ``uavsim`` entry points, looked up once per process (the scan reads every package's metadata)."""
    return tuple(importlib.metadata.entry_points(group=hookspec.PROJECT))


def load_module_plugin(pm: pluggy.PluginManager, name: str) -> None:
    """Import the module ``name`` and register it (``-p name``); idempotent."""
    if pm.get_plugin(name) is not None or pm.is_blocked(name):
        return
    origin = (CMDLINE, f"-p {name}")
    try:
        module = _import_plugin(name)
    except ImportError as exc:
        raise PluginError(*origin, f"could not be imported: {exc}{_import_hint(name, exc)}") from None
    except BaseException as exc:  # the plugin's own code failed, exited or raised KeyboardInterrupt
        raise PluginError(*origin, f"failed while importing: {failure_text(exc)}") from None
    if pm.is_registered(module):
        return
    _register(pm, module, name, origin)


def _in_working_directory(name: str) -> bool:
    """Whether the top package or module of ``name`` is a file or folder of the working directory."""
    top = Path.cwd() / name.split(".")[0]
    return top.with_suffix(".py").is_file() or (top / "__init__.py").is_file()


def _import_plugin(name: str):
    """Import ``name`` as ``python -m`` would find it: the working directory first, then ``sys.path``.

    As pytest's rootdir does for ``-p``, a plugin file beside the user (``-p my_strategies`` run
    from its folder) is found without installing it or setting PYTHONPATH. Only the name given
    on the command line is imported: a scenario never names code to import.
    """
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        here = str(Path.cwd())
        if exc.name != name.split(".")[0] or not _in_working_directory(name) or here in sys.path:
            raise
        sys.path.insert(0, here)  # kept: the --jobs worker processes start with this sys.path too
        importlib.invalidate_caches()
        return importlib.import_module(name)


def _import_hint(name: str, exc: ImportError) -> str:
    if not isinstance(exc, ModuleNotFoundError) or exc.name != name.split(".")[0]:
        return ""
    return (f" (looked in the working directory {Path.cwd()} and on sys.path: run uavsim from the folder that "
            f"holds {name.split('.')[0]}.py, add that folder to PYTHONPATH, or pip install the plugin's package)")


def registered_modules(pm: pluggy.PluginManager) -> set[str]:
    """Names under which plugins are registered, and the modules they are."""
    out = set()
    for name, plugin in pm.list_name_plugin():
        out.add(name)
        module = getattr(plugin, "__name__", None)
        if isinstance(module, str):
            out.add(module)
    return out


def missing_plugins(pm: pluggy.PluginManager, wanted: Iterable[str]) -> list[str]:
    """The modules of ``wanted`` (a scenario's ``plugins``) that are not registered. Nothing is imported."""
    have = registered_modules(pm)
    return [name for name in wanted if name not in have]


def _call(pm, impl, hook: str, **kwargs):
    try:
        return impl.function(*[kwargs[a] for a in impl.argnames])
    except BaseException as exc:
        origin = pm.origins.get(impl.plugin_name, (ENTRY_POINTS, impl.plugin_name))
        raise PluginError(*origin, f"{hook} failed: {failure_text(exc)}") from None


def _offered(pm, hook, kind: type, add) -> None:
    """Hand each ``kind`` object that ``hook``'s implementations return to ``add``, with its plugin's name."""
    for impl in hook.get_hookimpls():
        origin = pm.origins.get(impl.plugin_name, (ENTRY_POINTS, impl.plugin_name))
        items = _call(pm, impl, hook.name) or []
        if not isinstance(items, (list, tuple)):
            raise PluginError(*origin, f"{hook.name} must return a list of {kind.__name__} objects")
        for item in items:
            if not isinstance(item, kind):
                raise PluginError(*origin, f"{hook.name} must return {kind.__name__} objects")
            problem = factory_problem(item) if type(item) in FACTORY_CALLS else None  # a Policy has no factory
            if problem:
                label = f"{item.point} strategy" if kind is Strategy else "disaster model"
                raise PluginFault(*origin, f"{label} {item.name!r}: {problem}")
            try:
                add(dataclasses.replace(item, plugin=impl.plugin_name))
            except ValueError as exc:
                raise PluginError(*origin, str(exc)) from None


def build_registry(pm: pluggy.PluginManager) -> StrategyRegistry:
    """Ask every plugin for its strategies, modes and parameters, remembering who offered what."""
    registry = StrategyRegistry()
    _offered(pm, pm.hook.uavsim_strategies, Strategy, registry.add)
    _offered(pm, pm.hook.uavsim_disaster_models, DisasterModel, registry.add_disaster)
    _offered(pm, pm.hook.uavsim_policies, Policy, registry.add_policy)
    for impl in pm.hook.uavsim_modes.get_hookimpls():
        origin = pm.origins.get(impl.plugin_name, (ENTRY_POINTS, impl.plugin_name))
        modes = _call(pm, impl, "uavsim_modes") or {}
        if not isinstance(modes, dict):
            raise PluginError(*origin, "uavsim_modes must return a dict {mode number: preset}")
        try:
            registry.add_modes(modes, impl.plugin_name)
        except (ValueError, TypeError) as exc:
            raise PluginError(*origin, str(exc)) from None
    for impl in pm.hook.uavsim_addparameters.get_hookimpls():
        before = set(registry.parameters.owners)
        try:
            impl.function(*[registry.parameters for _ in impl.argnames])
        except ValueError as exc:
            raise PluginError(*pm.origins.get(impl.plugin_name, (ENTRY_POINTS, impl.plugin_name)),
                              f"uavsim_addparameters: {exc}") from None
        except BaseException as exc:
            raise PluginError(*pm.origins.get(impl.plugin_name, (ENTRY_POINTS, impl.plugin_name)),
                              f"uavsim_addparameters failed: {failure_text(exc)}") from None
        for owner in set(registry.parameters.owners) - before:
            registry.parameters.plugin_of[owner] = impl.plugin_name
    return registry


@functools.lru_cache(maxsize=1)
def default_registry() -> StrategyRegistry:
    """The registry of the installed (entry-point) plugins, for scenarios resolved without a session."""
    return build_registry(make_plugin_manager())
