"""The rows of ``episodes.csv`` held by column: blocks of numpy arrays, never a Python object per value.

A row is ``(mode, run, episode, uav, role, metrics..., plugin columns...)``. A :class:`Block` holds the
rows of one episode of some runs (lanes) of one mode: the runs ``(lanes,)``, the UAV indices
``(width,)`` (None: ``0 .. width - 1``), the role codes ``(lanes, width)`` int8 (:data:`ROLES`) and one
``(lanes, width)`` array per column after ``role``, int64 or float64 as the value is written. The run,
episode and UAV of a row come from its place in the block, so a row costs 1 B for its role and 8 B
per number (81 B with the core columns) where a tuple in a dict cost about 0.6 KB.

The rows are written sorted by (mode, run, episode, UAV); a row added twice keeps its last values
(:func:`ordered`). A worker's payload and a checkpoint carry blocks :func:`pack`-ed into a few plain
arrays (no pickle needed to store them, ``np.load(allow_pickle=False)`` reads them back);
:func:`unpack` checks them and gives the blocks back as views.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import groupby, repeat

import numpy as np

#: The roles of ``episodes.csv``, by their int8 code.
ROLES = ("relay", "sensing", "idle", "failed")
RELAY, SENSING, IDLE, FAILED = range(4)
_ROLE_TEXT = np.array(ROLES, dtype=object)

#: Rows converted to Python values at once when a CSV is written: memory stays flat, the loop stays in C.
CHUNK = 1 << 15


@dataclass(frozen=True)
class Block:
    """The rows of one episode of some runs of a mode, ``(lanes, width)``."""

    episode: int
    runs: np.ndarray  # int64 (lanes,)
    uavs: np.ndarray | None  # int64 (width,), or None for 0 .. width - 1
    role: np.ndarray  # int8 (lanes, width), codes into ROLES
    values: tuple  # the columns after role, each (lanes, width) int64 or float64

    @property
    def width(self) -> int:
        return self.role.shape[1]

    def uav_ids(self) -> np.ndarray:
        return np.arange(self.width, dtype=np.int64) if self.uavs is None else self.uavs

    def increasing(self) -> bool:
        """Whether the UAVs are in strictly increasing order (then a lane is already in output order)."""
        return self.uavs is None or bool(np.all(self.uavs[1:] > self.uavs[:-1]))


@dataclass(frozen=True)
class Piece:
    """The rows of one run's episode in output order (by UAV, each UAV once)."""

    run: int
    episode: int
    uavs: np.ndarray
    role: np.ndarray
    values: tuple

    def __len__(self) -> int:
        return len(self.uavs)


def value_column(values, shape) -> np.ndarray:
    """A column's values as they are kept: int64 (or uint64 beyond int64) for integers, float64 for the rest,
    copied (whoever handed them in may change their array afterwards)."""
    arr = np.asarray(values)
    if arr.dtype.kind == "u" and arr.size and arr.max() > np.iinfo(np.int64).max:
        kept = np.array(arr, dtype=np.uint64)
    elif arr.dtype.kind in "iub":
        kept = np.array(arr, dtype=np.int64)
    else:
        kept = np.array(arr, dtype=np.float64)
    return kept.reshape(shape)


def ordered(blocks: list[Block]) -> list[Piece]:
    """The rows of one mode's blocks sorted by (run, episode, UAV); a row given twice keeps the last one
    (a block without UAVs has no rows)."""
    lanes = sorted((int(run), b.episode, k, j) for k, b in enumerate(blocks) if b.width
                   for j, run in enumerate(b.runs.tolist()))
    increasing: dict[int, bool] = {}
    out = []
    for (run, episode), group in groupby(lanes, key=lambda t: t[:2]):
        group = [(k, j) for _, _, k, j in group]
        if len(group) == 1:
            k, j = group[0]
            b = blocks[k]
            if k not in increasing:
                increasing[k] = b.increasing()
            if increasing[k]:
                out.append(Piece(run, episode, b.uav_ids(), b.role[j], tuple(v[j] for v in b.values)))
                continue
        out.append(_merged(run, episode, [(blocks[k], j) for k, j in group]))
    return out


