"""``uavsim bench --sweep``: what Dask adds to a sweep, and what a second worker gives.

* **Overhead per unit**: a sweep of tiny units (one run, one episode, 20
  slots) on a one-worker ``LocalCluster``, timed from the first submission to
  the last unit written (Parquet file, checksum, manifest); minus the seconds
  the worker spent simulating (measured in the worker), divided by the units.
* **Speed-up**: the same 40 units of about half a second each on one worker,
  then on two, each cluster started and warmed up (plugins loaded, kernels
  compiled) before the clock starts; the ratio of the two wall times.

The host's speed (:func:`uavsim.paper.bench.host_reference`) and load average
are reported beside the numbers: on a shared machine both move the result.
"""

from __future__ import annotations

import os
import tempfile
import time

from uavsim.scenario.options import RunOptions
from uavsim.paper.bench import host_reference
from uavsim.sweep import cluster
from uavsim.sweep.runner import run_sweep
from uavsim.sweep.spec import build

SPEEDUP_UNITS = 40


def _sweep(units: int, runs: int, episodes: int, steps: int):
    """``units`` points of one mode (a grid of seeds: every unit simulates something different)."""
    return build(None, [f"seed={','.join(str(s) for s in range(1, units + 1))}"], None, [0],
                 RunOptions.of(locals()).overrides())


def _timed(specs: list, workers: int) -> list[dict]:
    """Run each spec on one fresh ``workers``-process LocalCluster, warmed up first; the units' wall and compute."""
    out = []
    with cluster.connect(None, workers) as client, tempfile.TemporaryDirectory() as tmp:
        run_sweep(_sweep(workers, 1, 1, 20), os.path.join(tmp, "warm"), client=client)  # kernels, imports
        for k, spec in enumerate(specs):
            m = run_sweep(spec, os.path.join(tmp, str(k)), client=client, batch=1)
            out.append({"workers": workers, "units": m["units"], "units_wall_s": m["units_wall_s"],
                        "compute_s": m["compute_s"]})
    return out


def sweep_bench(quick: bool = False, progress=None) -> dict:
    load = os.getloadavg()
    reference = host_reference()
    t0 = time.perf_counter()
    units = 10 if quick else SPEEDUP_UNITS
    spec = _sweep(units, 1, 2 if quick else 10, 4000 if quick else 8000)
    tiny, one = _timed([_sweep(20 if quick else 100, 1, 1, 20), spec], 1)
    tiny["overhead_ms_per_unit"] = (tiny["units_wall_s"] - tiny["compute_s"]) / tiny["units"] * 1e3
    if progress:
        progress(f"overhead: {tiny['overhead_ms_per_unit']:.1f} ms per unit ({tiny['units']} units)")
        progress(f"1 worker: {one['units_wall_s']:.2f} s for {units} units")
    two, = _timed([spec], 2)
    if progress:
        progress(f"2 workers: {two['units_wall_s']:.2f} s")
    return {"quick": quick, "overhead": tiny, "one_worker": one, "two_workers": two,
            "speedup": one["units_wall_s"] / two["units_wall_s"], "unit_s": one["compute_s"] / one["units"],
            "total_s": time.perf_counter() - t0, "cores": os.cpu_count(),
            "load_average_before": list(load), "load_average_after": list(os.getloadavg()),
            "host_reference_s": (reference + host_reference()) / 2}


def format_sweep(result: dict) -> str:
    o, one, two = result["overhead"], result["one_worker"], result["two_workers"]
    lb, la = result["load_average_before"], result["load_average_after"]
    return "\n".join([
        f"overhead per unit: {o['overhead_ms_per_unit']:.1f} ms beyond the simulation ({o['units']} tiny units on "
        f"1 worker: {o['units_wall_s']:.2f} s wall, {o['compute_s']:.2f} s simulating)",
        f"speed-up on 2 workers: {result['speedup']:.2f}x ({one['units']} units of {result['unit_s']:.2f} s: "
        f"{one['units_wall_s']:.2f} s on 1 worker, {two['units_wall_s']:.2f} s on 2)",
        f"host: {result['cores']} cores, load average {lb[0]:.2f} before, {la[0]:.2f} after (1 min)",
        f"host reference: {result['host_reference_s']:.3f} s for a pure-Python loop of 1M additions "
        "(before and after; the host's speed varies)",
    ])
