"""Episode rows as Parquet: the sweep's dataset ``OUT/episodes.parquet/``, and ``run --format parquet``.

A sweep writes one Parquet file per finished unit (one point, one mode, some
runs) into the folder ``OUT/episodes.parquet/``, atomically, and records it
(with its SHA-256) at once in the journal ``OUT/.units.jsonl``, one line
appended per unit (so a unit costs the same at the end of a large sweep as at
its start); the final ``manifest.json`` lists them all and the journal goes.
``pyarrow.parquet.read_table`` opens the folder as one table (it skips the
hidden temporary files of writes in progress). ``--resume`` keeps the recorded
units whose files still match and removes any other file of the folder, so the
dataset never holds a unit twice.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from pathlib import Path

from uavsim.extras import require
from uavsim.io import safepath
from uavsim.io.atomic import OutputError, atomic_write_json, atomic_write_text, replacing, signals_held
from uavsim.io.checkpoint import (LOCK, claim_out, file_sha256, interrupted_manifest, output_checksums,
                                    release_pid)
from uavsim.plugin.errors import ScenarioError, show
from uavsim.io.columns import CSV_METRICS

DATASET = "episodes.parquet"
JOURNAL = ".units.jsonl"
CMDLINE = "<command line>"


def _types():
    import pyarrow as pa

    types = {"mode": pa.string(), "run": pa.int64(), "episode": pa.int64(), "uav": pa.int64(), "role": pa.string(),
             "point": pa.int64()}
    types.update({m.name: pa.float64() if m.kind == "float" else pa.int64() for m in CSV_METRICS})
    return types


def table(columns, frame: dict, extra: dict | None = None):
    """A ``pyarrow.Table`` of episode rows from their columns (``frame``: ``{name: array}``, as
    :meth:`uavsim.io.results.Results.frame` gives them; ``columns`` as in episodes.csv), then one constant
    column per ``extra``."""
    import pyarrow as pa

    types = _types()
    rows = len(frame["run"]) if "run" in frame else 0
    arrays = {}
    for name in columns:
        if name not in frame:
            continue
        # A plugin column has no declared type: pyarrow's from its numbers (none: null, as from an empty list).
        values = frame[name] if rows or name in types else []
        arrays[name] = pa.array(values, type=types.get(name))
    for name, value in (extra or {}).items():
        arrays[name] = pa.array([value] * rows, type=types.get(name))
    return pa.table(arrays)


def write_parquet(path, tbl) -> None:
    """Write a table as one Parquet file, atomically."""
    import pyarrow.parquet as pq

    with replacing(path, ".parquet") as tmp:
        pq.write_table(tbl, tmp)


def unit_file(point: int, label: str, runs) -> str:
    """A unit's file name: from its point, mode and runs, never taken from a file."""
    safe = re.sub(r"[^A-Za-z0-9+=.-]", "_", label)
    return f"point-{point:05d}-mode-{safe}-runs-{min(runs)}-{max(runs)}.parquet"


def refuse_links(out, outputs=()) -> None:
    """A link planted at a name the sweep uses in ``out`` is refused at once (before a cluster is started)."""
    out = Path(out)
    for name, what in ((LOCK, "keeps its lock"), (DATASET, "writes the dataset"),
                       (JOURNAL, "keeps its journal of finished units"), ("manifest.json", "writes an output"),
                       *((n, "writes an output") for n in outputs)):
        safepath.no_link(out / name, what)


#: What ``sweep --resume`` must be given again.
SAME = "sweep, scenario, options and modes"


