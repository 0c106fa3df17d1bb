"""Results of a simulation: per run x episode x UAV rows, and how they are written."""

from __future__ import annotations

import io
from itertools import repeat
from dataclasses import dataclass, field

import numpy as np

from uavsim.io.atomic import atomic_write
from uavsim.io.columns import COLUMNS, CSV_METRICS
from uavsim.io.csvcells import Writer
from uavsim.plugin.protocol import EpisodeRecord

#: Columns of ``allocations.csv`` and ``events.csv``.
ALLOCATION_COLUMNS = ("mode", "time", "run", "uav", "role", "region", "energy", "hops")
EVENT_COLUMNS = ("mode", "time", "run", "kind", "details", "dynamicity", "reallocated")


class ResultError(RuntimeError):
    """A non-finite value in a result: a bug, never written (the command exits 1)."""


def _finite(values, what: str, label: str, where: str) -> None:
    arr = np.asarray(values, dtype=float)
    if arr.size and not np.isfinite(arr).all():
        bad = float(arr.ravel()[~np.isfinite(arr.ravel())][0])
        raise ResultError(f"{what} of mode {label} is {bad!r} ({where}): a non-finite result is a bug; "
                          "nothing of it was written")


def roles_of(r: EpisodeRecord) -> np.ndarray:
    """Each UAV's role, ``(lanes, uavs)``: ``relay`` or ``sensing``; in dynamic scenarios also ``idle`` (no task)
    or ``failed``."""
    failed = r.failed if r.failed is not None else np.zeros(r.is_relay.shape, dtype=bool)
    return np.where(r.is_relay, "relay", np.where(r.region >= 0, "sensing", np.where(failed, "failed", "idle")))


def _time(t):
    """Slot times are whole numbers: write them as such."""
    t = float(t)
    return int(t) if t.is_integer() else t


