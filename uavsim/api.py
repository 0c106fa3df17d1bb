"""The Python API: everything the command line does, as functions.

>>> import uavsim
>>> res = uavsim.simulate(None, mode=0, runs=2, episodes=3, steps=50)
>>> res.column("throughput").shape
(2, 3, 5)
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

from uavsim.engine import interrupt
from uavsim.version import __version__
from uavsim.engine.batch import LANE_UAVS, Batch, build_world, choose, run_batch, strategy_names
from uavsim.plugin.params import available, show
from uavsim.plugin.manager import failure_text, build_registry, make_plugin_manager, missing_plugins
from uavsim.io.results import Results
from uavsim.engine.metrics import episode_columns
from uavsim.io.columns import COLUMNS
from uavsim.scenario.schema import ScenarioError, apply_overrides, deep_update, is_module_name, load, nest, uav_columns


@dataclass
class Session:
    """A resolved scenario with the plugins it runs with."""

    scenario: dict
    source: str
    pm: object
    registry: object
    plugins: list[str] = field(default_factory=list)
    #: First allocations no strategy drew for, shared by every batch of the session (see Batch._first_allocation).
    first_allocations: dict = field(default_factory=dict)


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
                 source: str | None = None, modes: Sequence[int] | None = None) -> Session:
    """Load the plugins, then the scenario, apply overrides and let the plugins check the scenario.

    Code comes only from the entry points and ``plugins`` (``-p``): the
    scenario's own ``plugins`` key names modules that must already be
    registered, and is refused otherwise (a data file never runs code).
    Every name the scenario uses (its mode, ``strategies.<point>``,
    ``disaster.model``) and every mode in ``modes`` (those a comparison will
    run) must be offered by a loaded plugin: a :class:`ScenarioError` is raised
    here, before anything is simulated.
    """
    plugins = list(plugins)
    for name in plugins:
        if not is_module_name(name):
            raise ScenarioError(CMDLINE, "-p", f"{show(name)} is not a module name (like 'package.module')")
    pm = make_plugin_manager(list(dict.fromkeys(plugins)))
    registry = build_registry(pm)
    s = load(scenario, registry=registry)
    src = source or (str(scenario) if scenario is not None and not isinstance(scenario, dict)
                     else "<default scenario>" if scenario is None else "<dict>")
    if overrides:
        s = apply_overrides(s, overrides, registry=registry)
    missing = missing_plugins(pm, s["plugins"])
    if missing:
        origin = CMDLINE if "plugins" in (overrides or {}) else src
        raise ScenarioError(origin, "plugins", f"not registered: {', '.join(map(show, missing))}; a scenario never "
                            "imports code: pass " + " ".join(f"-p {m}" for m in missing)
                            + " (or install it through the 'uavsim' entry-point group)")
    _check_names(registry, s, src, overrides or {}, modes)
    for impl in pm.hook.uavsim_configure.get_hookimpls():
        try:
            impl.function(*[{"scenario": s, "source": src}[a] for a in impl.argnames])
        except ScenarioError:
            raise
        except BaseException as exc:  # the plugin's own check failed: say which, where
            raise ScenarioError(src, f"plugin {impl.plugin_name}",
                                f"uavsim_configure failed: {failure_text(exc)}") from None
    for m in modes or ():  # each compared mode's strategies built now: a factory's refusal comes before any output
        try:
            choose(registry, {**s, "mode": m}, src)
        except ScenarioError as exc:
            raise ScenarioError(CMDLINE, "--modes", f"mode {m}: {exc.key}: {exc.reason}") from None
    return Session(s, src, pm, registry, list(dict.fromkeys([*s["plugins"], *plugins])))


CMDLINE = "<command line>"  # the source of overrides, as in :func:`uavsim.scenario.schema.apply_overrides`


def _check_names(registry, s: dict, src: str, overrides: dict, modes: Sequence[int] | None) -> None:
    """Refuse a mode, strategy or disaster model no plugin offers, naming where the name came from."""

    def origin(dotted: str) -> str:
        node = overrides
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return src
            node = node[part]
        return CMDLINE

    try:
        strategy_names(registry, s, src)
    except ScenarioError as exc:
        raise ScenarioError(origin(exc.key), exc.key, exc.reason) from None
    model = s["disaster"]["model"]
    if model is not None and model not in registry.disasters:
        raise ScenarioError(origin("disaster.model"), "disaster.model",
                            f"no disaster model named {model!r} {available(sorted(registry.disasters))}")
    if modes is None:
        return
    seen = set()
    for m in modes:
        if isinstance(m, bool) or not isinstance(m, int):
            raise ScenarioError(CMDLINE, "--modes", f"expected integer modes, got {m!r}")
        if m in seen:
            raise ScenarioError(CMDLINE, "--modes", f"mode {m} is requested twice")
        seen.add(m)
        if m not in registry.modes:
            raise ScenarioError(CMDLINE, "--modes", f"mode {m} is not defined by any plugin {available(sorted(registry.modes))}")
        try:
            strategy_names(registry, {**s, "mode": m, "strategies": {p: None for p in s["strategies"]}}, CMDLINE)
        except ScenarioError as exc:
            raise ScenarioError(CMDLINE, "--modes", exc.reason) from None


@dataclass(frozen=True)
class Unit:
    """Some runs of one mode, simulated as the lanes of one SimPy loop."""

    label: str
    scenario: dict
    runs: tuple[int, ...]


def _register_mode(sess: Session, s: dict, results: Results, label: str | None = None) -> str:
    chosen = choose(sess.registry, s, sess.source)
    label = label or chosen.label
    if label in results.labels:
        raise ValueError(f"mode {label} requested twice")
    results.labels.append(label)
    results.strategies[label] = {p: {"name": chosen.names[p], "plugin": chosen.plugins[p]} for p in chosen.names}
    return label


def plan_units(modes: list[tuple[str, dict, list[int]]], batch_size: int | None, jobs: int) -> list[Unit]:
    """Cut every mode's ``(label, scenario, runs)`` into lane groups: as large as allowed, enough to keep
    ``jobs`` processes busy (the units of ``run``, ``compare`` and a sweep)."""
    out = []
    busy = [m for m in modes if m[2]]
    for label, s, runs in busy:
        parts = max(1, -(-jobs // len(busy))) if jobs > 1 else 1
        size = min(-(-len(runs) // parts), max(1, LANE_UAVS // uav_columns(s)))
        if batch_size:
            size = min(size, batch_size)
        out += [Unit(label, s, tuple(runs[i:i + size])) for i in range(0, len(runs), size)]
    return out


def simulate_unit(sess: Session, unit: Unit, progress=None):
    """Simulate one unit into its own sink, as ``run`` does; return ``(rows, allocations, events, timeline)``."""
    sink = Results(unit.scenario, labels=[unit.label])
    # Fresh strategy objects per unit: nothing learnt leaks between runs.
    batch = Batch(unit.scenario, build_world(unit.scenario), choose(sess.registry, unit.scenario, sess.source),
                  list(unit.runs), sess.pm.hook, sink, _progress_or_nothing(progress), unit.label,
                  first_allocations=sess.first_allocations)
    run_batch(batch)
    timeline = [(run, series) for (label, run), series in sink.timeline.items()]
    out = (list(sink.rows.values()), sink._ordered(sink.allocations), sink._ordered(sink.events), timeline)
    # The batch is a reference cycle (its processes and kernels point back at it) holding the Q-tables
    # and rate maps: free it now, not at some later full collection, or every batch of a large fleet
    # stays in memory. Its objects are young (the collector was off while it ran): a cheap collection.
    del batch
    gc.collect(1)
    return out


_WORKER: dict = {}  # what a forked worker inherits: the session and the progress queue


class WorkerDied(RuntimeError):
    """A worker process ended without finishing its unit (killed, out of memory, crashed)."""


def worker_init() -> None:
    import signal

    # The parent handles Ctrl-C and SIGTERM; it ends the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _work(unit: Unit):
    return simulate_unit(_WORKER["session"], unit, _WORKER["queue"].put)


def _execute(sess: Session, modes: list[tuple[str, dict]], results: Results, progress, batch_size, jobs,
             checkpoint=None, only_runs=None, executor=None) -> None:
    done = checkpoint.done_runs() if checkpoint is not None else {}
    if checkpoint is not None:
        checkpoint.load_into(results)
    wanted = set(range(max(s["runs"] for _, s in modes))) if only_runs is None else set(only_runs)
    todo = [(label, s, [r for r in range(s["runs"]) if r in wanted and r not in done.get(label, set())])
            for label, s in modes]
    units = plan_units(todo, batch_size, jobs)

    def finish(unit: Unit, payload) -> None:
        results.add_rows(unit.label, *payload)
        if checkpoint is not None:
            checkpoint.save(unit.label, unit.runs, payload)

    if executor is not None:  # another machinery runs the units (e.g. a Dask cluster, uavsim.sweep.cluster)
        executor(units, progress, finish)
        return
    if jobs <= 1 or len(units) <= 1:
        for unit in units:
            finish(unit, simulate_unit(sess, unit, progress))
            interrupt.check()
        return
    _pool(sess, units, min(jobs, len(units)), progress, finish)


def _pool(sess: Session, units: list[Unit], workers: int, progress, finish) -> None:
    """The units on a ``ProcessPoolExecutor`` of forked workers (they inherit the plugins and compiled kernels).

    A worker that dies breaks the pool: the parent notices at once
    (``BrokenProcessPool``) and stops with :class:`WorkerDied`; the units
    finished before are kept for ``--resume``.
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("fork")
    _WORKER.update(session=sess, queue=ctx.SimpleQueue())
    queue = _WORKER["queue"]
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=worker_init)

    def died(unit: Unit) -> WorkerDied:
        return WorkerDied(f"a worker process died while simulating mode {unit.label}, runs "
                          f"{list(unit.runs)} (killed, or out of memory)")

    try:
        pending: dict = {}
        try:
            for unit in units:
                pending[pool.submit(_work, unit)] = unit
        except BrokenProcessPool:  # the workers start at the first submit: one may die before the last
            raise died(next(iter(pending.values()), unit)) from None
        # The executor starts its processes lazily; register them so that a forced exit ends them too.
        interrupt.children.update(p.pid for p in (pool._processes or {}).values())
        while pending:
            ready, _ = wait(pending, timeout=0.05, return_when=FIRST_COMPLETED)
            interrupt.children.update(p.pid for p in (pool._processes or {}).values())
            while not queue.empty():
                progress(queue.get())
            for future in ready:
                unit = pending.pop(future)
                try:
                    payload = future.result()
                except BrokenProcessPool:
                    raise died(unit) from None
                finish(unit, payload)
            interrupt.check()
        while not queue.empty():
            progress(queue.get())
    finally:
        # On an error or Ctrl-C, end the workers now rather than letting them finish their units.
        processes = list((pool._processes or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.kill()
        for p in processes:
            p.join(timeout=2)
        interrupt.children.difference_update(p.pid for p in processes)
        _WORKER.clear()


def _progress_or_nothing(progress):
    return progress or (lambda n: None)


def simulate(scenario=None, *, mode=None, runs=None, episodes=None, steps=None, grid=None, regions=None,
             uavs=None, seed=None, sets: dict | None = None, plugins: Sequence[str] = (),
             progress: Callable[[int], None] | None = None, batch_size: int | None = None,
             jobs: int = 1, session: Session | None = None, checkpoint=None, only_runs=None,
             executor=None) -> Results:
    """Simulate one scenario with one strategy set; ``scenario`` is a TOML path, a dict or ``None``.

    ``batch_size`` is the most runs that share one SimPy loop (default: all),
    ``jobs`` how many processes share the runs. Neither changes the results.
    With ``jobs > 1`` observer hooks run in the worker processes.
    ``only_runs`` simulates just those run indices (each exactly as in the full set).
    ``executor(units, progress, finish)``, if given, runs the units instead of this process or its pool
    (``finish(unit, payload)`` for each; see :func:`uavsim.sweep.cluster.executor`).
    """
    sess = session or open_session(scenario, overrides_from(runs, episodes, steps, grid, regions, uavs, seed,
                                                            mode, sets), plugins)
    t0 = time.perf_counter()
    res = Results(sess.scenario, columns=COLUMNS + tuple(episode_columns(sess.pm.hook)))
    label = _register_mode(sess, sess.scenario, res)
    _execute(sess, [(label, sess.scenario)], res, _progress_or_nothing(progress), batch_size, jobs, checkpoint,
             only_runs, executor)
    res.wall_s = time.perf_counter() - t0
    res.session = sess
    return res


def compare(scenario=None, *, modes: Sequence[int] = (0, 1, 2, 3, 4), runs=None, episodes=None, steps=None,
            grid=None, regions=None, uavs=None, seed=None, sets: dict | None = None,
            plugins: Sequence[str] = (), progress: Callable[[int], None] | None = None,
            batch_size: int | None = None, jobs: int = 1, session: Session | None = None,
            checkpoint=None, executor=None) -> Results:
    """Simulate several modes on the same topology and seed; one :class:`Results` for all.

    Each mode replaces the scenario's ``mode``. A strategy the scenario names
    (``[strategies]``, ``--set strategies.X=...``) replaces that point's strategy
    in every mode compared, and every label says so: ``0+mobility=patrol``.
    """
    sess = session or open_session(scenario, overrides_from(runs, episodes, steps, grid, regions, uavs, seed,
                                                            None, sets), plugins)
    t0 = time.perf_counter()
    res = Results(sess.scenario, columns=COLUMNS + tuple(episode_columns(sess.pm.hook)))
    planned = [(_register_mode(sess, s, res, label), s) for label, s in mode_scenarios(sess, modes)]
    _execute(sess, planned, res, _progress_or_nothing(progress), batch_size, jobs, checkpoint, executor=executor)
    res.wall_s = time.perf_counter() - t0
    res.session = sess
    return res


def mode_scenarios(sess: Session, modes: Sequence[int]) -> list[tuple[str, dict]]:
    """Each mode's label and scenario, as ``compare`` runs them: the session's scenario with that mode.

    A strategy the scenario names (``[strategies]``) replaces that point's
    strategy in every mode, and the label says so: ``0+mobility=patrol``.
    """
    forced = "".join(f"+{p}={n}" for p, n in sess.scenario["strategies"].items() if n is not None)
    out = []
    for m in modes:
        s = apply_overrides(sess.scenario, {"mode": int(m)}, registry=sess.registry)
        out.append((f"{int(m)}{forced}" if forced else choose(sess.registry, s, sess.source).label, s))
    return out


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
