"""``positions.npz`` read back for ``uavsim animate``, trusting nothing in it.

Before any array is inflated, the sizes of every member are read from the
zip's directory and the ``.npy`` headers (:mod:`uavsim.io.untrusted`) and
compared with what the folder's checked ``manifest.json`` says the record
holds: the arrays of each run, each of the shape ``run --positions`` writes
for that scenario (frames = episodes x steps // every). Only then are the
chosen run's arrays read, and their values checked: frame times, role codes,
cells inside the grid, finite priorities, nodes and rates, flights of UAVs
that exist. Every refusal is a :class:`ScenarioError` naming the file and
the array (or ``meta`` key).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavsim.io.outfolder import CMDLINE
from uavsim.plugin.errors import ScenarioError, show
from uavsim.scenario.schema import MAX_COORD, uav_columns
from uavsim.io.untrusted import UntrustedFile, npz_headers, parse_json, read_npz

FILE = "positions.npz"
#: Role codes of the record: a UAV that has not joined yet is ``absent`` (as uavsim.record.positions writes them).
ROLES = ("absent", "idle", "sensing", "relay", "failed")
#: Columns of a run's ``flights`` array: one row per UAV flown by an allocation.
FLIGHT_COLUMNS = ("time", "uav", "from_x", "from_y", "to_x", "to_y", "slots")
#: The largest ``meta`` (a JSON text of a few hundred characters, the scenario's name included).
MAX_META_BYTES = 1 << 20
#: What a ``.npy`` header and the zip's bookkeeping add to an array's bytes, at most.
HEADER_BYTES = 4096


def _shapes(frames: int, uavs: int, regions: int, grid: tuple[int, int]) -> dict[str, tuple[tuple, str]]:
    """Each array of a run: ``(shape, dtype kinds)``, ``flights`` rows free (``-1``)."""
    return {"time": ((frames,), "iu"), "cells": ((frames, uavs, 2), "iu"), "role": ((frames, uavs), "iu"),
            "alive": ((frames, uavs), "b"), "flight": ((frames, uavs), "iu"), "priority": ((frames, regions), "f"),
            "nodes": ((frames, 3, 3), "f"), "sum_rate": ((frames,), "f"), "hazard": ((frames, *grid), "iu"),
            "flights": ((-1, len(FLIGHT_COLUMNS)), "iu")}


class Record:
    """The positions of one run, as recorded by ``run --positions`` and checked against ``manifest``."""

    def __init__(self, folder: Path, run: int, manifest: dict) -> None:
        path = Path(folder) / FILE
        if not path.is_file():
            raise ScenarioError(str(folder), FILE, "missing: make it with `uavsim run ... --positions`")
        self.path = where = str(path)
        s = manifest["scenario"]
        mission = s.episodes * s.steps
        uavs = uav_columns(s)
        grid, regions = tuple(s.world.grid), tuple(s.world.regions)
        # At most one flight per UAV per slot (and the first allocation), per run.
        # Per frame: time 4, cells 4 per UAV, role, alive 1 each, flight 2, priority 4 per region, nodes 36,
        # sum_rate 8, hazard 1 per cell.
        run_bytes = mission * (48 + 8 * uavs + 4 * regions[0] * regions[1] + grid[0] * grid[1]) \
            + (mission + 1) * uavs * 8 * len(FLIGHT_COLUMNS) + 10 * HEADER_BYTES
        try:
            headers = npz_headers(path, s.runs * run_bytes + MAX_META_BYTES + HEADER_BYTES)
            if "meta" not in headers:
                raise ScenarioError(where, "meta", "missing: not a positions record of `uavsim run --positions`")
            shape, dtype = headers["meta"]
            if shape != () or dtype.kind != "U" or dtype.itemsize > MAX_META_BYTES:
                raise ScenarioError(where, "meta", f"must be one JSON string, got shape {shape} of {dtype}")
            meta = parse_json(str(read_npz(path, ["meta"], MAX_META_BYTES + HEADER_BYTES)["meta"]).encode(), 8)
        except UntrustedFile as exc:
            raise ScenarioError(where, "", f"unreadable positions record ({exc})") from None
        self.meta = self._check_meta(where, meta, manifest)
        if run not in meta["runs"]:
            raise ScenarioError(CMDLINE, "--run", f"run {run} is not in {path} (runs {_span(meta['runs'])})")
        frames = mission // meta["every"]
        want = _shapes(frames, uavs, regions[0] * regions[1], grid)
        names = {f"run{r}_{k}" for r in meta["runs"] for k in want} | {"meta"}
        unknown = sorted(set(headers) - names)
        if unknown:
            raise ScenarioError(where, unknown[0][:60], "is no array of a positions record")
        mine = {}
        for key, (shape, kinds) in want.items():
            name = f"run{run}_{key}"
            if name not in headers:
                if key == "hazard":
                    continue
                raise ScenarioError(where, name, "missing")
            got, dtype = headers[name]
            if len(got) != len(shape) or any(w not in (-1, g) for w, g in zip(shape, got)) or dtype.kind not in kinds:
                raise ScenarioError(where, name, f"has shape {got[:6]} of {dtype}; a record of this folder's "
                                    f"scenario has {tuple('F' if w == -1 else w for w in shape)} of "
                                    f"{'integers' if kinds == 'iu' else 'floats' if kinds == 'f' else 'booleans'}")
            mine[name] = key
        try:
            arrays = read_npz(path, mine, s.runs * run_bytes + MAX_META_BYTES + HEADER_BYTES)
        except UntrustedFile as exc:
            raise ScenarioError(where, "", f"unreadable positions record ({exc})") from None
        self.run = run
        for name, key in mine.items():
            setattr(self, key, arrays[name])
        self.hazard = arrays.get(f"run{run}_hazard")
        self._check_values(where, f"run{run}_", mission, meta["every"], uavs, grid)

    @staticmethod
    def _check_meta(where: str, meta, manifest: dict) -> dict:
        s = manifest["scenario"]
        if not isinstance(meta, dict):
            raise ScenarioError(where, "meta", f"must be a JSON object, got {type(meta).__name__}")
        expect = {"runs": list(range(s.runs)), "grid": list(s.world.grid),
                  "regions": list(s.world.regions), "steps": s.steps, "episodes": s.episodes,
                  "roles": list(ROLES), "flight_columns": list(FLIGHT_COLUMNS)}
        for key, value in expect.items():
            if key not in meta:
                raise ScenarioError(where, f"meta.{key}", "missing")
            if meta[key] != value or type(meta[key]) is not type(value):
                raise ScenarioError(where, f"meta.{key}", f"is {show(meta[key])}, where manifest.json says "
                                    f"{show(value)}")
        every = meta.get("every")
        if not (isinstance(every, int) and not isinstance(every, bool) and 1 <= every <= s.episodes * s.steps):
            raise ScenarioError(where, "meta.every", f"must be an integer in 1..{s.episodes * s.steps}, got "
                                f"{show(every)}")
        if str(meta.get("mode")) not in [str(m["mode"]) for m in manifest["modes"]]:
            raise ScenarioError(where, "meta.mode", f"{show(meta.get('mode'))} is not a mode of manifest.json")
        if not isinstance(meta.get("name"), str) or not isinstance(meta.get("disaster"), (str, type(None))):
            raise ScenarioError(where, "meta.name" if not isinstance(meta.get("name"), str) else "meta.disaster",
                                "must be a string")
        return meta

    def _check_values(self, where: str, prefix: str, mission: int, every: int, uavs: int, grid) -> None:
        def refuse(key: str, reason: str):
            raise ScenarioError(where, prefix + key, reason)

        if not np.array_equal(self.time, np.arange(1, len(self.time) + 1) * every):
            refuse("time", f"must be the slots {every}, {2 * every}, ... recorded every {every} slots")
        if self.role.size and not 0 <= int(self.role.min()) <= int(self.role.max()) < len(ROLES):
            bad = int(self.role[(self.role < 0) | (self.role >= len(ROLES))][0])
            refuse("role", f"holds role code {bad}; the codes are 0..{len(ROLES) - 1} ({', '.join(ROLES)})")
        top = np.array(grid)
        if self.cells.size and ((self.cells < 0) | (self.cells >= top)).any():
            refuse("cells", f"holds a cell outside the {grid[0]}x{grid[1]} grid")
        if self.flight.size and self.flight.min() < 0:
            refuse("flight", "holds a negative number of slots")
        for key, low, high in (("priority", 0.0, 1e6), ("nodes", -MAX_COORD, MAX_COORD), ("sum_rate", 0.0, 1e6)):
            value = getattr(self, key)
            if value.size and not (np.isfinite(value).all() and low <= value.min() and value.max() <= high):
                refuse(key, f"holds a value that is not finite or outside [{low:g}, {high:g}]")
        f = self.flights
        if len(f):
            t, u, cells, slots = f[:, 0], f[:, 1], f[:, 2:6], f[:, 6]
            if not ((0 <= t) & (t <= mission)).all():
                refuse("flights", f"holds a flight at a time outside the mission 0..{mission}")
            if not ((0 <= u) & (u < uavs)).all():
                refuse("flights", f"holds a flight of a UAV outside 0..{uavs - 1}")
            if ((cells < 0) | (cells >= np.tile(top, 2))).any():
                refuse("flights", f"holds a flight from or to a cell outside the {grid[0]}x{grid[1]} grid")
            if not ((0 <= slots) & (slots <= mission + 1)).all():
                refuse("flights", "holds a flight of a negative or longer-than-the-mission number of slots")


def _span(runs) -> str:
    return f"{min(runs)}-{max(runs)}" if list(runs) == list(range(min(runs), max(runs) + 1)) else \
        ", ".join(map(str, runs))
