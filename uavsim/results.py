"""Results of a simulation: per run x episode x UAV rows, and how they are written."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field

import numpy as np

from .metrics import COLUMNS, EpisodeRecord
from .output import atomic_write


def _cell(v) -> str:
    # repr gives the shortest string that round-trips: stable bytes, no lost digits.
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


@dataclass
class Results:
    """Rows of ``episodes.csv`` for one or several strategy sets (modes)."""

    scenario: dict
    labels: list[str] = field(default_factory=list)  # mode labels in output order
    strategies: dict[str, dict] = field(default_factory=dict)  # label -> point -> {name, plugin}
    rows: dict[tuple, tuple] = field(default_factory=dict)  # (label index, run, episode, uav) -> row

    def add(self, label: str, r: EpisodeRecord) -> None:
        li = self.labels.index(label)
        lanes, uavs = r.is_relay.shape
        for lane in range(lanes):
            run = int(r.runs[lane])
            for u in range(uavs):
                self.rows[(li, run, r.episode, u)] = (
                    label, run, r.episode, u, "relay" if r.is_relay[lane, u] else "sensing",
                    int(r.region[lane, u]), float(r.throughput[lane, u]), float(r.reward[lane, u]),
                    int(r.moves[lane, u]), int(r.transmissions[lane, u]), float(r.energy_start[lane, u]),
                    float(r.energy_75[lane, u]), float(r.energy_end[lane, u]),
                    float(r.consumption_rate[lane, u]), int(r.lifetime[lane, u]),
                )

    def add_rows(self, label: str, rows) -> None:
        """Rows computed elsewhere (a worker process) for mode ``label``."""
        li = self.labels.index(label)
        for row in rows:
            self.rows[(li, row[1], row[2], row[3])] = tuple(row)

    def sorted_rows(self) -> list[tuple]:
        return [self.rows[k] for k in sorted(self.rows)]

    def csv_text(self) -> str:
        buf = io.StringIO()
        self.write_csv(buf)
        return buf.getvalue()

    def write_csv(self, f) -> None:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS)
        for row in self.sorted_rows():
            w.writerow([_cell(v) for v in row])

    def save_csv(self, path) -> None:
        atomic_write(path, self.write_csv)

    def column(self, name: str, label: str | None = None) -> np.ndarray:
        """One column as an array ``(runs, episodes, uavs)`` for mode ``label`` (default: the first)."""
        label = self.labels[0] if label is None else str(label)
        li = self.labels.index(label)
        ci = COLUMNS.index(name)
        keys = [k for k in self.rows if k[0] == li]
        runs = sorted({k[1] for k in keys})
        eps = sorted({k[2] for k in keys})
        uavs = sorted({k[3] for k in keys})
        out = np.empty((len(runs), len(eps), len(uavs)), dtype=object if name == "role" else float)
        for k in keys:
            out[runs.index(k[1]), eps.index(k[2]), uavs.index(k[3])] = self.rows[k][ci]
        return out