@dataclass
class Results:
    """Rows of ``episodes.csv`` for one or several strategy sets (modes)."""

    scenario: dict
    labels: list[str] = field(default_factory=list)  # mode labels in output order
    columns: tuple = COLUMNS  # of episodes.csv: the core ones, then those plugins add
    strategies: dict[str, dict] = field(default_factory=dict)  # label -> point -> {name, plugin}
    rows: dict[tuple, tuple] = field(default_factory=dict)  # (label index, run, episode, uav) -> row
    allocations: dict[tuple, tuple] = field(default_factory=dict)  # (label index, run, seq) -> row
    events: dict[tuple, tuple] = field(default_factory=dict)  # (label index, run, seq) -> row
    timeline: dict[tuple, np.ndarray] = field(default_factory=dict)  # (label, run) -> sum throughput per slot

    def index(self, label: str) -> int:
        """The output position of mode ``label`` (registered on first use)."""
        if label not in self.labels:
            self.labels.append(label)
        return self.labels.index(label)

    def add_allocation(self, label: str, row: tuple) -> None:
        """``row = (time, run, uav, role, region, energy, hops)``."""
        li = self.index(label)
        _finite([row[5]], "an allocation's energy", label, f"run {row[1]}, time {row[0]}")
        row = (_time(row[0]), *row[1:])
        self.allocations[(li, row[1], len(self.allocations))] = (label, *row)

    def add_event(self, label: str, row: tuple) -> None:
        """``row = (time, run, kind, details, dynamicity, reallocated)``."""
        li = self.index(label)
        row = (_time(row[0]), *row[1:])
        self.events[(li, row[1], len(self.events))] = (label, *row)

    def _ordered(self, table: dict) -> list[tuple]:
        # Within a run, rows keep the order they happened in, whatever the batching.
        return [table[k] for k in sorted(table, key=lambda k: (k[0], k[1], table[k][1], k[2]))]

    def write_table(self, f, name: str) -> None:
        w = Writer(f)
        w.writerow(ALLOCATION_COLUMNS if name == "allocations" else EVENT_COLUMNS)
        w.writerows(self._ordered(self.allocations if name == "allocations" else self.events))

    def save_table(self, path, name: str) -> None:
        atomic_write(path, lambda f: self.write_table(f, name))

    def add(self, label: str, r: EpisodeRecord, extra=()) -> None:
        """The rows of an episode; ``extra`` holds the plugin columns' values (see ``columns``), one list each."""
        li = self.index(label)
        for m in CSV_METRICS:
            if m.kind == "float":
                _finite(getattr(r, m.name), m.name, label, f"runs {[int(x) for x in r.runs]}, episode {int(r.episode)}")
        lanes, uavs = r.is_relay.shape
        # Whole columns to Python lists at once: a conversion per value would cost more than the episode.
        run = np.repeat(np.asarray(r.runs, dtype=np.int64), uavs).tolist()
        uav = np.tile(np.arange(uavs), lanes).tolist()
        values = [np.asarray(getattr(r, m.name), dtype=np.float64 if m.kind == "float" else np.int64).ravel().tolist()
                  for m in CSV_METRICS]
        roles = roles_of(r).ravel().tolist()
        e = r.episode
        self.rows.update(((li, row[1], e, row[3]), row)
                         for row in zip(repeat(label), run, repeat(e), uav, roles, *values))
        if extra:
            for (key, row), *more in zip(((k, self.rows[k]) for k in ((li, ru, e, u) for ru, u in zip(run, uav))),
                                         *extra):
                self.rows[key] = row + tuple(more)

    def add_rows(self, label: str, rows, allocations=(), events=(), timeline=()) -> None:
        """Rows computed elsewhere (a worker process) for mode ``label``."""
        li = self.labels.index(label)
        self.rows.update(((li, row[1], row[2], row[3]), tuple(row)) for row in rows)
        for row in allocations:
            self.add_allocation(label, tuple(row[1:]))
        for row in events:
            self.add_event(label, tuple(row[1:]))
        for run, series in timeline:
            _finite(series, "the throughput timeline", label, f"run {run}")
            self.timeline[(label, run)] = series

    def sorted_rows(self) -> list[tuple]:
        return [self.rows[k] for k in sorted(self.rows)]

    def csv_text(self) -> str:
        buf = io.StringIO()
        self.write_csv(buf)
        return buf.getvalue()

    def write_csv(self, f) -> None:
        w = Writer(f)
        w.writerow(self.columns)
        w.writerows(self.sorted_rows())

    def save_csv(self, path) -> None:
        atomic_write(path, self.write_csv)

    def to_pandas(self):
        """The rows of ``episodes.csv`` as a pandas DataFrame: the same columns, order and values."""
        from uavsim.io.dataset import table

        return table(self.columns, self.sorted_rows()).to_pandas()

    def save_parquet(self, path) -> None:
        """The rows of ``episodes.csv`` as one Parquet file (``--format parquet``), atomically."""
        from uavsim.io.dataset import table, write_parquet

        write_parquet(path, table(self.columns, self.sorted_rows()))

    def column(self, name: str, label: str | None = None) -> np.ndarray:
        """One column as an array ``(runs, episodes, uavs)`` for mode ``label`` (default: the first)."""
        label = self.labels[0] if label is None else str(label)
        li = self.labels.index(label)
        ci = self.columns.index(name)
        keys = [k for k in self.rows if k[0] == li]
        runs = sorted({k[1] for k in keys})
        eps = sorted({k[2] for k in keys})
        uavs = sorted({k[3] for k in keys})
        out = np.empty((len(runs), len(eps), len(uavs)), dtype=object if name == "role" else float)
        # Positions by dict: list.index per row would make this quadratic in the UAVs.
        at_run, at_ep, at_uav = ({v: i for i, v in enumerate(x)} for x in (runs, eps, uavs))
        for k in keys:
            out[at_run[k[1]], at_ep[k[2]], at_uav[k[3]]] = self.rows[k][ci]
        return out
