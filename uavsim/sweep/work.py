"""What a Dask worker executes: one unit of work, and the check of its environment.

A task carries only plain data (the resolved scenario, the mode's label, the
runs, the plugin modules): the worker loads the plugins once per process
(:func:`_session`) and simulates the unit with :func:`uavsim.api.simulate_unit`,
the function ``uavsim run`` uses, so a unit's rows are exactly those of
``uavsim run`` for its runs.
"""

from __future__ import annotations

import hashlib
import inspect
import time

from uavsim.api import Session, Unit, open_session, simulate_unit
from uavsim.io.provenance import provenance
from uavsim.version import __version__

_SESSIONS: dict[tuple, Session] = {}  # per worker process: the plugins loaded, by the -p modules


def _session(plugins: tuple[str, ...]) -> Session:
    if plugins not in _SESSIONS:
        _SESSIONS[plugins] = open_session(None, plugins=list(plugins))
    return _SESSIONS[plugins]


def run_unit(task: dict):
    """Simulate one unit; return ``(payload, seconds)``, the payload as :func:`simulate_unit` gives it.

    ``task["rows_only"]``: only the episode rows (a sweep writes nothing else).
    """
    t0 = time.perf_counter()
    loaded = _session(tuple(task["plugins"]))
    # A fresh first-allocation cache per unit: it is keyed by the mode's label, which fixes the strategies'
    # parameters only within one point of a sweep.
    sess = Session(task["scenario"], task["source"], loaded.pm, loaded.registry, list(task["plugins"]))
    # As in the command's process, every plugin sees the resolved scenario before the runs (the command
    # checked it there already, so nothing is refused here).
    loaded.pm.hook.uavsim_configure(scenario=task["scenario"], source=task["source"])
    payload = simulate_unit(sess, Unit(task["label"], task["scenario"], tuple(task["runs"])))
    if task.get("rows_only"):
        payload = (payload[0], [], [], [])
    return payload, time.perf_counter() - t0


def environment(plugins: list[str]) -> dict:
    """This process's uavsim version, provenance and plugins (name and SHA-256 of each plugin's source), or why not."""
    try:
        sess = _session(tuple(plugins))
    except Exception as exc:  # a -p module that does not import here: reported, not raised on the worker
        return {"uavsim": __version__, "provenance": provenance(),
                "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"}
    out = {}
    for name, plugin in sorted(sess.pm.list_name_plugin(), key=lambda kv: kv[0]):
        try:
            source = inspect.getsource(plugin if inspect.ismodule(plugin) else type(plugin))
        except (OSError, TypeError):
            source = type(plugin).__qualname__
        out[name] = hashlib.sha256(source.encode("utf-8")).hexdigest()[:16]
    return {"uavsim": __version__, "provenance": provenance(), "plugins": out}
