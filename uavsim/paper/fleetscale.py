"""``uavsim bench --uavs``: cost against fleet size, each size measured in a fresh process.

Every size runs mode 0 on a 320x320 grid with 1,024 regions of 10x10 cells,
the same schedule for every size (20 runs as lanes of one SimPy loop). A fresh
interpreter per size makes its peak resident memory (``ru_maxrss`` of that
process alone) honest: nothing from a larger size stays allocated.

Three costs are reported apart:

- ``allocation_s``: one lane's allocation by the emergency centre (docs/model.md#emergency-centre,
  ``bipartite`` for ``N - 1`` UAVs), timed on its own;
- ``s_per_episode``: the whole simulation (every lane's allocation, every
  slot, the results) over ``runs x episodes``;
- ``ns_per_uav_step``: the slots alone, summed from each episode's start to
  its end (``uavsim_episode_start`` / ``uavsim_episode_end`` observers, this
  module registered as a plugin), over ``runs x episodes x steps x UAVs``.

Fleets beyond :data:`uavsim.engine.batch.LANE_UAVS` UAVs per batch run their runs a
few at a time (one allocation per batch), as every ``uavsim run`` does.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from uavsim.plugin.hookspec import hookimpl

SIZES = (5, 50, 100, 500, 1000)
GRID, REGIONS = 320, 1024
RUNS, EPISODES, STEPS = 20, 10, 600
LARGE = (1000, 2000, 4000, 10000)
FULL = LARGE + (20000, 50000, 100000)
LARGE_EPISODES = 2

_marks: dict = {}


@hookimpl
def uavsim_episode_start(batch, episode):
    # The slots are timed episode by episode: allocations (one per batch of runs) stay outside.
    _marks["start"] = time.perf_counter()


@hookimpl
def uavsim_episode_end(batch, episode, record):
    _marks["slots"] = _marks.get("slots", 0.0) + time.perf_counter() - _marks["start"]


def scenario(uavs: int, grid: int = GRID, regions: int = REGIONS, runs: int = RUNS, episodes: int = EPISODES,
             steps: int = STEPS) -> dict:
    return {"name": f"fleet-{uavs}", "mode": 0, "runs": runs, "episodes": episodes, "steps": steps,
            "world": {"grid": grid, "regions": regions}, "uav": {"count": uavs}}


def large_scenario(uavs: int, episodes: int = LARGE_EPISODES, steps: int = STEPS) -> dict:
    """One run on a world with one 10x10-cell region per UAV (at least)."""
    side = int(np.ceil(np.sqrt(uavs)))
    return scenario(uavs, grid=10 * side, regions=side * side, runs=1, episodes=episodes, steps=steps)


def time_allocation(s: dict) -> float:
    """Seconds for the first allocation of one lane, as the engine makes it."""
    from uavsim.api import open_session
    from uavsim.engine.emergency_centre import allocate
    from uavsim.engine.batch import build_world
    from uavsim.plugin.registry import choose
    from uavsim.physics.ratemap import RateModel
    from uavsim.plugin.protocol import Situation

    sess = open_session(s, {}, ())
    w = build_world(sess.scenario)
    chosen = choose(sess.registry, sess.scenario)
    n = sess.scenario.uav.count
    sit = Situation(region_centres=w.regions.centres(), region_shape=w.regions.shape, priority=w.priority,
                    positions=w.cells, energy=w.energy, alive=np.ones(n, bool), pt=w.nodes["pt"],
                    pr=w.nodes["pr"], ec=w.nodes["ec"], h_uav=w.radio.h_uav,
                    flight_cost=sess.scenario.energy.flight_j, rng=np.random.default_rng(0),
                    rates=RateModel(w.radio, w.nodes["pt"], w.nodes["pr"], w.nodes["ec"]))
    allocate(sit, chosen)  # loads the compiled allocation kernels
    t0 = time.perf_counter()
    allocate(sit, chosen)
    return time.perf_counter() - t0


def measure(given: dict) -> dict:
    """In this process: time one allocation and the whole simulation of scenario dict ``given``; peak RSS at
    the end."""
    import resource

    from uavsim.api import open_session, simulate

    s = open_session(given).scenario
    simulate(given, runs=1, episodes=1, steps=2)  # load the compiled slot kernels
    allocation = time_allocation(given)
    _marks.clear()
    t0 = time.perf_counter()
    simulate(given, plugins=[__name__])
    end = time.perf_counter()
    uav_steps = s.runs * s.episodes * s.steps * s.uav.count
    return {
        # a square grid's side and the number of regions, as the table and uav_scaling.csv give them
        "uavs": s.uav.count, "grid": s.world.grid[0], "regions": s.world.regions[0] * s.world.regions[1],
        "steps": s.steps, "runs": s.runs, "episodes": s.episodes, "allocation_s": allocation,
        "wall_s": end - t0, "s_per_episode": (end - t0) / (s.runs * s.episodes),
        "ns_per_uav_step": _marks["slots"] / uav_steps * 1e9,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,  # Linux: KiB
    }


def measure_in_child(given: dict) -> dict:
    """:func:`measure` of scenario dict ``given`` in a fresh interpreter: its own peak memory, no state shared
    with other sizes."""
    code = "import json, sys; from uavsim.paper.fleetscale import measure; print(json.dumps(measure(json.loads(sys.argv[1]))))"
    proc = subprocess.run([sys.executable, "-c", code, json.dumps(given)], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"fleet size {given['uav']['count']} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fitted_slope(x, y) -> float:
    """Least-squares slope of ``log y`` against ``log x``: the exponent of a power law."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def uav_scaling(sizes=SIZES, quick: bool = False, progress=None, rounds: int | None = None, large: bool = False,
                **overrides) -> list[dict]:
    """Measure every fleet size, each in a fresh process, in ``rounds`` interleaved rounds (default 3;
    ``quick``: one round of 2 episodes instead of 10). The host's speed drifts while the sizes run one
    after the other: each timing is the best of the rounds, the peak memory the largest.
    ``large``: each size on its own world of one region per UAV (:func:`large_scenario`; ``quick``: 1 episode)."""
    episodes, rounds = (2, rounds or 1) if quick else (EPISODES, rounds or 3)
    best: dict[int, dict] = {}
    for _ in range(rounds):
        for n in sizes:
            s = large_scenario(n, 1 if quick else LARGE_EPISODES, **overrides) if large else \
                scenario(n, episodes=episodes, **overrides)
            row = measure_in_child(s)
            if n in best:
                old = best[n]
                row.update({k: min(row[k], old[k]) for k in ("allocation_s", "wall_s", "s_per_episode",
                                                              "ns_per_uav_step")},
                           peak_rss_mb=max(row["peak_rss_mb"], old["peak_rss_mb"]))
            best[n] = {**row, "rounds": best.get(n, {}).get("rounds", 0) + 1}
            if progress:
                progress(best[n])
    return [best[n] for n in sizes]