def _merged(run: int, episode: int, lanes) -> Piece:
    """Lanes of several blocks for the same run and episode (or one with UAVs out of order): by UAV, the last wins."""
    uavs = np.concatenate([b.uav_ids() for b, _ in lanes])
    order = np.argsort(uavs, kind="stable")  # equal UAVs stay in the order they were added
    sorted_uavs = uavs[order]
    keep = order[np.r_[sorted_uavs[1:] != sorted_uavs[:-1], True]]
    if len({len(b.values) for b, _ in lanes}) != 1:
        raise ValueError(f"run {run}, episode {episode} was added with different columns")
    role = np.concatenate([b.role[j] for b, j in lanes])[keep]
    values = tuple(np.concatenate([b.values[c][j] for b, j in lanes])[keep] for c in range(len(lanes[0][0].values)))
    return Piece(run, episode, uavs[keep], role, values)


def in_order(blocks: list[Block]) -> list[Piece]:
    """The rows of blocks in the order they were added (a unit of a sweep: each row once), lane by lane."""
    return [Piece(int(run), b.episode, b.uav_ids(), b.role[j], tuple(v[j] for v in b.values))
            for b in blocks if b.width for j, run in enumerate(b.runs.tolist())]


def role_text(codes: np.ndarray) -> np.ndarray:
    """Role codes as their texts (an object array sharing the four strings)."""
    return _ROLE_TEXT[codes]


def frame(columns, labelled) -> dict:
    """``{column: array}`` of the rows of ``labelled``, a list of ``(label, pieces)``, in that order.

    The texts (mode, role) are object arrays sharing one string per label or role; the numbers keep
    their dtype. ``columns`` names the columns (episodes.csv's); a piece with fewer values leaves the rest out.
    """
    pieces = [(label, p) for label, ps in labelled for p in ps]
    counts = np.array([len(p) for _, p in pieces], dtype=np.int64)
    width = min([len(p.values) for _, p in pieces], default=len(columns) - 5)
    labels = sorted({label for label, _ in pieces})
    code = {label: i for i, label in enumerate(labels)}
    out = {
        "mode": np.array(labels, dtype=object)[np.repeat(np.array([code[lb] for lb, _ in pieces], dtype=np.int64),
                                                         counts)] if pieces else np.empty(0, dtype=object),
        "run": np.repeat(np.array([p.run for _, p in pieces], dtype=np.int64), counts),
        "episode": np.repeat(np.array([p.episode for _, p in pieces], dtype=np.int64), counts),
        "uav": _concat([p.uavs for _, p in pieces], np.int64),
        "role": role_text(_concat([p.role for _, p in pieces], np.int8)),
    }
    for c, name in enumerate(columns[5:5 + width]):
        out[name] = _concat([p.values[c] for _, p in pieces], None)
    return {name: out[name] for name in columns if name in out}


def _concat(arrays, dtype):
    if not arrays:
        return np.empty(0, dtype=np.float64 if dtype is None else dtype)
    return np.concatenate(arrays)


def write_rows(writer, text: str, pieces) -> None:
    """Write ``pieces`` as CSV rows of the mode whose cell text is ``text`` (already made safe).

    Chunks of :data:`CHUNK` rows become Python values with ``.tolist()``: ints as ints, floats as
    floats, which the csv module writes with ``repr`` (the shortest text that reads back as the same
    double), exactly as :func:`uavsim.io.csvcells.cell` does.
    """
    for p in pieces:
        for start in range(0, len(p), CHUNK):
            part = slice(start, start + CHUNK)
            writer.writerows_plain(zip(repeat(text), repeat(p.run), repeat(p.episode), p.uavs[part].tolist(),
                                 role_text(p.role[part]).tolist(), *(v[part].tolist() for v in p.values)))


# -- a worker's payload and a checkpoint: blocks packed into plain arrays --------------------------------

_INDEX = ("episode", "lanes", "width", "dense", "runs", "uavs", "role")


