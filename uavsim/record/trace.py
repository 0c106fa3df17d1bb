"""Per-slot traces (``--trace``): every UAV of every run in every slot, streamed to CSV.

An observer plugin on ``uavsim_slot_end``; the engine only calls that hook
when some plugin implements it, so without ``--trace`` a run keeps nothing
per slot. The file is written to a temporary name and renamed when complete.
"""

from __future__ import annotations

import csv
import os
import tempfile
from pathlib import Path

import numpy as np

from uavsim.plugin.hookspec import hookimpl
from uavsim.io import safepath
from uavsim.io.atomic import file_mode
from uavsim.io.csvcells import safe_text
from uavsim.physics.topology import local_cells

COLUMNS = ("mode", "run", "episode", "slot", "time", "uav", "role", "x", "y", "action", "moved", "sent",
           "rate", "reward", "energy", "alive")


#: The file the trace streams to in an output folder, and the observer's plugin name.
FILE, PLUGIN = "trace.csv", "uavsim.record.trace"


class SlotTrace:
    """Stream one CSV row per UAV per slot to ``path``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        safepath.no_link(self.path, "writes the trace")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        os.fchmod(fd, file_mode())  # readable as the umask says, like every output
        self.file = os.fdopen(fd, "w", encoding="utf-8", newline="")
        self.writer = csv.writer(self.file, lineterminator="\n")
        self.writer.writerow(COLUMNS)
        self.episode = 0
        self.rows = 0

    @hookimpl
    def uavsim_episode_start(self, batch, episode):
        self.episode = episode
        self.cells = local_cells(batch.regions.shape)
        self.origins = batch.regions.origins()[batch.region]  # (lanes, uavs, 2)

    @hookimpl
    def uavsim_slot_end(self, batch, slot):
        cells = self.origins + self.cells[slot.state]
        role = np.where(batch.is_relay, "relay", "sensing")
        label = safe_text(batch.label)  # a label that looks like a formula is written as text
        for lane, run in enumerate(batch.runs):
            for u in range(batch.uavs):
                self.writer.writerow((
                    label, run, self.episode, slot.slot, repr(float(slot.time)), u, role[lane, u],
                    int(cells[lane, u, 0]), int(cells[lane, u, 1]), int(slot.action[lane, u]),
                    int(slot.moved[lane, u]), int(slot.sent[lane, u]), repr(float(slot.rate[lane, u])),
                    repr(float(slot.reward[lane, u])), repr(float(slot.energy[lane, u])),
                    int(slot.alive[lane, u]),
                ))
        self.rows += batch.lanes * batch.uavs

    def close(self) -> None:
        """Finish the file and give it its name."""
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        """Drop the unfinished file."""
        self.file.close()
        try:
            os.unlink(self.tmp)
        except FileNotFoundError:
            pass
