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


def _run_mode(sess: Session, s: dict, results: Results, label_hint: str | None,
              progress: Callable[[int], None], batch_size: int | None) -> str:
    chosen = choose(sess.registry, s, sess.source)
    label = label_hint or chosen.label
    if label in results.labels:
        raise ValueError(f"mode {label} requested twice")
    results.labels.append(label)
    results.strategies[label] = {p: {"name": chosen.names[p], "plugin": chosen.plugins[p]} for p in chosen.names}
    world = build_world(s)
    runs = list(range(s["runs"]))
    size = batch_size or len(runs)
    for start in range(0, len(runs), size):
        lanes = runs[start:start + size]
        # Fresh strategy objects per batch: nothing learnt leaks between runs.
        batch = Batch(s, world, choose(sess.registry, s, sess.source), lanes, sess.pm.hook, results,
                      progress, label)
        run_batch(batch)
    return label


def simulate(scenario=None, *, mode=None, runs=None, episodes=None, steps=None, grid=None, regions=None,
             uavs=None, seed=None, sets: dict | None = None, plugins: Sequence[str] = (),
             progress: Callable[[int], None] | None = None, batch_size: int | None = None,
             session: Session | None = None) -> Results:
    """Simulate one scenario with one strategy set; ``scenario`` is a TOML path, a dict or ``None``.

    ``batch_size`` is how many runs share one SimPy loop (default: all); it
    never changes the results.
    """
    sess = session or open_session(scenario, overrides_from(runs, episodes, steps, grid, regions, uavs, seed,
                                                            mode, sets), plugins)
    t0 = time.perf_counter()
    res = Results(sess.scenario)
    _run_mode(sess, sess.scenario, res, None, progress or (lambda n: None), batch_size)
    res.wall_s = time.perf_counter() - t0
    res.session = sess
    return res


def compare(scenario=None, *, modes: Sequence[int] = (0, 1, 2, 3, 4), runs=None, episodes=None, steps=None,
            grid=None, regions=None, uavs=None, seed=None, sets: dict | None = None,
            plugins: Sequence[str] = (), progress: Callable[[int], None] | None = None,
            batch_size: int | None = None, session: Session | None = None) -> Results:
    """Simulate several modes on the same topology and seed; one :class:`Results` for all.

    Each mode replaces the scenario's ``mode`` and ignores its ``[strategies]``
    table, so that every mode is exactly its preset.
    """
    sess = session or open_session(scenario, overrides_from(runs, episodes, steps, grid, regions, uavs, seed,
                                                            None, sets), plugins)
    t0 = time.perf_counter()
    res = Results(sess.scenario)
    for m in modes:
        s = apply_overrides(sess.scenario, {"mode": int(m)})
        s["strategies"] = {p: None for p in s["strategies"]}
        _run_mode(sess, s, res, None, progress or (lambda n: None), batch_size)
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