def format_uav_table(rows: list[dict]) -> str:
    head = ("UAVs", "grid", "regions", "steps", "alloc s", "s/episode", "ns/UAV-step", "peak RSS MB")
    lines = ["  ".join(f"{h:>11}" for h in head)]
    for r in rows:
        lines.append("  ".join(f"{v:>11}" for v in (
            r["uavs"], f"{r['grid']}x{r['grid']}", r["regions"], r["steps"], f"{r['allocation_s']:.4f}",
            f"{r['s_per_episode']:.4f}", f"{r['ns_per_uav_step']:.1f}", f"{r['peak_rss_mb']:.0f}")))
    r0 = rows[0]
    lines.append("")
    lines.append(f"each size in a fresh process, best of {r0['rounds']} interleaved rounds, mode 0, {r0['runs']} runs x "
                 f"{r0['episodes']} episodes x {r0['steps']} steps; fitted slope of s/episode against UAVs (log-log): "
                 f"{fitted_slope([r['uavs'] for r in rows], [r['s_per_episode'] for r in rows]):.2f}")
    by = {r["uavs"]: r for r in rows}
    if 100 in by and 1000 in by:
        lines.append(f"100 -> 1000 UAVs: {by[1000]['s_per_episode'] / by[100]['s_per_episode']:.1f}x the time, "
                     f"ns/UAV-step {by[100]['ns_per_uav_step']:.1f} -> {by[1000]['ns_per_uav_step']:.1f}")
    return "\n".join(lines)


def format_large_table(rows: list[dict]) -> str:
    """The large fleets: each on its own world; the allocation's fitted exponent in k, and ns/UAV-step from the first size."""
    lines = [format_uav_table(rows).split("\n\n")[0], ""]
    k = [r["uavs"] - 1 for r in rows]
    lines.append(f"one 10x10-cell region per UAV, one run x {rows[0]['episodes']} episodes x {rows[0]['steps']} steps, "
                 f"best of {rows[0]['rounds']} rounds; allocation time against k = N - 1 (log-log): fitted exponent "
                 f"{fitted_slope(k, [r['allocation_s'] for r in rows]):.2f}")
    first, last = rows[0], rows[-1]
    lines.append(f"{first['uavs']} -> {last['uavs']} UAVs: ns/UAV-step {first['ns_per_uav_step']:.1f} -> "
                 f"{last['ns_per_uav_step']:.1f} ({100 * (last['ns_per_uav_step'] / first['ns_per_uav_step'] - 1):+.0f}%)")
    return "\n".join(lines)


def allocation_figure(rows: list[dict], out) -> list[str]:
    """Log-log figure of the allocation's seconds against k = N - 1, with its fitted exponent (``out``: a folder)."""
    from pathlib import Path

    from uavsim.paper.paperfigs import loglog

    k = [r["uavs"] - 1 for r in rows]
    y = [r["allocation_s"] for r in rows]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return loglog(out, "allocation_scaling", k, y, xlabel="sensing UAVs k", ylabel="allocation seconds",
                  slope=fitted_slope(k, y),
                  extra=[("s_per_episode", [r["s_per_episode"] for r in rows]),
                         ("ns_per_uav_step", [r["ns_per_uav_step"] for r in rows]),
                         ("peak_rss_mb", [r["peak_rss_mb"] for r in rows])])


def scaling_figure(rows: list[dict], out) -> list[str]:
    """Log-log figure of seconds per episode against fleet size, with its fitted slope (``out``: a folder)."""
    from pathlib import Path

    from uavsim.paper.paperfigs import loglog

    x = [r["uavs"] for r in rows]
    y = [r["s_per_episode"] for r in rows]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return loglog(out, "uav_scaling", x, y, xlabel="UAVs", ylabel="seconds per episode", slope=fitted_slope(x, y),
                  extra=[("ns_per_uav_step", [r["ns_per_uav_step"] for r in rows]),
                         ("allocation_s", [r["allocation_s"] for r in rows]),
                         ("peak_rss_mb", [r["peak_rss_mb"] for r in rows])])
