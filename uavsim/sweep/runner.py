"""Running a checked sweep: its units on a Dask cluster, each written to the dataset as it finishes.

The unit of work is one (point, mode, block of runs), cut as ``run`` cuts a
mode's runs (:func:`uavsim.api.plan_units`); since a run never depends on the
runs simulated with it, the cut changes nothing in the rows. The outputs:
``episodes.parquet/`` (see :mod:`uavsim.io.dataset`), ``summary.csv``, one
figure per axis, and ``manifest.json``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from uavsim.engine import interrupt
from uavsim.extras import require
from uavsim.plugin.errors import ScenarioError, show
from uavsim.api import CMDLINE, Unit, mode_scenarios, plan_units
from uavsim.scenario.options import RunOptions
from uavsim.io import checkpoint
from uavsim.io.checkpoint import AlreadyComplete, interrupted_manifest
from uavsim.io.dataset import DATASET, SAME, SweepStore, load_sweep, read_units, refuse_links, table
from uavsim.engine.metrics import episode_columns
from uavsim.io.columns import COLUMNS
from uavsim.io.provenance import provenance
from uavsim.io.results import unit_frame
from uavsim.sweep import cluster as dask_cluster
from uavsim.sweep.cluster import dask_config_error
from uavsim.sweep.spec import MAX_POINTS, Sweep, build
from uavsim.sweep.summary import axis_figures, figure_stem, per_run, write_summary
from uavsim.version import __version__


def describe(sweep: Sweep) -> dict:
    """The sweep as the manifest records it."""
    return {"source": sweep.source, "scenario": sweep.scenario, "modes": sweep.modes, "plugins": sweep.plugins,
            "overrides": sweep.overrides, "points": len(sweep.points),
            "axes": [{"keys": list(a.keys), "from": a.source,
                      "values": [[p.values[k] for k in a.keys] for p in _distinct(sweep, a)]} for a in sweep.axes]}


def _distinct(sweep: Sweep, axis):
    seen, out = set(), []
    for p in sweep.points:
        v = repr([p.values[k] for k in axis.keys])
        if v not in seen:
            seen.add(v)
            out.append(p)
    return out


def modes_at(sweep: Sweep) -> list[tuple]:
    """Every point with its modes' labels and scenarios, as :func:`uavsim.api.mode_scenarios` gives them."""
    return [(p, mode_scenarios(p.session, sweep.modes)) for p in sweep.points]


def plan(per_point: list[tuple], done: dict, batch: int | None, workers: int) -> tuple[list[tuple[int, Unit]], list[str]]:
    """The units still to simulate, each with its point; and every mode label, in order."""
    todo, labels = [], []
    for p, modes in per_point:
        for label, s in modes:
            if label not in labels:
                labels.append(label)
            runs = [r for r in range(s.runs) if r not in done.get((p.index, label), set())]
            todo.append(((p.index, label), s, runs))
    units = plan_units(todo, batch, max(1, workers))
    return [(u.label[0], Unit(u.label[1], u.scenario, u.runs)) for u in units], labels


def plan_text(sweep: Sweep, workers: int | None, batch: int | None, remote: bool) -> str:
    """What ``uavsim sweep --plan`` prints: the sweep's size, its units, and every point's values.

    Everything ``run_sweep`` does before it starts a cluster (every point opened
    and checked, each mode's scenario built, the units cut), and nothing after.
    ``remote``: a scheduler was given, whose workers are not known without
    connecting; the units are then cut as for ``workers`` (default one).
    """
    per_point = modes_at(sweep)
    n = workers or (1 if remote else os.cpu_count() or 1)
    units, labels = plan(per_point, {}, batch, n)
    runs = sum(s.runs for _, modes in per_point for _, s in modes)
    episodes = sum(s.runs * s.episodes for _, modes in per_point for _, s in modes)
    on = (f"as cut for {n} worker{'s' * (n != 1)}" if remote else
          f"on a LocalCluster of {n} worker{'s' * (n != 1)}")
    lines = [f"ok: {sweep.source}: {len(sweep.points)} point{'s' * (len(sweep.points) != 1)} x {len(labels)} "
             f"mode{'s' * (len(labels) != 1)} ({', '.join(labels)}) = {runs} runs, {episodes} episodes, in "
             f"{len(units)} unit{'s' * (len(units) != 1)} of work {on}"]
    lines += [f"point {p.index}: " + ", ".join(f"{k}={show(v)}" for k, v in p.values.items()) for p in sweep.points]
    return "\n".join(lines)


def output_names(sweep: Sweep) -> list[str]:
    """The files a sweep writes into its folder besides the dataset and ``manifest.json``."""
    return ["summary.csv", *(f"{figure_stem(a.keys)}.{ext}" for a in sweep.axes for ext in ("png", "pdf", "csv"))]


def check_out(out, stems) -> None:
    """What the sweep's output folder would be refused for, checked without creating or changing anything
    (:func:`uavsim.io.checkpoint.check_out`, and the sweep's own names: a planted link, a file where the dataset
    goes). Run before a cluster starts, and by ``--plan``."""
    out = Path(out)
    refuse_links(out, stems)
    checkpoint.check_out(out, [*stems, "manifest.json"])
    if (out / DATASET).exists() and not (out / DATASET).is_dir():
        raise ScenarioError(CMDLINE, "--out", f"{out / DATASET} is a file, where uavsim writes the dataset; remove it")