class SweepStore:
    """The output folder of a sweep: its dataset's unit files and the manifest that lists them."""

    def __init__(self, out, identity: dict, manifest: dict, resume: bool, outputs=(), expected: dict | None = None) -> None:
        """``expected``: the sweep's own plan, the runs of every (point, mode label); a journal entry outside it
        (a mode not in the sweep, run 7 of 2) is refused on ``--resume``."""
        self.out = Path(out)
        self.expected = expected
        self.folder = self.out / DATASET
        self.identity = json.loads(json.dumps(identity))  # as it reads back from JSON
        self.manifest = manifest
        self.finished: list[dict] = []
        self.resumed = False  # True once an interrupted command's manifest is continued
        self.lock = claim_out(self.out, self.folder, outputs, "writes the dataset")
        self.journal = self.out / JOURNAL
        if resume:
            try:
                self._resume()
            except BaseException:  # refused, or complete already: the folder is left as it was
                release_pid(self.lock)
                raise
        else:  # a fresh sweep: nothing of an older one may mix into the dataset
            safepath.remove_folder(self.folder, "writes the dataset")
        safepath.make_folder(self.folder, "writes the dataset")
        # The journal starts again from what was kept (an entry dropped on resume must not come back).
        atomic_write_text(self.journal, "".join(json.dumps(e) + "\n" for e in self.finished))
        self.write_manifest(False)

    def _resume(self) -> None:
        src = str(self.out / "manifest.json")
        old = interrupted_manifest(self.out, self.identity, "sweep", SAME, units=DATASET)
        if old is None:  # nothing to resume: a fresh sweep
            safepath.remove_folder(self.folder, "writes the dataset")
            return
        self.resumed = True
        if old.get("finished") != JOURNAL:
            raise ScenarioError(src, "finished", f"must be {JOURNAL!r} (the journal of finished units), got "
                                f"{show(old.get('finished'))}")
        src = str(self.journal)
        try:
            lines = safepath.read_text(self.journal, "keeps its journal of finished units").split("\n")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(src, "", f"unreadable journal ({show(str(exc), 120)})") from None
        finished = []
        for n, line in enumerate(lines):
            try:
                finished.append(json.loads(line))
            except ValueError:
                if n < len(lines) - 1:  # the last line may be cut by a crash: its unit is simply run again
                    raise ScenarioError(src, f"line {n + 1}", "not a JSON entry") from None
        seen = set()
        for k, entry in enumerate(finished):
            reason = self._bad_entry(entry, seen)
            if reason:
                raise ScenarioError(src, f"line {k + 1}", reason)
            file = self.folder / entry["file"]
            if not file.is_file() or file_sha256(file) != entry["sha256"]:
                print(f"uavsim: warning: {file}: missing or changed since it was recorded; its runs are simulated "
                      "again", file=sys.stderr)
                continue
            self.finished.append(entry)
        if self.folder.is_dir():  # written but not recorded (interrupted in between), or dropped; never followed
            safepath.clear_folder(self.folder, {e["file"] for e in self.finished})

    def _bad_entry(self, entry, seen: set) -> str | None:
        if not isinstance(entry, dict):
            return f"must be an object, got {show(entry)}"
        point, label, runs = entry.get("point"), entry.get("mode"), entry.get("runs")
        if not isinstance(point, int) or isinstance(point, bool) or not 0 <= point < self.identity["points"]:
            return f"point: not a point of this sweep, got {show(point)}"
        if not isinstance(label, str):
            return f"mode: must be a mode label, got {show(label)}"
        total = None
        if self.expected is not None:
            total = self.expected.get((point, label))
            if total is None:
                labels = [m for p, m in self.expected if p == point]
                return f"mode: {show(label)} is not a mode of point {point} of this sweep (its modes: {', '.join(labels)})"
        if (not isinstance(runs, list) or not runs or runs != sorted(set(runs))
                or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0 and (total is None or r < total)
                           for r in runs)):
            span = f" in 0 .. {total - 1}" if total is not None else ""
            return f"runs: must be distinct sorted run indices{span}, got {show(runs)}"
        if seen & {(point, label, r) for r in runs}:
            return f"runs: {show(runs)} overlap another entry's"
        seen.update((point, label, r) for r in runs)
        if entry.get("file") != unit_file(point, label, runs):
            return f"file: must be {unit_file(point, label, runs)!r}, got {show(entry.get('file'))}"
        if not (isinstance(entry.get("sha256"), str) and len(entry["sha256"]) == 64):
            return f"sha256: must be a SHA-256 in hex, got {show(entry.get('sha256'))}"
        return None

    def done(self) -> dict[tuple[int, str], set[int]]:
        """Runs already in the dataset, by (point, mode label)."""
        out: dict = {}
        for e in self.finished:
            out.setdefault((e["point"], e["mode"]), set()).update(e["runs"])
        return out

    def save(self, point: int, label: str, runs, tbl) -> None:
        """Write a finished unit's file, then record it in the manifest."""
        self.lock.check()  # a lock removed since the last commit: nothing more is written
        runs = sorted(int(r) for r in runs)
        name = unit_file(point, label, runs)
        write_parquet(self.folder / name, tbl)
        entry = {"point": point, "mode": label, "runs": runs, "file": name, "rows": tbl.num_rows,
                 "sha256": file_sha256(self.folder / name)}
        self.finished.append(entry)
        with signals_held():  # a whole line or none (a line cut by a crash is ignored on resume)
            try:
                with safepath.open_file(self.journal, "a", "keeps its journal of finished units") as f:
                    f.write(json.dumps(entry) + "\n")
                    f.flush()
                    os.fsync(f.fileno())
            except OSError as exc:
                raise OutputError(self.journal, exc) from None

    def write_manifest(self, complete: bool, extra: dict | None = None) -> None:
        """While the sweep works the finished units are in the journal; the final manifest lists them."""
        self.lock.check()
        body = {**self.manifest, **(extra or {}), "identity": self.identity, "complete": complete,
                "finished": self.finished if complete else JOURNAL}
        if complete:  # what --resume checks before it takes the folder as finished (checkpoint.unfinished)
            body["sha256"] = output_checksums(self.out, body.get("outputs", []))
        atomic_write_json(self.out / "manifest.json", body)
        if complete:
            self.journal.unlink(missing_ok=True)


