"""The rows of ``allocations.csv`` kept by column: one block of numpy arrays per allocation (or per unit).

A dynamic scenario re-allocates often, and every allocation writes a row per UAV: 1,000 UAVs re-allocated
every 10 slots over 4 runs x 4 episodes x 300 slots gave 405,000 rows, about 1 KB each as tuples in a dict
(the command's peak rose by 400 MB). A block holds a row in 49 B: time, run, UAV, role code, region,
energy and hops, each a column. The rows are made only while they are written, in the file's order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.io.episode_blocks import ROLES, role_text


#: The columns of a block, after the mode (the block's owner knows it), with their types.
FIELDS = ("time", "run", "uav", "role", "region", "energy", "hops")
DTYPES = (np.float64, np.int64, np.int64, np.int8, np.int64, np.float64, np.int64)


@dataclass(frozen=True)
class Block:
    """Rows of one mode's allocations, one value per row in each column of :data:`FIELDS`."""

    columns: tuple  # arrays in the order of FIELDS

    def __len__(self) -> int:
        return len(self.columns[0])


def make(**columns) -> Block:
    """A block from its columns by name (:data:`FIELDS`, all of them); ``time`` and ``run`` may be one value
    for every row."""
    n = len(np.asarray(columns["uav"]).reshape(-1))
    values = [columns[f] for f in FIELDS]
    return Block(tuple(np.broadcast_to(np.asarray(v, dtype=d).reshape(-1) if np.ndim(v) else np.asarray(v, dtype=d),
                                       (n,)).copy() for v, d in zip(values, DTYPES)))


def from_rows(rows) -> Block:
    """A block from rows ``(time, run, uav, role text, region, energy, hops)`` (a checkpoint's, a test's)."""
    rows = list(rows)
    if not rows:
        return make(**{f: np.zeros(0) for f in FIELDS})
    cols = dict(zip(FIELDS, zip(*rows)))
    cols["role"] = [ROLES.index(r) for r in cols["role"]]
    return make(**cols)


def pack(blocks) -> dict[str, np.ndarray]:
    """Blocks as plain arrays ``{field: array}`` in the order they were added: a worker's payload."""
    blocks = list(blocks)
    return {f: (np.concatenate([b.columns[i] for b in blocks]) if blocks else np.zeros(0, dtype=d))
            for i, (f, d) in enumerate(zip(FIELDS, DTYPES))}


def unpack(packed: dict) -> Block:
    """The block of :func:`pack`'s arrays."""
    return make(**{f: packed[f] for f in FIELDS})


def slot_time(t):
    """A slot time as it is written: whole numbers as integers (they all are; a fraction stays a float)."""
    t = float(t)
    return int(t) if t.is_integer() else t


def ordered_rows(labels, owned) -> list[tuple]:
    """The rows ``(mode, time, run, uav, role, region, energy, hops)`` of ``owned`` (``(label index, block)``
    pairs in the order they were added), sorted by mode position, run and time; within those, in the order
    they were added (as ``allocations.csv`` has them, whatever the batching)."""
    return [row for rows in iter_rows(labels, owned) for row in rows]


#: Rows made at a time while a table is written (the tuples of 400,000 rows at once took about 100 MB).
ROWS_AT_A_TIME = 1 << 15


def iter_rows(labels, owned):
    """:func:`ordered_rows` a list of at most :data:`ROWS_AT_A_TIME` rows at a time."""
    owned = [(li, b) for li, b in owned if len(b)]
    if not owned:
        return
    cols = [np.concatenate([b.columns[i] for _, b in owned]) for i in range(len(FIELDS))]
    li = np.concatenate([np.full(len(b), li, dtype=np.int64) for li, b in owned])
    order = np.lexsort((np.arange(len(li)), cols[0], cols[1], li))
    names = np.array(labels, dtype=object)
    for lo in range(0, len(order), ROWS_AT_A_TIME):
        at = order[lo:lo + ROWS_AT_A_TIME]
        time, run, uav, role, region, energy, hops = (c[at] for c in cols)
        yield list(zip(names[li[at]].tolist(), map(slot_time, time.tolist()), run.tolist(), uav.tolist(),
                       role_text(role).tolist(), region.tolist(), energy.tolist(), hops.tolist()))
