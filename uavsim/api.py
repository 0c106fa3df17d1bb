"""The Python API: everything the command line does, as functions.

>>> import uavsim
>>> res = uavsim.simulate(None, mode=0, runs=2, episodes=3, steps=50)
>>> res.column("throughput").shape
(2, 3, 5)
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from uavsim.engine import interrupt
from uavsim.extras import require
from uavsim.io.provenance import provenance
from uavsim.version import __version__
from uavsim.plugin.errors import UsageError, check_integer, is_integer, show
from uavsim.engine.batch import LANE_UAVS, Batch, build_world, run_batch
from uavsim.plugin.registry import Chosen, Offer, choose, offered, preset
from uavsim.plugin.manager import failure_text, build_registry, make_plugin_manager, missing_plugins
from uavsim.io.results import Results
from uavsim.engine.metrics import episode_columns
from uavsim.io.columns import COLUMNS
from uavsim.scenario.options import RunOptions
from uavsim.plugin.errors import ScenarioError
from uavsim.scenario.schema import Scenario, apply_overrides, is_module_name, load, uav_columns
from uavsim.plugin.modenames import mode_name


@dataclass
class Session:
    """A resolved scenario with the plugins it runs with."""

    scenario: Scenario
    source: str
    pm: object
    registry: object
    plugins: list[str] = field(default_factory=list)
    #: First allocations no strategy drew for, shared by every batch of the session (see Batch._first_allocation).
    first_allocations: dict = field(default_factory=dict)
    #: The strategies of each scenario the session ran or checked, looked up and built once:
    #: ``{selection key: [Offer, Chosen or None]}``, the most recent last (see :meth:`offer`, :meth:`strategies`).
    resolved: dict = field(default_factory=dict, repr=False)

    #: How many scenarios' strategies a session keeps (a sweep's worker session sees one per point).
    KEPT = 16

    def _entry(self, s: Scenario, offer: Offer | None = None) -> list:
        key = selection(s)
        entry = self.resolved.pop(key, None)
        if entry is None:
            entry = [offer if offer is not None else offered(self.registry, s, self.source), None]
            while len(self.resolved) >= self.KEPT:
                self.resolved.pop(next(iter(self.resolved)))
        self.resolved[key] = entry  # the most recent last
        return entry

    def offer(self, s: Scenario) -> Offer:
        """The strategy names, plugins and mode label of scenario ``s`` (the session's, or one of its modes),
        looked up once (:func:`uavsim.plugin.registry.offered`); nothing is built."""
        return self._entry(s)[0]

    def strategies(self, s: Scenario) -> Chosen:
        """The strategies of scenario ``s``, each factory called once for all the batches of that scenario
        (:func:`uavsim.plugin.registry.choose`); every batch builds its own agents from them."""
        entry = self._entry(s)
        if entry[1] is None:
            entry[1] = choose(self.registry, s, self.source, offer=entry[0])
        return entry[1]

    def __reduce__(self):
        # The plugin manager holds the plugins' modules, which pickle and copy.deepcopy refuse: a copy (of an env,
        # say) loads the same plugins by name, keeps the resolved scenario as it is, and registers again the
        # objects registered at run time (an observer, a renderer's recorder), which are data.
        import types

        extra = [(name, plugin) for name, plugin in self.pm.list_name_plugin()
                 if not isinstance(plugin, types.ModuleType)]
        return _reopen, (self.scenario, self.source, tuple(self.plugins), extra)


def selection(s: Scenario) -> str:
    """What fixes a scenario's strategies, as a key: its mode, ``[strategies]``, disaster model, and the tables
    the factories receive (``[learning]``, ``[plugin]``)."""
    mine = s.mode_strategies.of(s.mode)
    return json.dumps([s.mode, s.strategies.to_dict(), mine.to_dict() if mine is not None else None, s.disaster.model,
                       s.learning.to_dict(), s.plugin.to_dict()], sort_keys=True, default=repr)


def _reopen(scenario: Scenario, source: str, plugins: tuple, extra: list) -> Session:
    """A pickled :class:`Session` made again (see ``Session.__reduce__``); a plugin this process cannot load is a
    :class:`ScenarioError`, as when the session was opened."""
    pm = make_plugin_manager(list(plugins))
    missing = missing_plugins(pm, scenario.plugins)
    if missing:
        raise ScenarioError(source, "plugins", f"not registered in this process: {', '.join(map(show, missing))}")
    for name, plugin in extra:
        if pm.get_plugin(name) is None:
            pm.register(plugin, name=name)
    return Session(scenario, source, pm, build_registry(pm), list(plugins))


def open_session(scenario=None, overrides: dict | RunOptions | None = None, plugins: Iterable[str] = (),
                 source: str | None = None, modes: Sequence[int] | None = None) -> Session:
    """Load the plugins, then the scenario, apply overrides (a nested dict, or :class:`RunOptions`) and let the
    plugins check the scenario.

    Code comes only from the entry points and ``plugins`` (``-p``): the
    scenario's own ``plugins`` key names modules that must already be
    registered, and is refused otherwise (a data file never runs code).
    Every name the scenario uses (its mode, ``strategies.<point>``,
    ``disaster.model``) and every mode in ``modes`` (those a comparison will
    run) must be offered by a loaded plugin: a :class:`ScenarioError` is raised
    here, before anything is simulated. Each name is looked up once, and each
    mode's strategies in ``modes`` are built once, for all of its runs.
    """
    if isinstance(overrides, RunOptions):
        overrides = overrides.overrides()
    if isinstance(plugins, (str, bytes)) or not isinstance(plugins, Iterable):
        raise UsageError(f"plugins must be a list of module names, got {type(plugins).__name__} {show(plugins)}")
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
    missing = missing_plugins(pm, s.plugins)
    if missing:
        origin = CMDLINE if "plugins" in (overrides or {}) else src
        raise ScenarioError(origin, "plugins", f"not registered: {', '.join(map(show, missing))}; a scenario never "
                            "imports code: pass " + " ".join(f"-p {m}" for m in missing)
                            + " (or install it through the 'uavsim' entry-point group)")
    offer = _check_names(registry, s, src, overrides or {}, modes)
    key = selection(s)
    for impl in pm.hook.uavsim_configure.get_hookimpls():
        try:
            impl.function(*[{"scenario": s, "source": src}[a] for a in impl.argnames])
        except ScenarioError as exc:  # blamed on where the key it names was set: --set, else the file
            if exc.source != src:
                raise
            raise ScenarioError(_origin(exc.key, overrides or {}, src), exc.key, exc.reason) from None
        except BaseException as exc:  # the plugin's own check failed: say which, where
            raise ScenarioError(src, f"plugin {impl.plugin_name}",
                                f"uavsim_configure failed: {failure_text(exc)}") from None
    sess = Session(s, src, pm, registry, list(dict.fromkeys([*s.plugins, *plugins])))
    if selection(s) == key:  # (a uavsim_configure hook may have changed the scenario it checked)
        sess._entry(s, offer)
    for m in modes or ():  # each compared mode's strategies built now: a factory's refusal comes before any output
        try:
            sess.strategies(s.replace(mode=m))
        except ScenarioError as exc:
            raise ScenarioError(CMDLINE, "--modes", f"mode {m}: {exc.key}: {exc.reason}") from None
    return sess


CMDLINE = "<command line>"  # the source of overrides, as in :func:`uavsim.scenario.schema.apply_overrides`


def _origin(dotted: str, overrides: dict, src: str) -> str:
    """Where the key ``dotted`` was set: the command line if ``--set`` gave it (or a table around it), else ``src``."""
    node = overrides
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return src
        node = node[part]
    return CMDLINE


def _check_names(registry, s: Scenario, src: str, overrides: dict, modes: Sequence[int] | None) -> Offer:
    """Refuse a mode, strategy or disaster model no plugin offers, naming where the name came from; return the
    scenario's :class:`uavsim.plugin.registry.Offer`."""
    try:
        offer = offered(registry, s, src)
    except ScenarioError as exc:
        raise ScenarioError(_origin(exc.key, overrides, src), exc.key, exc.reason) from None
    seen = set()
    for m in modes or ():
        if isinstance(m, bool) or not isinstance(m, int):
            raise ScenarioError(CMDLINE, "--modes", f"expected integer modes, got {m!r}")
        if m in seen:
            raise ScenarioError(CMDLINE, "--modes", f"mode {m} is requested twice")
        seen.add(m)
        try:  # the preset alone: a strategy the scenario names was checked above
            preset(registry, m, CMDLINE)
        except ScenarioError as exc:
            raise ScenarioError(CMDLINE, "--modes", exc.reason) from None
    return offer


@dataclass(frozen=True)
class Unit:
    """Some runs of one mode, simulated as the lanes of one SimPy loop."""

    label: str
    scenario: Scenario
    runs: tuple[int, ...]


def _register_mode(sess: Session, s: Scenario, results: Results, label: str | None = None) -> str:
    names, plugins, mode_label = sess.offer(s)
    label = label or mode_label
    if label in results.labels:
        raise ValueError(f"mode {label} requested twice")
    results.labels.append(label)
    results.strategies[label] = {p: {"name": names[p], "plugin": plugins[p]} for p in names}
    results.names[label] = mode_name(names, sess.registry.modes.get(0))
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
    """Simulate one unit into its own sink, as ``run`` does; return ``(rows, allocations, events, timeline)``
    (the rows and allocations packed by column, :meth:`uavsim.io.results.Results.packed` and
    :meth:`~uavsim.io.results.Results.packed_allocations`)."""
    sink = Results(unit.scenario, labels=[unit.label])
    # The mode's strategies, built once; each batch builds its own agents from them: nothing learnt leaks
    # between units.
    batch = Batch(unit.scenario, build_world(unit.scenario), sess.strategies(unit.scenario), list(unit.runs),
                  sess.pm.hook, sink, progress=_progress_or_nothing(progress), label=unit.label,
                  first_allocations=sess.first_allocations)
    run_batch(batch)
    timeline = [(run, series) for (label, run), series in sink.timeline.items()]
    out = (sink.packed(), sink.packed_allocations(), sink._ordered(sink.events), timeline)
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


def _execute(sess: Session, modes: list[tuple[str, Scenario]], results: Results, progress, batch_size, jobs,
             checkpoint=None, only_runs=None, executor=None) -> None:
    if checkpoint is not None:
        checkpoint.load_into(results)  # first: a unit it cannot use leaves done_runs and is simulated again
    done = checkpoint.done_runs() if checkpoint is not None else {}
    resumed = sum(len(runs) for runs in done.values()) * modes[0][1].episodes if modes else 0
    if resumed:
        progress(resumed)  # the episodes a resumed command had finished
    wanted = set(range(max(s.runs for _, s in modes))) if only_runs is None else set(only_runs)
    todo = [(label, s, [r for r in range(s.runs) if r in wanted and r not in done.get(label, set())])
            for label, s in modes]
    units = plan_units(todo, batch_size, jobs)

    def finish(unit: Unit, payload) -> None:
        results.add_unit(unit.label, *payload)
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
    for _, s in modes:  # built here, before the fork: the workers inherit them
        sess.strategies(s)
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


def _check_work(batch_size, jobs) -> None:
    """``batch_size`` and ``jobs`` as the command line takes them: integers >= 1 (``batch_size`` may be None)."""
    check_integer("jobs", jobs, 1)
    if batch_size is not None:
        check_integer("batch_size", batch_size, 1)


def simulate(scenario=None, *, mode=None, runs=None, episodes=None, steps=None, grid=None, regions=None,
             uavs=None, seed=None, sets: dict | None = None, options: RunOptions | None = None,
             plugins: Sequence[str] = (), progress: Callable[[int], None] | None = None, batch_size: int | None = None,
             jobs: int = 1, session: Session | None = None, checkpoint=None, only_runs=None,
             executor=None) -> Results:
    """Simulate one scenario with one strategy set; ``scenario`` is a TOML path, a dict or ``None``.

    The run options (``mode`` ... ``sets``) are given as keywords or, all at once, as ``options``
    (a :class:`RunOptions`), not both.
    ``batch_size`` is the most runs that share one SimPy loop (default: all),
    ``jobs`` how many processes share the runs. Neither changes the results.
    With ``jobs > 1`` observer hooks run in the worker processes.
    ``only_runs`` simulates just those run indices (each exactly as in the full set).
    ``executor(units, progress, finish)``, if given, runs the units instead of this process or its pool
    (``finish(unit, payload)`` for each; see :func:`uavsim.sweep.cluster.executor`).
    """
    _check_work(batch_size, jobs)
    sess = session or open_session(scenario, _options(options, locals()), plugins)
    return _run(sess, planned(sess, None), progress, batch_size=batch_size, jobs=jobs, checkpoint=checkpoint,
                only_runs=only_runs, executor=executor)


def compare(scenario=None, *, modes: Sequence[int] = (0, 1, 2, 3, 4), runs=None, episodes=None, steps=None,
            grid=None, regions=None, uavs=None, seed=None, sets: dict | None = None,
            options: RunOptions | None = None, plugins: Sequence[str] = (),
            progress: Callable[[int], None] | None = None, batch_size: int | None = None, jobs: int = 1,
            session: Session | None = None, checkpoint=None, executor=None) -> Results:
    """Simulate several modes on the same topology and seed; one :class:`Results` for all.

    Each mode replaces the scenario's ``mode``. A strategy the scenario names
    (``[strategies]``, ``--set strategies.X=...``) replaces that point's strategy
    in every mode compared, and every label says so: ``0+mobility=patrol``.
    The run options (``runs`` ... ``sets``) are keywords or ``options``, as for :func:`simulate`.
    """
    _check_work(batch_size, jobs)
    modes = _check_modes(modes)
    sess = session or open_session(scenario, _options(options, locals()), plugins)
    return _run(sess, planned(sess, modes), progress, batch_size=batch_size, jobs=jobs, checkpoint=checkpoint,
                executor=executor)


def _options(options: RunOptions | None, given: dict) -> RunOptions:
    """The run options of :func:`simulate` or :func:`compare`: ``options``, or those of its keywords (``given``,
    the function's ``locals()``) that are fields of :class:`RunOptions`, each spelled once, in RunOptions."""
    spelled = RunOptions.of(given)
    if options is None:
        return spelled
    if not isinstance(options, RunOptions):
        raise UsageError(f"options must be a uavsim.RunOptions, got {type(options).__name__} {show(options)}")
    twice = [f.name for f in dataclasses.fields(RunOptions) if getattr(spelled, f.name) is not None]
    if twice:
        raise UsageError(f"the run options are given twice: as options and as keywords ({', '.join(twice)})")
    return options


def planned(sess: Session, modes: Sequence[int] | None) -> list[tuple[str, Scenario]]:
    """What ``run`` (``modes`` None: the session's scenario) or ``compare`` simulates: ``(label, scenario)`` of
    each mode (:func:`mode_scenarios`)."""
    if modes is None:
        return [(sess.offer(sess.scenario).label, sess.scenario)]
    return mode_scenarios(sess, modes)


def _run(sess: Session, modes: list[tuple[str, Scenario]], progress, **work) -> Results:
    """Simulate every ``(label, scenario)`` of ``modes`` into one :class:`Results` (``work``: how, as
    :func:`_execute` takes it)."""
    t0 = time.perf_counter()
    res = Results(sess.scenario, columns=COLUMNS + tuple(episode_columns(sess.pm.hook)))
    todo = [(_register_mode(sess, s, res, label), s) for label, s in modes]
    _execute(sess, todo, res, _progress_or_nothing(progress), **work)
    res.wall_s = time.perf_counter() - t0
    res.session = sess
    return res


def _check_modes(modes) -> list[int]:
    """``modes`` of :func:`compare` as a list of ints: at least one, each once (a comparison of none has no
    outputs to write, and a mode twice would be two runs under one label)."""
    if isinstance(modes, (str, bytes)) or not isinstance(modes, Iterable) or \
            not all(map(is_integer, modes := list(modes))):
        raise UsageError(f"modes must be a list of integer modes, got {type(modes).__name__} {show(modes)}")
    modes = [int(m) for m in modes]
    if not modes:
        raise UsageError("modes must name at least one mode, got []")
    twice = next((m for i, m in enumerate(modes) if m in modes[:i]), None)
    if twice is not None:
        raise UsageError(f"modes must be distinct, got mode {twice} twice in {show(modes)}")
    return modes


def mode_scenarios(sess: Session, modes: Sequence[int]) -> list[tuple[str, Scenario]]:
    """Each mode's label and scenario, as ``compare`` runs them: the session's scenario with that mode.

    A strategy the scenario names (``[strategies]``) replaces that point's
    strategy in every mode, one in ``[mode_strategies.N]`` in mode N only, and
    the label says so: ``0+mobility=patrol``.
    """
    out = []
    for m in modes:
        s = apply_overrides(sess.scenario, {"mode": int(m)}, registry=sess.registry)
        mine = s.mode_strategies.of(int(m))
        given = {**{p: n for p, n in s.strategies.items() if n is not None},
                 **dict(mine.items() if mine is not None else ())}
        label = str(int(m)) + "".join(f"+{p}={n}" for p, n in given.items()) if given else sess.offer(s).label
        out.append((label, s))
    return out


def manifest(res: Results, complete: bool, outputs: Sequence[str], command: str) -> dict:
    """What ``manifest.json`` holds: enough to rerun and to trust the outputs."""
    sess = res.session
    return {
        "uavsim_version": __version__,
        "provenance": provenance(),
        "command": command,
        "source": sess.source,
        "seed": res.scenario.seed,
        "scenario": res.scenario.to_dict(),
        "modes": [{"mode": label, **({"name": res.names[label]} if res.names.get(label) else {}),
                   "strategies": res.strategies[label]} for label in res.labels],
        "plugins": sorted(name for name, _ in sess.pm.list_name_plugin()),
        "outputs": list(outputs),
        "complete": complete,
    }


def check_budget(sess: Session, *, max_memory: int | None = None, modes: int = 1, jobs: int = 1,
                 batch_size: int | None = None, trace: bool = False, out=None, positions: int | None = None) -> None:
    """Refuse, before anything runs, what would need more memory than ``max_memory`` (default: 75% of
    the machine's RAM) or, with ``out``, more disk than that folder has."""
    import shutil

    from uavsim.scenario.budget import check, default_limit, human

    limit = max_memory if max_memory is not None else default_limit()
    est = check(sess.scenario, sess.source, limit, modes=modes, jobs=jobs, batch=batch_size, trace=trace,
                positions=positions)
    if out is None:
        return
    out = Path(out)
    probe = next((p for p in [out, *out.parents] if p.exists()), None)
    if probe is not None and probe.is_dir():
        free = shutil.disk_usage(probe).free
        if est["output"] > free:
            raise ScenarioError(sess.source, "disk", f"the outputs need about {human(est['output'])}, more than the "
                                f"{human(free)} free in {out}")


def dry_run(sess: Session) -> None:
    """The session's strategies through one allocation and one slot of one run, as ``uavsim validate`` checks them.

    A strategy that returns what the model cannot use (a bare int for the sensing allocation, an
    agent without ``act``, rewards of the wrong shape) or raises stops here with its one-line
    :class:`uavsim.StrategyError`, before any run. Nothing is written, and no observer hook is called:
    the batch is given a hook relay without plugins, so an observer's side effects never happen.
    """
    s = sess.scenario.replace(runs=1, episodes=1, steps=1)
    label = sess.offer(s).label
    run_batch(Batch(s, build_world(s), sess.strategies(s), [0], _quiet_hook(), Results(s, labels=[label]),
                    label=label))


def _quiet_hook():
    """A hook relay with uavsim's hooks and no plugin: a batch built with it calls no observer."""
    import pluggy

    from uavsim.plugin import hookspec

    quiet = pluggy.PluginManager(hookspec.PROJECT)
    quiet.add_hookspecs(hookspec)
    return quiet.hook


def build_check(sess: Session, scenarios: Sequence[tuple[str, Scenario]]) -> None:
    """Each ``(label, scenario)``'s batch built for one run and dropped, nothing simulated and no observer called:
    what a strategy refuses while its agents are built (the ``plugin-policy`` strategy without the policy
    object it needs, or with several and no name) is refused before any output exists."""
    hook = _quiet_hook()
    for label, s in scenarios:
        one = s.replace(runs=1)
        Batch(one, build_world(one), sess.strategies(s), [0], hook, Results(one, labels=[label]), label=label)
    gc.collect(1)  # the batches are reference cycles (see simulate_unit)


@dataclass(frozen=True)
class Output:
    """Files a run folder may hold: their names, and what writes them (returning the names written)."""

    names: tuple
    write: Callable  # (results, out) -> list of the names written
    #: ``uavsim plot`` redraws it in place (a figure or its table): the final manifest records no checksum of it.
    redrawn: bool = False


def folder_outputs(sess: Session, *, compare: bool, format: str = "csv", trace: bool = False,
                   positions: int | None = None) -> list[Output]:
    """What :func:`run_into` writes into a folder besides ``manifest.json``, in order. The names come from
    the writers' own declarations, so that the folder is checked before the run for what will be written."""
    from uavsim.record import positions as positions_record, trace as trace_record
    from uavsim.viz.figures import COMPARE_FIGURES, TIMELINE, compare_figures, figure_files, timeline_figure

    episodes = f"episodes.{format}"

    def write_episodes(res, out):
        (res.save_parquet if format == "parquet" else res.save_csv)(out / episodes)
        return [episodes]

    def close_trace(res, out):  # streamed by the observer while the runs go; complete once closed
        sess.pm.get_plugin(trace_record.PLUGIN).close()
        return [trace_record.FILE]

    def write_table(name):
        def write(res, out):
            res.save_table(out / f"{name}.csv", name)
            return [f"{name}.csv"]
        return Output((f"{name}.csv",), write)

    def observed(res, out):  # the observer plugins' own files (uavsim_write_outputs)
        return [name for written in sess.pm.hook.uavsim_write_outputs(out=out, results=res, scenario=sess.scenario)
                for name in written or []]

    formats = ("png", "pdf") if compare else ("png",)
    outputs = [Output((episodes,), write_episodes)]
    if trace:
        outputs.append(Output((trace_record.FILE,), close_trace))
    outputs += [write_table("events"), write_table("allocations"),
                Output((positions_record.FILE,) if positions is not None else (), observed)]
    if compare:  # PNG and PDF, as reproduce writes them
        outputs.append(Output(figure_files([stem for stem, _ in COMPARE_FIGURES.values()], formats),
                              lambda res, out: compare_figures(res, out, formats), redrawn=True))
    outputs.append(Output(figure_files([TIMELINE], formats), lambda res, out: timeline_figure(res, out, formats),
                          redrawn=True))
    return outputs


def run_into(out, scenario=None, *, modes: Sequence[int] | None = None, options: RunOptions | None = None,
             plugins: Sequence[str] = (), session: Session | None = None, batch_size: int | None = None,
             jobs: int = 1, resume: bool = False, trace: bool = False, positions: int | None = None,
             format: str = "csv", cluster=None, max_memory: int | None = None,
             progress: Callable[[int], None] | None = None) -> Results:
    """Run a scenario into the output folder ``out``, as ``uavsim run`` does (``uavsim compare`` with ``modes``).

    Writes ``episodes.csv`` (``format="parquet"``: ``episodes.parquet``), ``events.csv``,
    ``allocations.csv``, the figures, the observers' files (``trace=True``: ``trace.csv``;
    ``positions=K``: ``positions.npz`` every K slots) and ``manifest.json``, each atomically;
    ``resume=True`` continues an interrupted run without redoing its finished runs (with no manifest
    in ``out`` it runs from the start; on a finished folder of the same scenario it raises
    :class:`uavsim.io.checkpoint.AlreadyComplete` and writes nothing).
    ``cluster(session)``, a context manager yielding ``(workers, executor)``, runs the units on a
    Dask cluster's workers (:func:`uavsim.sweep.cluster.run_on`, as ``--scheduler`` does). The returned
    :class:`Results` has ``outputs``, the files written besides the manifest. Bad input is a
    :class:`ScenarioError` before ``out`` is touched. ``progress(n)`` is told of ``n`` more
    episodes done (at the start, those a resumed run had finished).
    """
    if format == "parquet":
        require("--format parquet", ("pyarrow",))
    is_compare = modes is not None
    modes = _check_modes(modes) if is_compare else None
    sess = session or open_session(scenario, _options(options, {}), plugins, modes=modes)
    s = sess.scenario
    out = Path(out)
    for name, value in (("batch", batch_size), ("jobs", jobs)):
        if value is not None and value < 1:
            raise ScenarioError(CMDLINE, f"--{name}", f"must be >= 1, got {value}")
    _check_work(batch_size, jobs)
    scenarios = planned(sess, modes)
    modes = modes if is_compare else [s.mode]
    if trace and resume:
        raise ScenarioError(CMDLINE, "--trace", "cannot be resumed: run again without --resume")
    if trace and jobs != 1:
        raise ScenarioError(CMDLINE, "--trace", "needs --jobs 1 (the trace is written by this process)")
    if cluster is not None and (trace or positions is not None):
        raise ScenarioError(CMDLINE, "--trace" if trace else "--positions",
                            "is recorded by this process's plugins: not with --scheduler")
    check_budget(sess, max_memory=max_memory, modes=len(modes), jobs=jobs, batch_size=batch_size, trace=trace,
                 out=out, positions=positions)
    build_check(sess, scenarios)
    if cluster is not None:  # a scheduler out of reach, or workers unlike this process: refused before ``out`` is made
        with cluster(sess):
            pass
    command = "compare" if is_compare else "run"
    from uavsim.io.checkpoint import Checkpoint

    identity = {"command": command, "modes": modes, "scenario": s.to_dict()}
    if positions is not None:
        identity["positions"] = positions  # only then: without positions the manifest is as before
    outputs = folder_outputs(sess, compare=is_compare, format=format, trace=trace, positions=positions)
    checkpoint = Checkpoint(out, identity, {"uavsim_version": __version__, "provenance": provenance(),
                                            "command": command, "source": sess.source, "seed": s.seed,
                                            "scenario": s.to_dict()},
                            resume=resume, outputs=[name for o in outputs for name in o.names],
                            labels=[label for label, _ in scenarios])
    recorder = None
    if trace:
        from uavsim.record.trace import FILE, PLUGIN, SlotTrace

        recorder = SlotTrace(out / FILE)
        sess.pm.register(recorder, name=PLUGIN)
    if positions is not None:
        from uavsim.record.positions import PositionRecord

        sess.pm.register(PositionRecord(out, positions), name="uavsim.record.positions")
    progress = _progress_or_nothing(progress)
    try:
        with contextlib.ExitStack() as stack:
            executor = None
            if cluster is not None:  # the units on a Dask cluster's workers, cut for all of them
                workers, executor = stack.enter_context(cluster(sess))
                jobs = max(jobs, workers)
            res = _run(sess, scenarios, progress, batch_size=batch_size, jobs=jobs, checkpoint=checkpoint,
                       executor=executor)
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    interrupt.check()  # a stop asked for during the last unit: keep the finished runs, write nothing more
    checkpoint.lock.check()  # the lock removed since the last unit: another writer may be here
    res.outputs = [name for o in outputs for name in o.write(res, out)]
    final = manifest(res, True, res.outputs, command)
    final["resumed"] = checkpoint.resumed  # resume=True that continued an interrupted run
    redrawn = {name for o in outputs if o.redrawn for name in o.names}
    checkpoint.close(final, checked=[name for name in res.outputs if name not in redrawn])
    interrupt.finished()  # complete: a late signal no longer ends the process with 128 + n
    return res
