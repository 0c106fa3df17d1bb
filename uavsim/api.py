"""The Python API: everything the command line does, as functions.

>>> import uavsim
>>> res = uavsim.simulate(None, mode=0, runs=2, episodes=3, steps=50)
>>> res.column("throughput").shape
(2, 3, 5)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

from . import __version__
from .engine import Batch, build_world, choose, run_batch
from .pluginmanager import build_registry, make_plugin_manager
from .results import Results
from .scenario import apply_overrides, load, nest, deep_update


@dataclass
class Session:
    """A resolved scenario with the plugins it runs with."""

    scenario: dict
    source: str
    pm: object
    registry: object
    plugins: list[str] = field(default_factory=list)


def overrides_from(runs=None, episodes=None, steps=None, grid=None, regions=None, uavs=None, seed=None,
                   mode=None, sets: dict | None = None) -> dict:
    """The nested override dict of the common options (``None`` leaves a key alone)."""
    out: dict = {}
    for key, value in (("runs", runs), ("episodes", episodes), ("steps", steps), ("world.grid", grid),
                       ("world.regions", regions), ("uav.count", uavs), ("seed", seed), ("mode", mode)):
        if value is not None:
            deep_update(out, nest(key, value))
    for key, value in (sets or {}).items():
        deep_update(out, nest(key, value))
    return out


def open_session(scenario=None, overrides: dict | None = None, plugins: Iterable[str] = (),
                 source: str | None = None) -> Session:
    """Load the scenario, apply overrides, load plugins and let them check the scenario."""
    s = load(scenario)
    src = source or (str(scenario) if scenario is not None and not isinstance(scenario, dict)
                     else "<default scenario>" if scenario is None else "<dict>")
    if overrides:
        s = apply_overrides(s, overrides)
    names = list(dict.fromkeys([*s["plugins"], *plugins]))
    pm = make_plugin_manager(names)
    registry = build_registry(pm)
    pm.hook.uavsim_configure(scenario=s)
    return Session(s, src, pm, registry, names)


@dataclass(frozen=True)
class Unit:
    """Some runs of one mode, simulated as the lanes of one SimPy loop."""

    label: str
    scenario: dict
    runs: tuple[int, ...]


def _register_mode(sess: Session, s: dict, results: Results) -> str:
    chosen = choose(sess.registry, s, sess.source)
    label = chosen.label
    if label in results.labels:
        raise ValueError(f"mode {label} requested twice")
    results.labels.append(label)
    results.strategies[label] = {p: {"name": chosen.names[p], "plugin": chosen.plugins[p]} for p in chosen.names}
    return label


def _units(modes: list[tuple[str, dict]], batch_size: int | None, jobs: int) -> list[Unit]:
    """Cut every mode's runs into lane groups: as large as allowed, enough to keep ``jobs`` processes busy."""
    out = []
    for label, s in modes:
        runs = list(range(s["runs"]))
        parts = max(1, -(-jobs // len(modes))) if jobs > 1 else 1
        size = -(-len(runs) // parts)
        if batch_size:
            size = min(size, batch_size)
        out += [Unit(label, s, tuple(runs[i:i + size])) for i in range(0, len(runs), size)]
    return out


def _simulate_unit(sess: Session, unit: Unit, sink: Results, progress) -> None:
    # Fresh strategy objects per unit: nothing learnt leaks between runs.
    batch = Batch(unit.scenario, build_world(unit.scenario), choose(sess.registry, unit.scenario, sess.source),
                  list(unit.runs), sess.pm.hook, sink, progress, unit.label)
    run_batch(batch)


_WORKER: dict = {}  # what a forked worker inherits: the session and the progress queue


def _work(unit: Unit) -> tuple[str, list]:
    sess, queue = _WORKER["session"], _WORKER["queue"]
    sink = Results(unit.scenario, labels=[unit.label])
    _simulate_unit(sess, unit, sink, queue.put)
    return unit.label, list(sink.rows.values())


def _execute(sess: Session, modes: list[tuple[str, dict]], results: Results, progress, batch_size, jobs) -> None:
    units = _units(modes, batch_size, jobs)
    if jobs <= 1 or len(units) == 1:
        for unit in units:
            _simulate_unit(sess, unit, results, progress)
        return
    import multiprocessing as mp

    ctx = mp.get_context("fork")  # workers inherit the loaded plugins and compiled kernels
    _WORKER.update(session=sess, queue=ctx.SimpleQueue())
    try:
        with ctx.Pool(min(jobs, len(units))) as pool:
            pending = pool.map_async(_work, units, chunksize=1)
            while not pending.ready() or not _WORKER["queue"].empty():
                while not _WORKER["queue"].empty():
                    progress(_WORKER["queue"].get())
                pending.wait(0.05)
            for label, rows in pending.get():
                results.add_rows(label, rows)
    finally:
        _WORKER.clear()


def _progress_or_nothing(progress):
    return progress or (lambda n: None)


def simulate(scenario=None, *, mode=None, runs=None, episodes=None, steps=None, grid=None, regions=None,
             uavs=None, seed=None, sets: dict | None = None, plugins: Sequence[str] = (),
             progress: Callable[[int], None] | None = None, batch_size: int | None = None,
             jobs: int = 1, session: Session | None = None) -> Results:
    """Simulate one scenario with one strategy set; ``scenario`` is a TOML path, a dict or ``None``.

    ``batch_size`` is the most runs that share one SimPy loop (default: all),
    ``jobs`` how many processes share the runs. Neither changes the results.
    With ``jobs > 1`` observer hooks run in the worker processes.
    """
    sess = session or open_session(scenario, overrides_from(runs, episodes, steps, grid, regions, uavs, seed,
                                                            mode, sets), plugins)
    t0 = time.perf_counter()
    res = Results(sess.scenario)
    label = _register_mode(sess, sess.scenario, res)
    _execute(sess, [(label, sess.scenario)], res, _progress_or_nothing(progress), batch_size, jobs)
    res.wall_s = time.perf_counter() - t0
    res.session = sess
    return res


def compare(scenario=None, *, modes: Sequence[int] = (0, 1, 2, 3, 4), runs=None, episodes=None, steps=None,
            grid=None, regions=None, uavs=None, seed=None, sets: dict | None = None,
            plugins: Sequence[str] = (), progress: Callable[[int], None] | None = None,
            batch_size: int | None = None, jobs: int = 1, session: Session | None = None) -> Results:
    """Simulate several modes on the same topology and seed; one :class:`Results` for all.

    Each mode replaces the scenario's ``mode`` and ignores its ``[strategies]``
    table, so that every mode is exactly its preset.
    """
    sess = session or open_session(scenario, overrides_from(runs, episodes, steps, grid, regions, uavs, seed,
                                                            None, sets), plugins)
    t0 = time.perf_counter()
    res = Results(sess.scenario)
    planned = []
    for m in modes:
        s = apply_overrides(sess.scenario, {"mode": int(m)})
        s["strategies"] = {p: None for p in s["strategies"]}
        planned.append((_register_mode(sess, s, res), s))
    _execute(sess, planned, res, _progress_or_nothing(progress), batch_size, jobs)
    res.wall_s = time.perf_counter() - t0
    res.session = sess
    return res


def manifest(res: Results, complete: bool, outputs: Sequence[str], command: str) -> dict:
    """What ``manifest.json`` holds: enough to rerun and to trust the outputs."""
    sess = res.session
    return {
        "uavsim_version": __version__,
        "command": command,
        "source": sess.source,
        "seed": res.scenario["seed"],
        "scenario": res.scenario,
        "modes": [{"mode": label, "strategies": res.strategies[label]} for label in res.labels],
        "plugins": sorted(name for name, _ in sess.pm.list_name_plugin()),
        "wall_s": round(getattr(res, "wall_s", 0.0), 3),
        "outputs": list(outputs),
        "complete": complete,
    }
