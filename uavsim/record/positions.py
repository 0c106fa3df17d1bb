"""The positions record (``run --positions``): where every UAV is, every K slots, for ``uavsim animate``.

An observer plugin on ``uavsim_slot_end`` and ``uavsim_allocation``. It keeps,
per run and every ``every`` slots: each UAV's cell, role, life and remaining
flight, the region priorities, PT/PR/EC, the sum throughput per slot (mean
over the K slots) and, for a disaster model that offers ``hazard()``, the
hazard grid; and every re-allocation flight (from, to, slots). That is a few
hundred bytes per frame, against one ``trace.csv`` row per UAV per slot.

Being a slot observer, it turns the fused slot end off (:mod:`uavsim.engine.fusion`):
same results, a slower run. It is registered only when ``--positions`` is asked.

Each run is written, when its last episode ends, to ``OUT/.partial/`` (so
``--resume`` keeps it, and worker processes can write their own runs); the
command then merges the runs into ``OUT/positions.npz``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from uavsim.plugin.hookspec import hookimpl
from uavsim.io import safepath
from uavsim.io.atomic import atomic_savez
# The file, its role codes and flight columns are those its reader checks.
from uavsim.io.positions_file import FILE, FLIGHT_COLUMNS, ROLES
from uavsim.physics.topology import local_cells
from uavsim.scenario.schema import Scenario


def _part(out: Path, label: str, run: int) -> Path:
    return Path(out) / ".partial" / f"positions-mode-{label}-run-{run}.npz"


class PositionRecord:
    """Collect the frames of every lane of the batches it sees; write each run when it ends."""

    def __init__(self, out: str | Path, every: int) -> None:
        self.out, self.every = Path(out), int(every)

    @hookimpl
    def uavsim_allocation(self, batch, time, allocations):
        if batch is not getattr(self, "batch", None):  # the first allocation of a new batch
            self._begin(batch)
        # Every lane at once (time 0; lanes may share one Allocation object), or one lane re-allocated.
        lanes = range(batch.lanes) if len(allocations) == batch.lanes else \
            [next(i for i, x in enumerate(batch.allocations) if x is a) for a in allocations]
        for lane, a in zip(lanes, allocations):
            before = self.last_cells[lane]
            for u in np.flatnonzero(a.hops > 0):
                self.flights[lane].append((int(time), int(u), *map(int, before[u]), *map(int, a.cells[u]),
                                           int(batch.flight[lane, u])))
            self.last_cells[lane] = self._cells(batch)[lane]

    def _begin(self, batch) -> None:
        n, uavs = batch.lanes, batch.uavs
        self.batch = batch
        self.local = local_cells(batch.regions.shape)
        self.origins = batch.regions.origins()
        # Every frame's arrays allocated once, lanes first: a frame is a few slice assignments.
        count = batch.scenario.episodes * batch.steps // self.every
        grid = tuple(batch.regions.grid)
        self.frames = {
            "time": np.zeros(count, dtype=np.int32), "cells": np.zeros((n, count, uavs, 2), dtype=np.int16),
            "role": np.zeros((n, count, uavs), dtype=np.int8), "alive": np.zeros((n, count, uavs), dtype=bool),
            "flight": np.zeros((n, count, uavs), dtype=np.int16),
            "priority": np.zeros((n, count, batch.priority.shape[1]), dtype=np.float32),
            "nodes": np.zeros((n, count, 3, 3), dtype=np.float32), "sum_rate": np.zeros((n, count)),
        }
        self.hazards = batch.hazards
        if self.hazards:
            self.frames["hazard"] = np.zeros((n, count, *grid), dtype=np.int8)
        self.frame = 0
        self.flights = [[] for _ in range(n)]
        self.rate_sum = np.zeros(n)
        self.rate_slots = 0
        # Where the UAVs stood before the first allocation: their initial draw (joiners: nowhere yet).
        self.last_cells = np.zeros((n, uavs, 2), dtype=np.int64)
        self.last_cells[:, :len(batch.start_cells)] = batch.start_cells

    def _cells(self, batch) -> np.ndarray:
        inside = self.origins[np.maximum(batch.region, 0)] + self.local[batch.state]
        return np.where((batch.region >= 0)[..., None], inside, batch.home)

    @hookimpl
    def uavsim_slot_end(self, batch, slot):
        self.rate_sum += slot.rate.sum(axis=1)
        self.rate_slots += 1
        done = int(slot.time)  # slots completed in the mission
        cells = self.last_cells = self._cells(batch)  # where a re-allocation flight would start
        if done % self.every:
            return
        self.capture(batch, self.frame, done, cells, self.rate_sum / self.rate_slots)
        self.frame += 1
        self.rate_sum[:] = 0.0
        self.rate_slots = 0

    def capture(self, batch, k: int, done: int, cells, sum_rate) -> None:
        """Frame ``k``: the batch as it is after ``done`` mission slots, UAVs at ``cells``."""
        f = self.frames
        f["time"][k] = done
        f["cells"][:, k] = cells
        f["role"][:, k] = np.select([~batch.joined, batch.is_relay, batch.region >= 0, batch.failed], [0, 3, 2, 4], 1)
        f["alive"][:, k] = batch.alive
        f["flight"][:, k] = batch.flight
        f["priority"][:, k] = batch.priority
        for lane, nodes in enumerate(batch.nodes):
            f["nodes"][lane, k] = (nodes["pt"], nodes["pr"], nodes["ec"])
        f["sum_rate"][:, k] = sum_rate
        for lane, hazard in enumerate(self.hazards):
            f["hazard"][lane, k] = hazard()

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        if episode + 1 < batch.scenario.episodes:
            return
        for lane, run in enumerate(batch.runs):
            arrays = {k: (v if k == "time" else v[lane]) for k, v in self.frames.items()}
            arrays["flights"] = np.asarray(self.flights[lane], dtype=np.int64).reshape(-1, len(FLIGHT_COLUMNS))
            atomic_savez(_part(self.out, batch.label, run), arrays)

    @hookimpl
    def uavsim_write_outputs(self, out, results, scenario):
        """The runs' records, resumed ones included (their part files stay until the end), in one file."""
        return [merge(out, results.labels[0], range(scenario.runs), self.every, scenario)]


def merge(out: str | Path, label: str, runs, every: int, scenario: Scenario) -> str:
    """Gather the runs' records into ``OUT/positions.npz``; return its name.

    ``meta`` (a JSON string) says what the arrays are: the grid, the regions,
    the schedule, ``every``, the mode, the runs, the role codes.
    """
    out = Path(out)
    arrays = {}
    for run in runs:
        with safepath.open_file(_part(out, label, run), "rb", "keeps finished runs") as f, \
                np.load(f, allow_pickle=False) as z:
            arrays.update({f"run{run}_{k}": z[k] for k in z.files})
    w = scenario.world
    meta = {"mode": label, "runs": list(runs), "every": every, "grid": list(w.grid),
            "regions": list(w.regions), "steps": scenario.steps, "episodes": scenario.episodes,
            "disaster": scenario.disaster.model, "name": scenario.name, "roles": list(ROLES),
            "flight_columns": list(FLIGHT_COLUMNS)}
    arrays["meta"] = np.array(json.dumps(meta))
    atomic_savez(out / FILE, arrays)
    return FILE