def pack(blocks: list[Block]) -> dict[str, np.ndarray]:
    """Blocks as a few flat arrays (``v0``, ``v1``, ... the columns after role), in the order given."""
    width = {len(b.values) for b in blocks}
    if len(width) > 1:
        raise ValueError("blocks with different columns cannot be packed together")
    n = width.pop() if width else 0
    flat = [b.role.shape[0] * b.width for b in blocks]
    out = {
        "episode": np.array([b.episode for b in blocks], dtype=np.int64),
        "lanes": np.array([len(b.runs) for b in blocks], dtype=np.int64),
        "width": np.array([b.width for b in blocks], dtype=np.int64),
        "dense": np.array([b.uavs is None for b in blocks], dtype=bool),
        "runs": _concat([b.runs for b in blocks], np.int64),
        "uavs": _concat([b.uavs for b in blocks if b.uavs is not None], np.int64),
        "role": _concat([b.role.ravel() for b in blocks], np.int8),
    }
    for c in range(n):
        out[f"v{c}"] = _concat([b.values[c].ravel() for b in blocks], None) if sum(flat) else np.empty(0)
    return out


class PackError(ValueError):
    """Packed blocks that are not what :func:`pack` writes."""


def unpack(packed) -> list[Block]:
    """The blocks of :func:`pack`'s arrays (views of them), checked: shapes, dtypes, codes, finite values."""
    names = list(packed.keys()) if hasattr(packed, "keys") else list(packed.files)
    missing = [k for k in _INDEX if k not in names]
    if missing:
        raise PackError(f"no {missing[0]!r} array")
    values = sorted((k for k in names if k not in _INDEX), key=lambda k: (len(k), k))
    if values != [f"v{c}" for c in range(len(values))]:
        raise PackError(f"unexpected arrays {', '.join(values)}")
    a = {k: np.asarray(packed[k]) for k in names}
    kinds = {"episode": "i", "lanes": "i", "width": "i", "runs": "i", "uavs": "i", "dense": "b", "role": "i"}
    for k, kind in kinds.items():
        if a[k].ndim != 1 or a[k].dtype.kind != kind:
            raise PackError(f"{k!r} is not a flat array of {'booleans' if kind == 'b' else 'integers'}")
    if a["role"].dtype != np.int8:
        raise PackError("'role' is not int8")
    for k in values:
        if a[k].ndim != 1 or a[k].dtype not in (np.int64, np.uint64, np.float64):
            raise PackError(f"{k!r} is not a flat array of int64 or float64")
        if a[k].dtype == np.float64 and not np.isfinite(a[k]).all():
            raise PackError(f"{k!r} holds a non-finite number")
    blocks_n = len(a["episode"])
    if not all(len(a[k]) == blocks_n for k in ("lanes", "width", "dense")):
        raise PackError("'episode', 'lanes', 'width' and 'dense' differ in length")
    for k in ("episode", "lanes", "width", "runs", "uavs"):
        if a[k].size and a[k].min() < 0:
            raise PackError(f"{k!r} holds a negative number")
    lanes, width = a["lanes"], a["width"]
    rows = int((lanes * width).sum())
    if len(a["runs"]) != lanes.sum() or len(a["uavs"]) != width[~a["dense"]].sum() or len(a["role"]) != rows:
        raise PackError("the arrays' lengths do not match the blocks' shapes")
    if any(len(a[k]) != rows for k in values):
        raise PackError("a column's length does not match the blocks' shapes")
    if a["role"].size and not (0 <= a["role"].min() and a["role"].max() < len(ROLES)):
        raise PackError("'role' holds an unknown role code")
    out = []
    at_run = at_uav = at_row = 0
    for b in range(blocks_n):
        n_l, n_w = int(lanes[b]), int(width[b])
        uavs = None
        if not a["dense"][b]:
            uavs = a["uavs"][at_uav:at_uav + n_w]
            at_uav += n_w
        rows_b = slice(at_row, at_row + n_l * n_w)
        out.append(Block(int(a["episode"][b]), a["runs"][at_run:at_run + n_l].astype(np.int64, copy=False), uavs,
                         a["role"][rows_b].reshape(n_l, n_w), tuple(a[k][rows_b].reshape(n_l, n_w) for k in values)))
        at_run += n_l
        at_row += n_l * n_w
    return out


def runs_of(packed) -> set[int]:
    """The runs packed blocks hold rows of."""
    lanes, width = np.asarray(packed["lanes"]), np.asarray(packed["width"])
    return set(np.asarray(packed["runs"])[np.repeat(width, lanes) > 0].tolist())
