"""The positions record (``run --positions``): where every UAV is, every K slots, for ``uavsim animate``.

An observer plugin on ``uavsim_slot_end`` and ``uavsim_allocation``. It keeps,
per run and every ``every`` slots: each UAV's cell, role, life and remaining
flight, the region priorities, PT/PR/EC, the sum throughput per slot (mean
over the K slots) and, for a disaster model that offers ``hazard()``, the
hazard grid; and every re-allocation flight (from, to, slots). That is a few
hundred bytes per frame, against one ``trace.csv`` row per UAV per slot.

Being a slot observer, it turns the fused slot end off (:mod:`uavsim.fusion`):
same results, a slower run. It is registered only when ``--positions`` is asked.

Each run is written, when its last episode ends, to ``OUT/.partial/`` (so
``--resume`` keeps it, and worker processes can write their own runs); the
command then merges the runs into ``OUT/positions.npz``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import fleet
from .hookspec import hookimpl
from .output import atomic_savez
from .topology import local_cells

FILE = "positions.npz"
#: Role codes of the record: a UAV that has not joined yet is ``absent``.
ROLES = ("absent", "idle", "sensing", "relay", "failed")
#: Columns of a run's ``flights`` array: one row per UAV flown by an allocation.
FLIGHT_COLUMNS = ("time", "uav", "from_x", "from_y", "to_x", "to_y", "slots")
FIELDS = ("time", "cells", "role", "alive", "flight", "priority", "nodes", "sum_rate", "hazard")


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
        for a in allocations:
            lane = next(i for i, x in enumerate(batch.allocations) if x is a)
            before = self.last_cells[lane]
            for u in np.flatnonzero(a.hops > 0):
                self.flights[lane].append((int(time), int(u), *map(int, before[u]), *map(int, a.cells[u]),
                                           int(batch.I[fleet.FLIGHT, lane, u])))
            self.last_cells[lane] = self._cells(batch)[lane]

    def _begin(self, batch) -> None:
        n = batch.lanes
        self.batch = batch
        self.local = local_cells(batch.world.regions.shape)
        self.origins = batch.world.regions.origins()
        self.frames = [{k: [] for k in FIELDS} for _ in range(n)]
        self.flights = [[] for _ in range(n)]
        self.rate_sum = np.zeros(n)
        self.rate_slots = 0
        # Where the UAVs stood before the first allocation: their initial draw (joiners: nowhere yet).
        self.last_cells = np.zeros((n, batch.uavs, 2), dtype=np.int64)
        self.last_cells[:, :len(batch.world.cells)] = batch.world.cells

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
        role = np.select([~batch.joined, batch.is_relay, batch.region >= 0, batch.failed], [0, 3, 2, 4], 1)
        hazards = [getattr(m, "hazard", None) for m in getattr(batch, "disasters", [])]
        for lane in range(batch.lanes):
            f = self.frames[lane]
            f["time"].append(done)
            f["cells"].append(cells[lane].astype(np.int16))
            f["role"].append(role[lane].astype(np.int8))
            f["alive"].append(batch.alive[lane].copy())
            f["flight"].append(batch.I[fleet.FLIGHT, lane].astype(np.int16))
            f["priority"].append(batch.priority[lane].astype(np.float32))
            nodes = batch.nodes[lane]
            f["nodes"].append(np.stack([nodes["pt"], nodes["pr"], nodes["ec"]]).astype(np.float32))
            f["sum_rate"].append(self.rate_sum[lane] / self.rate_slots)
            if hazards and hazards[lane] is not None:
                f["hazard"].append(np.asarray(hazards[lane](), dtype=np.int8))
        self.rate_sum[:] = 0.0
        self.rate_slots = 0

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        if episode + 1 < batch.scenario["episodes"]:
            return
        for lane, run in enumerate(batch.runs):
            f = self.frames[lane]
            arrays = {k: np.asarray(v) for k, v in f.items() if v}
            arrays["flights"] = np.asarray(self.flights[lane], dtype=np.int64).reshape(-1, len(FLIGHT_COLUMNS))
            atomic_savez(_part(self.out, batch.label, run), arrays)


def merge(out: str | Path, label: str, runs, every: int, scenario: dict) -> str:
    """Gather the runs' records into ``OUT/positions.npz``; return its name.

    ``meta`` (a JSON string) says what the arrays are: the grid, the regions,
    the schedule, ``every``, the mode, the runs, the role codes.
    """
    out = Path(out)
    arrays = {}
    for run in runs:
        with np.load(_part(out, label, run)) as z:
            arrays.update({f"run{run}_{k}": z[k] for k in z.files})
    w = scenario["world"]
    meta = {"mode": label, "runs": list(runs), "every": every, "grid": list(w["grid"]),
            "regions": list(w["regions"]), "steps": scenario["steps"], "episodes": scenario["episodes"],
            "disaster": scenario["disaster"]["model"], "name": scenario["name"], "roles": list(ROLES),
            "flight_columns": list(FLIGHT_COLUMNS)}
    arrays["meta"] = np.array(json.dumps(meta))
    atomic_savez(out / FILE, arrays)
    return FILE