def read_units(out, finished, source: str):
    """The dataset as one table: the units ``finished`` lists, each read without following a link.

    Only the files uavsim names for those units are read (a file planted in
    the folder is not), each checked against the SHA-256 its entry records, so the table is what the sweep
    wrote.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(out) / DATASET
    safepath.no_link(folder, "writes the dataset")
    if not isinstance(finished, list) or not finished:
        raise ScenarioError(source, "finished", f"must list the finished units, got {show(finished)}")
    names = {}
    for k, e in enumerate(finished):
        try:
            names[unit_file(int(e["point"]), str(e["mode"]), [int(r) for r in e["runs"]])] = e.get("sha256")
        except (TypeError, KeyError, ValueError, AttributeError):
            raise ScenarioError(source, f"finished[{k}]", f"not a unit entry, got {show(e)}") from None
    tables = []
    for name in sorted(names):  # the order pyarrow reads the folder in (by file name), whatever order units finished
        try:
            data = safepath.read_bytes(folder / name, "writes the dataset")
        except OSError as exc:
            raise ScenarioError(str(folder / name), "", f"unreadable unit file ({show(str(exc), 120)})") from None
        if names[name] is not None and hashlib.sha256(data).hexdigest() != names[name]:
            raise ScenarioError(str(folder / name), "sha256", "differs from the manifest's: not the unit file the "
                                "sweep wrote")
        try:
            tables.append(pq.read_table(pa.BufferReader(data)))
        except (OSError, pa.ArrowException) as exc:
            raise ScenarioError(str(folder / name), "", f"unreadable unit file ({show(str(exc), 120)})") from None
    return pa.concat_tables(tables, promote_options="default")


def load_sweep(out):
    """The dataset of a finished sweep in ``out`` as a pandas DataFrame, sorted by point, mode, run, episode, UAV."""
    require("uavsim.load_sweep", ("pyarrow", "pandas"))
    import pyarrow.parquet as pq

    out = Path(out)
    path = out / "manifest.json"
    safepath.no_link(path, "keeps its manifest")
    if not path.is_file():
        raise ScenarioError(str(out), "manifest.json", "missing: not an output folder of `uavsim sweep`")
    try:
        manifest = json.loads(safepath.read_text(path, "keeps its manifest"))
    except (OSError, ValueError, RecursionError) as exc:
        raise ScenarioError(str(path), "", f"unreadable manifest ({show(str(exc), 120)})") from None
    if not isinstance(manifest, dict) or manifest.get("command") != "sweep":
        raise ScenarioError(str(path), "command", "not the manifest of `uavsim sweep`")
    if manifest.get("complete") is not True:
        raise ScenarioError(str(path), "complete", "the sweep did not finish: finish it with --resume")
    df = read_units(out, manifest.get("finished"), str(path)).to_pandas()
    order = {label: i for i, label in enumerate(manifest.get("mode_labels", []))}
    df["_mode_order"] = df["mode"].map(lambda m: order.get(m, len(order)))
    df = df.sort_values(["point", "_mode_order", "mode", "run", "episode", "uav"], kind="stable")
    return df.drop(columns="_mode_order").reset_index(drop=True)
