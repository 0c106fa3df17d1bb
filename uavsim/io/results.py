"""Results of a simulation: per run x episode x UAV rows, and how they are written.

The rows of ``episodes.csv`` are kept by column (:mod:`uavsim.io.episode_blocks`): one block of numpy
arrays per episode record or worker payload, about 81 B per row, and every writer (CSV, Parquet,
pandas, :meth:`Results.column`) reads those columns.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from itertools import repeat
from types import MappingProxyType

import numpy as np

from uavsim.io import allocation_blocks as ab
from uavsim.io import episode_blocks as eb
from uavsim.io.atomic import atomic_write
from uavsim.io.columns import COLUMNS, CSV_METRICS
from uavsim.io.csvcells import Writer, safe_text
from uavsim.plugin.protocol import EpisodeRecord
from uavsim.scenario.schema import Scenario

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
    return eb.role_text(role_codes(r))


def role_codes(r: EpisodeRecord) -> np.ndarray:
    """:func:`roles_of` as int8 codes into :data:`uavsim.io.episode_blocks.ROLES`."""
    failed = r.failed if r.failed is not None else np.zeros(r.is_relay.shape, dtype=bool)
    return np.where(r.is_relay, eb.RELAY, np.where(r.region >= 0, eb.SENSING,
                                                       np.where(failed, eb.FAILED, eb.IDLE))).astype(np.int8)


_time = ab.slot_time  # slot times are whole numbers: written as such


@dataclass
class Results:
    """Rows of ``episodes.csv`` for one or several strategy sets (modes)."""

    scenario: Scenario
    labels: list[str] = field(default_factory=list)  # mode labels in output order
    columns: tuple = COLUMNS  # of episodes.csv: the core ones, then those plugins add
    strategies: dict[str, dict] = field(default_factory=dict)  # label -> point -> {name, plugin}
    names: dict[str, str] = field(default_factory=dict)  # label -> its legend name (uavsim.plugin.modenames)
    events: dict[tuple, tuple] = field(default_factory=dict)  # (label index, run, seq) -> row
    timeline: dict[tuple, np.ndarray] = field(default_factory=dict)  # (label, run) -> sum throughput per slot
    # label index -> the episode rows' blocks, in the order they were added (uavsim.io.episode_blocks)
    blocks: dict[int, list] = field(default_factory=dict, repr=False, compare=False)
    # (label index, block) of allocations.csv's rows, in the order they were added (uavsim.io.allocation_blocks)
    allocation_blocks: list = field(default_factory=list, repr=False, compare=False)

    def index(self, label: str) -> int:
        """The output position of mode ``label`` (registered on first use)."""
        if label not in self.labels:
            self.labels.append(label)
        return self.labels.index(label)

    def add_allocation(self, label: str, row: tuple) -> None:
        """One row of ``allocations.csv``: ``row = (time, run, uav, role, region, energy, hops)`` (slow: tests)."""
        self._add_allocation_block(label, ab.from_rows([row]))

    def add_allocations(self, label: str, time, run: int, *, uav, is_relay, region, failed, energy, hops) -> None:
        """An allocation's rows, one per UAV in ``uav`` (arrays in its order): each UAV's role by the rule of
        :func:`role_codes`, its region, energy after the flight and hops."""
        is_relay, region = np.asarray(is_relay, dtype=bool), np.asarray(region)
        role = np.where(is_relay, eb.RELAY, np.where(region >= 0, eb.SENSING, np.where(failed, eb.FAILED, eb.IDLE)))
        self._add_allocation_block(label, ab.make(time=time, run=run, uav=uav, role=role, region=region,
                                                  energy=energy, hops=hops))

    def _add_allocation_block(self, label: str, block) -> None:
        li = self.index(label)
        if len(block):
            energy, run, time = block.columns[5], block.columns[1], block.columns[0]
            bad = np.flatnonzero(~np.isfinite(energy))
            where = f"run {int(run[bad[0]])}, time {_time(time[bad[0]])}" if len(bad) else ""
            _finite(energy, "an allocation's energy", label, where)
        self.allocation_blocks.append((li, block))

    def allocation_rows(self) -> list[tuple]:
        """The rows of ``allocations.csv`` in its order: ``(mode, time, run, uav, role, region, energy, hops)``."""
        return ab.ordered_rows(self.labels, self.allocation_blocks)

    def iter_allocation_rows(self):
        """:meth:`allocation_rows` one at a time (a few thousand made at once)."""
        for rows in ab.iter_rows(self.labels, self.allocation_blocks):
            yield from rows

    def packed_allocations(self) -> dict[str, np.ndarray]:
        """Every allocation row as plain arrays (:func:`uavsim.io.allocation_blocks.pack`): a unit's payload,
        whose sink holds one mode."""
        return ab.pack(b for _, b in self.allocation_blocks)

    @property
    def allocations(self):
        """The allocation rows as a read-only mapping ``(label index, run, seq) -> row``, built on each call
        from the columns (slow: for tests and small runs; the writers read the columns)."""
        out, seq = {}, 0
        for li, block in self.allocation_blocks:
            for row in ab.ordered_rows(self.labels, [(li, block)]) if len(block) else ():
                out[(li, row[2], seq)] = row
                seq += 1
        return MappingProxyType(out)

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
        if name == "allocations":
            for rows in ab.iter_rows(self.labels, self.allocation_blocks):
                w.writerows(rows)
        else:
            w.writerows(self._ordered(self.events))

    def save_table(self, path, name: str) -> None:
        atomic_write(path, lambda f: self.write_table(f, name))

    def add(self, label: str, r: EpisodeRecord, extra=()) -> None:
        """The rows of an episode; ``extra`` holds the plugin columns' values (see ``columns``), one
        ``(lanes, uavs)`` array each."""
        li = self.index(label)
        for m in CSV_METRICS:
            if m.kind == "float":
                _finite(getattr(r, m.name), m.name, label, f"runs {[int(x) for x in r.runs]}, episode {int(r.episode)}")
        shape = r.is_relay.shape
        values = tuple(np.array(getattr(r, m.name), dtype=np.float64 if m.kind == "float" else np.int64).reshape(shape)
                       for m in CSV_METRICS)
        self.add_block(li, eb.Block(int(r.episode), np.array(r.runs, dtype=np.int64).reshape(-1), None,
                                        role_codes(r).reshape(shape),
                                        values + tuple(eb.value_column(v, shape) for v in extra)))

    def add_block(self, li: int, block) -> None:
        """One :class:`uavsim.io.episode_blocks.Block` of rows of the mode at output position ``li``."""
        self.blocks.setdefault(li, []).append(block)

    def add_row(self, label: str, row) -> None:
        """One row of ``episodes.csv`` as a tuple (its columns' values, in order): slow, for tests and small tables."""
        row = tuple(row)
        if row[0] != label:
            raise ValueError(f"a row of mode {row[0]!r} added to mode {label!r}")
        role = eb.ROLES.index(row[4])
        self.add_block(self.index(label), eb.Block(int(row[2]), np.array([row[1]], dtype=np.int64),
                                                       np.array([row[3]], dtype=np.int64),
                                                       np.array([[role]], dtype=np.int8),
                                                       tuple(eb.value_column([[v]], (1, 1)) for v in row[5:])))

    def packed(self, label: str | None = None) -> dict[str, np.ndarray]:
        """The rows of mode ``label`` (default: the first) as the plain arrays of
        :func:`uavsim.io.episode_blocks.pack`, in the order they were added: a worker's payload, a checkpoint."""
        li = self.labels.index(self.labels[0] if label is None else label)
        return eb.pack(self.blocks.get(li, []))

    def add_unit(self, label: str, packed, allocations=(), events=(), timeline=()) -> None:
        """What a unit computed elsewhere (a worker process, a checkpoint) gives for mode ``label``: its rows
        packed (:meth:`packed`), its allocations, events and throughput timeline."""
        li = self.labels.index(label)
        for block in eb.unpack(packed):
            self.add_block(li, block)
        if isinstance(allocations, dict):  # a worker's payload: packed_allocations()
            self._add_allocation_block(label, ab.unpack(allocations))
        else:  # a checkpoint's rows (label first), as allocation_rows() gives them
            self._add_allocation_block(label, ab.from_rows(tuple(row[1:]) for row in allocations))
        for row in events:
            self.add_event(label, tuple(row[1:]))
        for run, series in timeline:
            _finite(series, "the throughput timeline", label, f"run {run}")
            self.timeline[(label, run)] = series

    def _pieces(self) -> list[tuple[str, list]]:
        """Every mode's rows in output order: ``(label, pieces)`` by output position, each sorted by (run,
        episode, UAV), a row added twice with its last values."""
        return [(self.labels[li], eb.ordered(self.blocks[li])) for li in sorted(self.blocks)]

    @property
    def rows(self):
        """The rows as a read-only mapping ``(label index, run, episode, uav) -> row tuple``, sorted, built on
        each call from the columns: slow and about 0.6 KB per row, for tests and small runs (the writers and
        :meth:`column` read the columns)."""
        out = {}
        for label, pieces in self._pieces():
            li = self.labels.index(label)
            for p in pieces:
                for row in zip(repeat(label), repeat(p.run), repeat(p.episode), p.uavs.tolist(),
                               eb.role_text(p.role).tolist(), *(v.tolist() for v in p.values)):
                    out[(li, p.run, p.episode, row[3])] = row
        return MappingProxyType(out)

    def sorted_rows(self) -> list[tuple]:
        """The rows as tuples in the order of ``episodes.csv`` (slow, as :attr:`rows`)."""
        return list(self.rows.values())

    def csv_text(self) -> str:
        buf = io.StringIO()
        self.write_csv(buf)
        return buf.getvalue()

    def write_csv(self, f) -> None:
        w = Writer(f)
        w.writerow(self.columns)
        for label, pieces in self._pieces():
            eb.write_rows(w, safe_text(label), pieces)

    def save_csv(self, path) -> None:
        atomic_write(path, self.write_csv)

    def frame(self) -> dict[str, np.ndarray]:
        """The columns of ``episodes.csv`` as arrays ``{name: array}``, in the file's row order (texts as
        object arrays sharing one string per mode or role)."""
        return eb.frame(self.columns, self._pieces())

    def values(self, name: str) -> np.ndarray:
        """One column of ``episodes.csv`` as an array, every mode's rows in the file's order."""
        return self.frame()[name]

    def to_pandas(self):
        """The rows of ``episodes.csv`` as a pandas DataFrame: the same columns, order and values."""
        from uavsim.extras import require
        from uavsim.io.dataset import table

        require("Results.to_pandas()", ("pyarrow", "pandas"))

        return table(self.columns, self.frame()).to_pandas()

    def save_parquet(self, path) -> None:
        """The rows of ``episodes.csv`` as one Parquet file (``--format parquet``), atomically."""
        from uavsim.io.dataset import table, write_parquet

        write_parquet(path, table(self.columns, self.frame()))

    def column(self, name: str, label: str | None = None) -> np.ndarray:
        """One column as an array ``(runs, episodes, uavs)`` for mode ``label`` (default: the first)."""
        label = self.labels[0] if label is None else str(label)
        li = self.labels.index(label)
        ci = self.columns.index(name)
        pieces = eb.ordered(self.blocks.get(li, []))
        runs = sorted({p.run for p in pieces})
        eps = sorted({p.episode for p in pieces})
        uavs = np.unique(np.concatenate([p.uavs for p in pieces])) if pieces else np.empty(0, dtype=np.int64)
        out = np.empty((len(runs), len(eps), len(uavs)), dtype=object if name in ("mode", "role") else float)
        at_run, at_ep = ({v: i for i, v in enumerate(x)} for x in (runs, eps))
        for p in pieces:
            where = out[at_run[p.run], at_ep[p.episode]]
            at = np.searchsorted(uavs, p.uavs)
            where[at] = (label if ci == 0 else p.run if ci == 1 else p.episode if ci == 2 else p.uavs if ci == 3
                         else eb.role_text(p.role) if ci == 4 else p.values[ci - 5])
        return out


def unit_frame(columns, label: str, packed) -> dict[str, np.ndarray]:
    """The columns of a unit's rows (a worker's :meth:`Results.packed`) in the order they were simulated,
    as a sweep writes a unit's file."""
    return eb.frame(columns, [(label, eb.in_order(eb.unpack(packed)))])
