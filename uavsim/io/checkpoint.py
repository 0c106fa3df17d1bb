"""Nothing lost: finished runs are kept as they finish, so that ``--resume`` need not redo them.

While ``uavsim run`` or ``compare`` works, ``DIR/manifest.json`` says
``"complete": false`` and lists the finished runs of every mode; each finished
unit (a group of runs simulated together) is kept in ``DIR/.partial/``: its episode rows by column in
``.rows.npz`` (plain arrays, read back with ``allow_pickle=False``), its allocations and events as
JSON, its throughput timeline in ``.npz``. An
interrupted command (Ctrl-C, SIGTERM, a crash) therefore leaves complete files
only. ``--resume`` checks that the scenario is the one that was interrupted,
loads the finished runs and simulates the rest; since a run never depends on
the runs computed with it, the outputs are byte for byte those of an
uninterrupted command. When everything is written, ``.partial/`` is removed
and the manifest says ``"complete": true``.

Checkpoints cannot lie: the manifest records each unit file's SHA-256, and
``--resume`` validates the manifest's content (a JSON object from uavsim,
``finished`` entries naming a known mode, distinct runs in range, and exactly
the file name uavsim gives that unit, so nothing outside ``DIR/.partial/``
is ever read). A unit whose checksum or content does not match is dropped
with a one-line warning and its runs are simulated again.

One writer per folder: :func:`lock_out` takes an exclusive ``fcntl.flock`` on
``DIR/.uavsim.lock`` for the life of the process; a second process gets a
one-line error at once.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import math
import os
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np

from uavsim.io import allocation_blocks as ab
from uavsim.io import episode_blocks as eb
from uavsim.io import safepath
from uavsim.io.atomic import atomic_write_json, atomic_write_text, file_mode, replacing
from uavsim.plugin.params import ScenarioError, show
from uavsim.io.provenance import differences, provenance

CMDLINE = "<command line>"
LOCK = ".uavsim.lock"
#: How the finished units are kept, recorded in the manifest while a command works. 2: a unit's episode
#: rows by column in ``.rows.npz`` (:func:`uavsim.io.episode_blocks.pack`); 1 (before issue 24, no
#: field): as JSON lists, which this version does not read.
CHECKPOINT_FORMAT = 2


def _plain(value):
    """numpy scalars as the Python numbers they hold (exactly, for floats)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot keep {type(value).__name__} in a checkpoint")


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file uavsim wrote, read without following a link (a planted one is refused)."""
    h = hashlib.sha256()
    with safepath.open_file(path, "rb", "keeps a file of its own") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def prepare_out(out: Path, outputs=()) -> None:
    """Refuse an output folder that cannot be one, before anything runs: exit 2 with the reason.

    ``outputs`` are file names the command will write: none may be a folder.
    """
    out = Path(out)
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            where = "is a file" if parent == out else f"lies below {parent}, which is a file"
            raise ScenarioError(CMDLINE, "--out", f"{out} {where}, not a folder")
        if parent.exists():
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot create {out} ({exc.strerror})") from None
    for name in outputs:
        safepath.no_link(out / name, "writes an output")
        if (out / name).is_dir():
            raise ScenarioError(CMDLINE, "--out", f"{out / name} is a folder, where uavsim writes a file")


_HELD: dict[str, object] = {}  # lock files this process holds, by real path: taking one again is a no-op


def lock_out(out: Path):
    """Take the exclusive lock of ``out`` for this process (released when it ends); return the open file."""
    path = Path(out) / LOCK
    key = os.path.realpath(path)
    if key in _HELD:
        return _HELD[key]
    try:
        fd = safepath.open_fd(path, os.O_RDWR | os.O_CREAT, "keeps its lock", file_mode())
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot create the lock file {path} ({exc.strerror})") from None
    f = os.fdopen(fd, "r+")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise
        holder = f.read().strip()[:20]
        f.close()
        raise ScenarioError(CMDLINE, "--out", f"{out} is being written by another uavsim process"
                            f"{f' (pid {holder})' if holder.isdigit() else ''}; wait for it or choose "
                            "another --out") from None
    try:
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
    except OSError:
        pass  # the lock is what counts; the pid is only for the message
    _HELD[key] = f
    return f



def _bad_allocation_row(rows: list, entry: dict) -> tuple[int, str] | None:
    """The first allocation row of a unit file that is not ``[mode, time, run, uav, role, region, energy, hops]``
    of this unit (its mode, one of its runs, a known role, finite numbers), with why; or None."""
    runs = set(entry["runs"])
    for n, row in enumerate(rows):
        if not (isinstance(row, list) and len(row) == len(ab.FIELDS) + 1):
            return n, f"must be a list of {len(ab.FIELDS) + 1} values"
        mode, time, run, uav, role, region, energy, hops = row
        whole = [v for v in (run, uav, region, hops) if not (isinstance(v, int) and not isinstance(v, bool))]
        if mode != entry["mode"] or run not in runs or role not in ab.ROLES or whole \
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                           for v in (time, energy)):
            return n, f"{show(row)} is not a row of mode {show(entry['mode'])}, runs {sorted(runs)}"
    return None

class AlreadyComplete(Exception):
    """``--resume`` on a folder whose command finished, with the same identity: nothing to do (exit 0)."""

    def __init__(self, out: Path, noun: str) -> None:
        super().__init__(f"uavsim: {out}: the {noun} is complete, with the same scenario: nothing to resume, "
                         "nothing rewritten")


def interrupted_manifest(out: Path, identity: dict, noun: str = "run",
                         same: str = "scenario, options and modes", warn: bool = True) -> dict | None:
    """The manifest of an interrupted command in ``out``, checked for ``--resume`` against ``identity``.

    ``--resume`` is idempotent: None when there is no manifest (nothing ran, or it stopped before it
    wrote one: the command starts from the beginning), and :class:`AlreadyComplete` when the command
    finished with this identity. Another identity is refused. ``warn``: one warning line when the
    interrupted command ran with other versions or on another CPU (:mod:`uavsim.io.provenance`).
    """
    path = Path(out) / "manifest.json"
    src = str(path)
    safepath.no_link(path, "keeps its manifest")
    if not path.exists():
        return None
    try:
        old = json.loads(safepath.read_text(path, "keeps its manifest"))
    except (OSError, ValueError, RecursionError) as exc:
        raise ScenarioError(src, "", f"unreadable manifest ({show(str(exc), 120)})") from None
    if not isinstance(old, dict):
        raise ScenarioError(src, "", f"not a uavsim manifest (a JSON object), got {type(old).__name__}")
    if old.get("complete") not in (True, False):
        raise ScenarioError(src, "complete", f"must be true or false, got {show(old.get('complete'))}")
    ident = old.get("identity")
    if not isinstance(ident, dict):
        raise ScenarioError(src, "identity", f"must be an object, got {show(ident)}")
    for key, value in identity.items():
        if ident.get(key) != value:
            what = "finished" if old["complete"] else "interrupted"
            raise ScenarioError(src, key, f"differs from the {what} {noun}'s; resume with the same {same}")
    if old["complete"]:
        raise AlreadyComplete(Path(out), noun)
    changed = differences(old.get("provenance"), provenance()) if warn else []
    if changed:
        print(f"uavsim: warning: {src}: the interrupted {noun} ran with other software or on another machine "
              f"({'; '.join(changed)}); its finished runs are kept", file=sys.stderr)
    return old


def claim_out(out: Path, folder: Path, outputs, holds: str):
    """Make ``out`` ready for ``outputs`` and the manifest, lock it; refuse a file where ``folder`` must be.

    ``holds`` says what uavsim keeps in ``folder`` (for the message). Returns the lock.
    """
    prepare_out(out, [*outputs, "manifest.json"])
    lock = lock_out(out)
    safepath.no_link(folder, holds)
    if folder.exists() and not folder.is_dir():
        raise ScenarioError(CMDLINE, "--out", f"{folder} is a file, where uavsim {holds}; remove it")
    return lock


class Checkpoint:
    """The finished units of one output folder."""

    def __init__(self, out: Path, identity: dict, manifest: dict, resume: bool, outputs=()) -> None:
        self.out = Path(out)
        self.folder = self.out / ".partial"
        self.identity = json.loads(json.dumps(identity))  # as it will read back from JSON
        self.manifest = manifest
        self.finished: list[dict] = []
        self.resumed = False  # True once an interrupted command's manifest is continued
        self.lock = claim_out(self.out, self.folder, outputs, "keeps finished runs")
        if resume:
            self._resume()
        else:
            safepath.remove_folder(self.folder, "keeps finished runs")  # a fresh start: an older attempt is dropped
        try:
            safepath.make_folder(self.folder, "keeps finished runs")
        except OSError as exc:
            raise ScenarioError(CMDLINE, "--out", f"cannot create {self.folder} ({exc.strerror})") from None
        self.write_manifest(False)

    # -- resuming -------------------------------------------------------------
    def _resume(self) -> None:
        src = str(self.out / "manifest.json")
        old = interrupted_manifest(self.out, self.identity, str(self.identity.get("command", "run")))
        if old is None:  # nothing to resume: a fresh start
            safepath.remove_folder(self.folder, "keeps finished runs")
            return
        self.resumed = True
        # Units kept in another format are refused whole (a manifest with none finished has nothing to read).
        if old.get("finished") and old.get("checkpoint_format", 1) != CHECKPOINT_FORMAT:
            raise ScenarioError(src, "checkpoint_format", f"the finished runs in {self.folder} were kept by an "
                                f"older uavsim (format {show(old.get('checkpoint_format', 1))}: rows as JSON), which "
                                f"this version (format {CHECKPOINT_FORMAT}: rows by column) cannot read; rerun "
                                "without --resume, or resume with the uavsim that was interrupted")
        finished = old.get("finished", [])
        if not isinstance(finished, list):
            raise ScenarioError(src, "finished", f"must be a list, got {show(finished)}")
        seen: dict[str, set] = {}
        for k, entry in enumerate(finished):
            reason = self._bad_entry(entry, seen)
            if reason:
                raise ScenarioError(src, f"finished[{k}]", reason)
            bad = self._bad_unit(entry)
            if bad:
                print(f"uavsim: warning: {bad[0]}: {bad[1]}; its runs are simulated again", file=sys.stderr)
                continue
            self.finished.append(entry)

    def _bad_entry(self, entry, seen: dict) -> str | None:
        """Why a ``finished`` entry of the manifest cannot be one uavsim wrote, or None."""
        if not isinstance(entry, dict):
            return f"must be an object, got {show(entry)}"
        labels = [str(m) for m in self.identity.get("modes", [])]
        mode, runs = entry.get("mode"), entry.get("runs")
        if not isinstance(mode, str) or (labels and mode not in labels and mode != "custom"):
            return f"mode: not a mode of this command, got {show(mode)}"
        total = self.identity["scenario"]["runs"]
        if (not isinstance(runs, list) or not runs or not all(isinstance(r, int) and not isinstance(r, bool)
                                                             and 0 <= r < total for r in runs)
                or runs != sorted(set(runs))):
            return f"runs: must be distinct sorted run indices in 0 .. {total - 1}, got {show(runs)}"
        if seen.setdefault(mode, set()) & set(runs):
            return f"runs: {show(runs)} overlap another entry's"
        seen[mode].update(runs)
        stem = unit_stem(mode, runs)
        if entry.get("file") != stem + ".json":
            return f"file: must be {stem + '.json'!r}, got {show(entry.get('file'))}"
        if "timeline" in entry and entry["timeline"] != stem + ".npz":
            return f"timeline: must be {stem + '.npz'!r}, got {show(entry.get('timeline'))}"
        if entry.get("columns") != stem + ".rows.npz":
            return f"columns: must be {stem + '.rows.npz'!r}, got {show(entry.get('columns'))}"
        for key in ("sha256", "timeline_sha256", "columns_sha256"):
            if key in entry and not (isinstance(entry[key], str) and len(entry[key]) == 64):
                return f"{key}: must be a SHA-256 in hex, got {show(entry[key])}"
        for key in ("sha256", "columns_sha256"):
            if key not in entry:
                return f"{key}: missing"
        return None

    def _bad_unit(self, entry: dict) -> tuple[Path, str] | None:
        """Which of a unit's files does not hold what the manifest says, and why; or None."""
        for name, key in (("file", "sha256"), ("columns", "columns_sha256"), ("timeline", "timeline_sha256")):
            if name not in entry:
                continue
            path = self.folder / entry[name]
            if not path.is_file():
                return path, "missing"
            if file_sha256(path) != entry.get(key):
                return path, "checksum differs from the manifest's (the file was changed)"
        path = self.folder / entry["file"]
        try:
            data = json.loads(safepath.read_text(path, "keeps finished runs"))
        except (OSError, ValueError, RecursionError):
            return path, "not valid JSON"
        if not isinstance(data, dict) or not all(isinstance(data.get(k), list) for k in ("allocations", "events")):
            return path, "not a unit file"
        bad = _bad_allocation_row(data["allocations"], entry)
        if bad is not None:
            return path, f"not a unit file (allocation row {bad[0]}: {bad[1]})"
        path = self.folder / entry["columns"]
        try:
            with self._columns(entry) as z:
                eb.unpack(z)
                runs = eb.runs_of(z)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, eb.PackError) as exc:
            return path, f"not a uavsim file of rows by column ({show(str(exc), 80)})"
        if runs != set(entry["runs"]):
            return path, "its rows are not those of the runs the manifest lists"
        return None

    def _columns(self, entry: dict):
        """The unit's packed rows (a plain ``.npz``: never a pickle), open; close it after use."""
        f = safepath.open_file(self.folder / entry["columns"], "rb", "keeps finished runs")
        try:
            return _Loaded(f, np.load(f, allow_pickle=False))
        except BaseException:
            f.close()
            raise

    def done_runs(self) -> dict[str, set[int]]:
        """Runs already finished, by mode label."""
        out: dict[str, set[int]] = {}
        for entry in self.finished:
            out.setdefault(entry["mode"], set()).update(entry["runs"])
        return out

    def load_into(self, results) -> None:
        """Put the finished units' rows into ``results``."""
        for entry in self.finished:
            data = json.loads(safepath.read_text(self.folder / entry["file"], "keeps finished runs"))
            timeline = []
            if entry.get("timeline"):
                with safepath.open_file(self.folder / entry["timeline"], "rb", "keeps finished runs") as f, \
                        np.load(f, allow_pickle=False) as z:
                    timeline = [(int(k[1:]), z[k]) for k in sorted(z.files, key=lambda k: int(k[1:]))]
            with self._columns(entry) as z:
                packed = {k: z[k] for k in z.files}
            results.add_unit(entry["mode"], packed, [tuple(r) for r in data["allocations"]],
                             [tuple(r) for r in data["events"]], timeline)

    # -- saving ---------------------------------------------------------------
    def save(self, label: str, runs, payload) -> None:
        """Keep a finished unit, then record it (with its checksums) in the manifest."""
        rows, allocations, events, timeline = payload
        runs = sorted(int(r) for r in runs)
        stem = unit_stem(label, runs)
        entry = {"mode": label, "runs": runs, "file": stem + ".json", "columns": stem + ".rows.npz"}
        if isinstance(allocations, dict):  # packed by column (Results.packed_allocations): rows, in the file's order
            allocations = ab.ordered_rows([label], [(0, ab.unpack(allocations))])
        text = json.dumps({"allocations": allocations, "events": events}, default=_plain)
        atomic_write_text(self.folder / entry["file"], text)
        entry["sha256"] = hashlib.sha256(text.encode("utf-8")).hexdigest()
        with replacing(self.folder / entry["columns"], ".npz") as tmp:  # a fresh file, renamed: no link followed
            np.savez(tmp, **rows)
            entry["columns_sha256"] = file_sha256(tmp)
        if timeline:
            entry["timeline"] = stem + ".npz"
            with replacing(self.folder / entry["timeline"], ".npz") as tmp:  # a fresh file, renamed: no link followed
                np.savez(tmp, **{f"r{run}": series for run, series in timeline})
                entry["timeline_sha256"] = file_sha256(tmp)
        self.finished.append(entry)
        self.write_manifest(False)

    def write_manifest(self, complete: bool, extra: dict | None = None) -> None:
        body = {**self.manifest, **(extra or {}), "identity": self.identity, "complete": complete}
        if not complete:
            body["checkpoint_format"] = CHECKPOINT_FORMAT
            body["finished"] = self.finished
        atomic_write_json(self.out / "manifest.json", body)

    def close(self, manifest: dict) -> None:
        """Everything is written: the final manifest, and no partial files."""
        self.write_manifest(True, manifest)
        if safepath.is_link(self.folder):  # planted during the command: the link goes, never what it points to
            os.unlink(self.folder)
        else:
            shutil.rmtree(self.folder, ignore_errors=True)
        release_pid(self.lock)


class _Loaded:
    """An open ``.npz`` and the file under it, closed together."""

    def __init__(self, f, z) -> None:
        self.f, self.z = f, z

    def __enter__(self):
        return self.z

    def __exit__(self, *exc) -> None:
        self.z.close()
        self.f.close()


def release_pid(lock) -> None:
    """Empty the lock file of a finished command (the lock itself is held until the process ends): its pid
    served only the message of a second writer, and a finished folder is the same bytes whoever wrote it."""
    try:
        lock.seek(0)
        lock.truncate()
        lock.flush()
    except (OSError, ValueError, AttributeError):
        pass


def unit_stem(label: str, runs) -> str:
    """The file name (without suffix) of a unit: derived from its mode and runs, never taken from a file."""
    return f"mode-{label}-runs-{min(runs)}-{max(runs)}"