def run_sweep(sweep: Sweep, out, *, client=None, scheduler: str | None = None, workers: int | None = None,
              batch: int | None = None, resume: bool = False, progress=None) -> dict:
    """Run ``sweep`` into ``out``; return the final manifest.

    ``client``: an open ``distributed.Client`` to use (it stays open);
    otherwise one is made for ``scheduler`` (an address) or a new
    ``LocalCluster`` of ``workers`` processes, and closed at the end.
    ``progress(n, total)`` counts finished units (``n = 0`` once the units are planned).
    """
    t0 = time.perf_counter()
    out = Path(out)
    first = sweep.points[0].session
    columns = COLUMNS + tuple(episode_columns(first.pm.hook))
    base = {"uavsim_version": __version__, "provenance": provenance(), "command": "sweep", "sweep": describe(sweep)}
    stems = output_names(sweep)
    by_index = {p.index: p for p in sweep.points}
    compute = [0.0]
    per_point = modes_at(sweep)
    expected = {(p.index, label): s.runs for p, modes in per_point for label, s in modes}
    scheduler = dask_cluster.as_scheduler(scheduler)
    check_out(out, stems)  # what the store refuses too, but before a cluster is started for nothing
    if resume:  # refused, or complete already (exit 0, nothing rewritten), before a cluster starts
        interrupted_manifest(out, json.loads(json.dumps(sweep.identity())), "sweep", SAME, warn=False, units=DATASET)
    with (_given(client) if client is not None else
          dask_cluster.connect(scheduler, workers, sweep.plugins)) as c:
        # Only now, with a cluster to run on: a refused scheduler leaves no output folder behind.
        store = SweepStore(out, sweep.identity(), base, resume, outputs=stems, expected=expected)
        size = dask_cluster.size(c)
        where = scheduler.address if scheduler else ("LocalCluster" if client is None else str(c.scheduler.address))
        store.manifest["cluster"] = {"scheduler": where, **size}
        units, labels = plan(per_point, store.done(), batch, size["workers"])
        store.manifest["mode_labels"] = labels
        store.write_manifest(False)
        if progress:
            progress(0, len(units))

        def done(i: int, result) -> None:
            payload, seconds = result
            index, unit = units[i]
            point = by_index[index]
            store.save(index, unit.label, unit.runs, table(columns, unit_frame(columns, unit.label, payload[0]),
                                                                {"point": index, **point.values}))
            compute[0] += seconds
            if progress:
                progress(1, len(units))

        t_units = time.perf_counter()
        dask_cluster.run_tasks(c, [dask_cluster.task(by_index[index].session, unit, rows_only=True)
                                   for index, unit in units], done)
        units_wall = time.perf_counter() - t_units
    interrupt.check()  # a stop during the last unit: the dataset is complete, but nothing more is written
    store.lock.check()  # the lock removed since the last unit: another writer may be here
    runs = per_run(read_units(out, store.finished, str(out / "manifest.json")).to_pandas())
    outputs = [DATASET, write_summary(out, runs, sweep.points, sweep.keys, labels)]
    outputs += axis_figures(out, runs, sweep.points, sweep.axes, labels)
    final = {"units": len(store.finished), "units_this_time": len(units), "wall_s": round(time.perf_counter() - t0, 3),
             "units_wall_s": round(units_wall, 3), "compute_s": round(compute[0], 3), "outputs": outputs,
             "resumed": store.resumed}
    store.write_manifest(True, final)
    interrupt.finished()
    return {**store.manifest, **final, "finished": store.finished, "complete": True}


class _given:
    """A client the caller owns: used as is, not closed."""

    def __init__(self, client) -> None:
        self.client = client

    def __enter__(self):
        return self.client

    def __exit__(self, *exc) -> None:
        return None


def sweep(out, axes: dict | None = None, *, sweep_file=None, scenario=None, modes=None, runs=None, episodes=None,
          steps=None, seed=None, sets: dict | None = None, plugins=(), scheduler=None, workers=None, batch=None,
          resume=False, client=None, max_points=None):
    """Run a sweep from Python and return its dataset (:func:`uavsim.load_sweep`).

    ``axes`` maps dotted keys to lists of values (a grid); a ``sweep_file``
    may add zipped axes and a base. ``uavsim.run_sweep("OUT", {"learning.epsilon":
    [0.05, 0.2]}, modes=[0, 4], runs=2, episodes=3, steps=60)`` is the
    command line's ``uavsim sweep --sweep learning.epsilon=0.05,0.2 ...``. With ``resume=True`` a
    finished sweep of the same points is returned as it is.
    ``max_points``: as ``--max-points`` (default :data:`uavsim.sweep.spec.MAX_POINTS`).
    """
    require("uavsim.run_sweep", config_error=dask_config_error)
    spec = build(sweep_file, (), scenario, list(modes) if modes is not None else None,
                 RunOptions.of(locals()).overrides(),
                 list(plugins), grid=axes, max_points=MAX_POINTS if max_points is None else max_points)
    try:
        run_sweep(spec, out, client=client, scheduler=scheduler, workers=workers, batch=batch, resume=resume)
    except AlreadyComplete:  # resume=True on a finished sweep of these points: its dataset as it is
        pass
    return load_sweep(out)

