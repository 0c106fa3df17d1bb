"""Nothing lost: finished runs are kept as they finish, so that ``--resume`` need not redo them.

While ``uavsim run`` or ``compare`` works, ``DIR/manifest.json`` says
``"complete": false`` and lists the finished runs of every mode; each finished
unit (a group of runs simulated together) is kept in ``DIR/.partial/``: its episode rows by column in
``.rows.npz`` (plain arrays, never unpickled), its allocations and events as
JSON, its throughput timeline in ``.npz``. An
interrupted command (Ctrl-C, SIGTERM, a crash) therefore leaves complete files
only. ``--resume`` checks that the scenario is the one that was interrupted,
loads the finished runs and simulates the rest; since a run never depends on
the runs computed with it, the outputs are byte for byte those of an
uninterrupted command. When everything is written, ``.partial/`` is removed
and the manifest says ``"complete": true``.

Nothing in ``DIR`` is taken as uavsim wrote it. The manifest is read only up to twice what the command
writes (and nested at most :data:`MANIFEST_DEPTH` deep); its ``finished`` entries must name a mode label
that names no path, distinct runs in range, and exactly the file names uavsim gives that unit, so nothing
outside ``DIR/.partial/`` is ever read. A unit's files are read only when each is at most twice the most
uavsim writes for that unit (:class:`UnitSpec`, from the scenario: the unit's runs, the episodes, slots
and UAVs; a ``.npz`` by its zip directory and ``.npy`` headers, before anything is inflated), matches the
SHA-256 the manifest records, and holds, field by field, what uavsim writes for the scenario (every check
is in :class:`UnitSpec`). A unit that fails is dropped with a one-line warning and its runs are simulated
again. The checksums carry no secret: a file rewritten together with its checksum passes them, and is
caught only if a field is out of what uavsim writes; a plausible value (a throughput doubled) is not.
The final manifest records each output's SHA-256 too: ``--resume`` takes a folder as finished only if it
still holds them (:func:`unfinished` says what that does and does not protect).

One writer per folder: :func:`lock_out` takes an exclusive ``fcntl.flock`` on
the folder ``DIR/.uavsim.lock`` (0700: no other user can open it, so none can
hold or block the lock) for the life of the process; a second process gets a
one-line error at once, naming the holder. ``rm`` cannot remove the lock
folder; if ``rm -r`` does, the holder stops at its next commit (exit 1)
rather than write beside another writer.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import fcntl
import hashlib
import json
import math
import os
import shutil
import stat
import sys
from pathlib import Path

import numpy as np

from uavsim.io import allocation_blocks as ab
from uavsim.io import episode_blocks as eb
from uavsim.io import safepath
from uavsim.io.atomic import atomic_write_json, atomic_write_text, replacing
from uavsim.io.columns import CSV_METRICS
from uavsim.io.outfolder import MAX_MANIFEST_BYTES
from uavsim.io.untrusted import UntrustedFile, human, npz_headers, parse_json, read_bytes, read_npz
from uavsim.plugin.errors import ScenarioError, one_line, show
from uavsim.io.provenance import differences, provenance
from uavsim.scenario.schema import EVENT_KINDS, Scenario, is_dynamic, recorded, uav_columns

CMDLINE = "<command line>"
LOCK = ".uavsim.lock"
#: How the finished units are kept, recorded in the manifest while a command works. 2: a unit's episode
#: rows by column in ``.rows.npz`` (:func:`uavsim.io.episode_blocks.pack`); 1 (older versions, no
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


def check_out(out: Path, outputs=(), access: bool = True) -> None:
    """What an output folder would be refused for, checked without creating or changing anything: a file where
    the folder (or one above it) must be, a link or a folder where one of ``outputs`` (file names the command
    writes) goes, and with ``access`` a folder that cannot be created or written into. Exit 2 with the reason
    (``ScenarioError``)."""
    out = Path(out)
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            where = "is a file" if parent == out else f"lies below {parent}, which is a file"
            raise ScenarioError(CMDLINE, "--out", f"{out} {where}, not a folder")
        if parent.exists():
            if access and not os.access(parent, os.W_OK | os.X_OK):
                why = "Read-only file system" if os.statvfs(parent).f_flag & os.ST_RDONLY else "Permission denied"
                raise ScenarioError(CMDLINE, "--out", f"cannot create {out} ({why})" if parent != out
                                    else f"cannot write into {out} ({why})")
            break
    for name in outputs:
        safepath.no_link(out / name, "writes an output")
        if (out / name).is_dir():
            raise ScenarioError(CMDLINE, "--out", f"{out / name} is a folder, where uavsim writes a file")


def prepare_out(out: Path, outputs=()) -> None:
    """:func:`check_out`, then create the folder: exit 2 with the reason if it cannot be one, before anything
    runs. Here the folder is created and then locked, so the system gives the reason a folder cannot be
    written (a read-only file system, no permission) itself."""
    out = Path(out)
    check_out(out, outputs, access=False)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot create {out} ({exc.strerror})") from None


#: The name of the holder's ``"PID UID"`` inside the lock folder, for a second writer's message.
HOLDER = "holder"
#: How often :func:`lock_out` starts again when the lock folder is removed or replaced while it takes it.
_ATTEMPTS = 8


class LockLost(RuntimeError):
    """The lock folder of ``out`` no longer is the one this process locked (``rm -r``, a rename): another uavsim
    may be writing there, so this command stops (exit 1) and writes nothing more."""

    def __init__(self, out: Path, path: Path) -> None:
        super().__init__(f"{path} was removed while this command wrote: another uavsim may be writing {out}")


class OutLock:
    """The lock of one output folder, held by this process until it ends (:func:`lock_out`)."""

    def __init__(self, out: Path, path: Path, fd: int) -> None:
        self.out, self.path, self.fd = out, path, fd

    def fileno(self) -> int:
        return self.fd

    def intact(self) -> bool:
        """Whether ``OUT/.uavsim.lock`` still names the folder this process locked."""
        return _same(self.fd, self.path)

    def check(self) -> None:
        """Raise :class:`LockLost` unless the lock is :meth:`intact`: called before every commit (a finished unit,
        the outputs, the final manifest), so a writer whose lock was removed stops at its next one."""
        if not self.intact():
            raise LockLost(self.out, self.path)

    def write_holder(self) -> None:
        """Put ``"PID UID"`` into ``holder`` (0600), renamed into place: a reader sees the old text or the new."""
        tmp = f"{HOLDER}.{os.getpid()}.tmp"
        try:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp, dir_fd=self.fd)  # left by a crashed process that had this pid
            h = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600, dir_fd=self.fd)
            try:
                os.fchmod(h, 0o600)
                os.write(h, f"{os.getpid()} {os.geteuid()}\n".encode("ascii"))
            finally:
                os.close(h)
            os.replace(tmp, HOLDER, src_dir_fd=self.fd, dst_dir_fd=self.fd)
        except OSError:
            pass  # the lock is what counts; the pid is only for the message

    def clear_holder(self) -> None:
        with contextlib.suppress(OSError):
            os.unlink(HOLDER, dir_fd=self.fd)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


#: The locks this process holds, by the lock folder's real path. Taking one again returns it while
#: ``OUT/.uavsim.lock`` still names what was locked (a lock folder removed since is locked afresh).
_HELD: dict[str, OutLock] = {}


@atexit.register
def _release_held() -> None:
    """Close the held locks as the interpreter ends (the kernel would release them; this says so to Python)."""
    for lock in _HELD.values():
        lock.close()
    _HELD.clear()


def _same(fd: int, path) -> bool:
    """Whether ``path`` (not followed, if a link) still names the file or folder open as ``fd``."""
    try:
        a, b = os.fstat(fd), os.stat(path, follow_symlinks=False)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _user(uid: int) -> str:
    import pwd

    try:
        return f"user {pwd.getpwuid(uid).pw_name}"
    except (KeyError, OverflowError):
        return f"uid {uid}"


def _holder(text: str) -> str:
    """``(pid N, user U)`` from what a holder wrote (``"PID UID"``; a bare pid, as older lock files hold, too)."""
    parts = text.split()
    if not 1 <= len(parts) <= 2 or not all(p.isdigit() and len(p) <= 10 for p in parts):
        return ""
    return f" (pid {parts[0]}" + (f", {_user(int(parts[1]))}" if len(parts) == 2 else "") + ")"


def _flock_holder(fd: int) -> tuple[int, int | None] | None:
    """The pid and effective uid of the process holding the ``flock`` on what is open as ``fd``, read from
    Linux's ``/proc/locks``; None where that is not known (another system, a pid of another namespace)."""
    st = os.fstat(fd)
    want = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as f:
            for line in f:
                fields = line.split()
                if "->" not in fields and len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == want \
                        and fields[4].isdigit() and int(fields[4]) > 0:
                    return int(fields[4]), _euid(int(fields[4]))
    except OSError:
        pass
    return None


def _euid(pid: int) -> int | None:
    """A process's effective uid, from ``/proc/PID/status`` (its folder's owner is root for a process that
    made itself non-dumpable)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("Uid:") and len(line.split()) >= 3 and line.split()[2].isdigit():
                    return int(line.split()[2])
    except OSError:
        pass
    return None


def _named(fd: int) -> str:
    """Who holds the lock folder open as ``fd``: its ``holder`` file, else ``/proc/locks`` (the file deleted)."""
    text = ""
    try:
        h = os.open(HOLDER, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, dir_fd=fd)
    except OSError:
        pass
    else:
        try:
            text = os.read(h, 64).decode("ascii", errors="replace")
        except OSError:
            pass
        finally:
            os.close(h)
    if _holder(text):
        return _holder(text)
    who = _flock_holder(fd)
    if who is None:
        return ""
    return f" (pid {who[0]}" + (f", {_user(who[1])})" if who[1] is not None else ")")


def _busy(out, holder: str) -> ScenarioError:
    return ScenarioError(CMDLINE, "--out", f"{out} is being written by another uavsim process{holder}; wait for it "
                         "or choose another --out")


def _taken(fd: int) -> bool:
    """``flock`` without waiting: True if taken, False if another open file holds it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise
        return False
    return True


def lock_out(out: Path) -> OutLock:
    """Take the exclusive lock of ``out`` for this process (released when it ends) and return it.

    The lock is the folder ``OUT/.uavsim.lock``, made 0700 and opened without following a link: an
    exclusive ``flock`` on it, taken without waiting, so a second writer is refused at once with one line
    naming the holder (its pid and user, from ``OUT/.uavsim.lock/holder``, or from Linux's ``/proc/locks``
    if that file was deleted).

    Protected, and why:

    * No other user can hold or block it: ``flock`` needs an open descriptor, and no other user can open a
      0700 folder they do not own (an ``O_PATH`` descriptor, which needs no permission, cannot be flocked).
      ``OUT`` itself is not locked: anyone who can read ``OUT`` could lock it and keep uavsim out.
    * Removing the lock does not let a second writer in unnoticed: ``rm OUT/.uavsim.lock`` fails on a
      folder, and deleting ``holder`` only loses the name from the file. After ``rm -r`` (or a rename) a
      second writer could lock a new folder, so the holder checks before every commit (each finished unit,
      the outputs, the final manifest; :meth:`OutLock.check`) that ``OUT/.uavsim.lock`` is still the folder
      it locked, and otherwise stops with one line and exit 1, writing nothing more.
    * Nothing is followed or shared: a link at ``OUT/.uavsim.lock`` is refused, and so is a lock folder or
      file of another owner (planted in a shared folder). A lock file of an older uavsim, owned by this
      user, is replaced by the folder once no process holds it. A lock folder whose mode was widened (say
      ``chmod -R a+rX OUT``) is made anew: another user may have opened it while it was readable, and a
      descriptor outlives any ``chmod``.

    Not protected: root (it opens any folder, and is trusted); between two commits both writers may write (a unit's
    files, a trace), the first stopping at its next commit; a user allowed to write ``OUT`` itself (mode
    777 without the sticky bit) can rename the lock folder away, which stops the holder at its next commit,
    as such a user can delete its outputs too.
    """
    out = Path(out)
    path = out / LOCK
    key = os.path.join(os.path.realpath(out), LOCK)
    held = _HELD.pop(key, None)
    if held is not None:
        if held.intact():
            _HELD[key] = held
            held.write_holder()
            return held
        held.close()  # removed since: this command locks the folder there now
    for _ in range(_ATTEMPTS):
        fd = _open_lock(out, path)
        if fd is None:
            continue
        try:
            mode = stat.S_IMODE(os.fstat(fd).st_mode)
            wide = mode & 0o077  # others could open it until now, and a descriptor outlives any chmod
            if not _taken(fd) and not (wide and _foreign(fd)):
                raise _busy(out, _named(fd))
            if not _same(fd, path):  # removed or replaced before the flock: lock what is there now
                os.close(fd)
                continue
            if wide:  # made anew, so that no descriptor opened while it was readable locks it
                _retire(fd, path)
                os.close(fd)
                continue
            if mode != 0o700:  # narrowed by hand: no one else could open it, so 0700 again is enough
                os.fchmod(fd, 0o700)
        except BaseException:
            with contextlib.suppress(OSError):
                os.close(fd)
            raise
        lock = OutLock(out, path, fd)
        lock.write_holder()
        _HELD[key] = lock
        return lock
    raise ScenarioError(str(path), "", "was removed or replaced each time uavsim took it; is another program "
                        "cleaning the folder?")


def _open_lock(out: Path, path: Path) -> int | None:
    """The lock folder, made if missing, open; None if it changed meanwhile (the caller tries again)."""
    try:
        os.mkdir(path, 0o700)  # never follows a link; the umask can only narrow 0700
    except FileExistsError:
        pass
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot create the lock folder {path} ({exc.strerror})") from None
    try:
        fd = safepath.open_fd(path, os.O_RDONLY | os.O_DIRECTORY, "keeps its lock")
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        _replace_file(out, path)
        return None
    except OSError as exc:
        owner = _owner(path)
        if isinstance(exc, PermissionError) and owner is not None and owner != os.geteuid():
            raise _not_ours(path, owner, "folder") from None
        raise ScenarioError(CMDLINE, "--out", f"cannot open the lock folder {path} ({exc.strerror})") from None
    uid = os.fstat(fd).st_uid
    if uid != os.geteuid():
        os.close(fd)
        raise _not_ours(path, uid, "folder")
    return fd


def _replace_file(out: Path, path: Path) -> None:
    """A file where the lock folder goes: an older uavsim's lock file of this user is removed once no process
    holds it; anything else is refused."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(str(path), "", "not a folder, where uavsim keeps its lock: remove it")
    if st.st_uid != os.geteuid():
        raise _not_ours(path, st.st_uid, "file")
    try:
        fd = safepath.open_fd(path, os.O_RDONLY | os.O_NONBLOCK, "keeps its lock")
    except FileNotFoundError:
        return
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot open the lock file {path} ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():  # replaced since the lstat
            return
        if not _taken(fd):  # an older uavsim is writing
            raise _busy(out, _holder(os.read(fd, 64).decode("ascii", errors="replace")))
        if _same(fd, path):
            os.unlink(path)
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot replace the lock file {path} ({exc.strerror})") from None
    finally:
        os.close(fd)


def _foreign(fd: int) -> bool:
    """Whether the ``flock`` on what is open as ``fd`` is held by a process of another user (known on Linux)."""
    who = _flock_holder(fd)
    return who is not None and who[1] is not None and who[1] != os.geteuid()


def _retire(fd: int, path: Path) -> None:
    """Remove the lock folder open as ``fd``: its files, then itself (refused with one line if it cannot)."""
    try:
        for name in os.listdir(fd):
            os.unlink(name, dir_fd=fd)
        os.rmdir(path)  # never follows a link, and removes only an empty folder
    except OSError as exc:
        mode = stat.S_IMODE(os.fstat(fd).st_mode)
        raise ScenarioError(str(path), "", f"others could open this lock folder (mode {mode:o}) and uavsim cannot "
                            f"make it anew ({exc.strerror}): remove it") from None


def _owner(path) -> int | None:
    try:
        return os.lstat(path).st_uid
    except OSError:
        return None


def _not_ours(path, uid: int, kind: str) -> ScenarioError:
    return ScenarioError(CMDLINE, "--out", f"the lock {kind} {path} belongs to {_user(uid)}, not to this user; only "
                         f"its owner's uavsim writes into that folder (remove the {kind} if no one is writing)")


# -- what uavsim writes for a unit: its files' sizes at most, and every check of their fields ----------------

#: How deep a unit's JSON nests: ``{"allocations": [[...], ...], "events": [[...], ...]}``, never deeper.
UNIT_DEPTH = 3
#: How deep a manifest nests: the scenario's own limit (16) and a few levels around it.
MANIFEST_DEPTH = 32
#: The most characters of a number in a unit's JSON: ``repr`` of a double (``-1.2345678901234567e-300``) or an int64.
_NUMBER = 24
#: The longest ``details`` of an event the engine logs ("uav 12 at (3, 4) with 4512.5 J", "PT to (1, 2, 0)").
DETAILS_MAX = 120
#: What one array of ``numpy.savez`` costs besides its data: its ``.npy`` header (128 bytes) and its zip entries
#: with their zip64 fields (about 200 bytes), rounded up.
_NPZ_MEMBER = 512
#: The events the engine logs besides the scenario's own kinds (:data:`uavsim.scenario.schema.EVENT_KINDS`).
ENGINE_EVENTS = ("check", "relay_replaced", "depletion")
#: The arrays of a unit's ``.rows.npz`` before its columns (:func:`uavsim.io.episode_blocks.pack`), with their dtypes.
_INDEX_DTYPES = {"episode": np.int64, "lanes": np.int64, "width": np.int64, "dense": np.bool_, "runs": np.int64,
                 "uavs": np.int64, "role": np.int8}
#: The dtypes a column added by a plugin is kept in (:func:`uavsim.io.episode_blocks.value_column`).
_PLUGIN_DTYPES = (np.dtype(np.int64), np.dtype(np.uint64), np.dtype(np.float64))


class Unfit(Exception):
    """A unit file that is not what uavsim writes for the unit the manifest lists: ``path`` and why (one line)."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def _whole(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class UnitSpec:
    """What uavsim writes for a unit (some runs of one mode) of the scenario ``s``: the most bytes of each of its
    files, and the check of every field of them. All the checks of a unit's content are here.

    Per run, the engine writes (docs/model.md#dynamics): one allocation at time 0 of the initial fleet; in a
    dynamic scenario, one more at most per dynamicity check and per relay replaced; a depletion event per UAV
    and episode at most (a battery is full again at the next episode); in a dynamic scenario also one event
    per check, per scheduled event (a ``rate`` event at most once a slot) and per relay replaced.
    """

    def __init__(self, s: Scenario) -> None:
        self.episodes, self.steps = s.episodes, s.steps
        self.end = self.episodes * self.steps  # slots of the schedule (docs/model.md#runs)
        self.count, self.columns = s.uav.count, uav_columns(s)
        (mx, my), (l1, l2) = s.world.regions, s.world.grid
        self.regions = mx * my
        self.max_hops = (l1 - 1) + (l2 - 1)  # a flight's Manhattan distance, cell to cell inside the grid
        # No UAV ever holds more than its draw allowed or a joiner brought: energy is only spent.
        self.max_energy = max([s.uav.energy_max] + [float(ev.energy) for ev in s.events
                                                         if ev.kind == "uav_join" and "energy" in ev])
        self.dynamic = is_dynamic(s)
        self.kinds = (*ENGINE_EVENTS, *EVENT_KINDS) if self.dynamic else ("depletion",)
        deaths = self.columns * self.episodes
        if self.dynamic:
            every = s.dynamics.check_every
            checks = self.end // every + 1 if every else self.episodes
            happen = sum(1 if "time" in ev else self.end for ev in s.events)
            failures = sum(1 if "time" in ev else self.end for ev in s.events if ev.kind == "uav_failure")
            replaced = deaths + failures
            self.allocations_per_run = 1 + checks + replaced
            self.events_per_run = deaths + checks + happen + replaced
        else:
            self.allocations_per_run, self.events_per_run = 1, deaths

    # -- sizes: twice the most uavsim writes ----------------------------------
    def json_bytes(self, label: str, runs) -> int:
        """Twice the most bytes of a unit's JSON (its allocation and event rows) for mode ``label``'s ``runs``."""
        name = len(json.dumps(label))
        allocation = 2 + name + 6 * _NUMBER + len('"sensing"') + 7 * 2 + 2  # a row, its separators, the ", " after
        kind = 2 + max(len(k) for k in (*ENGINE_EVENTS, *EVENT_KINDS))
        event = 2 + name + 3 * _NUMBER + kind + 2 + 2 * DETAILS_MAX + len("false") + 6 * 2 + 2
        n = len(runs)
        most = 64 + n * (self.allocations_per_run * self.columns * allocation + self.events_per_run * event)
        return 2 * most

    def rows_shapes(self, runs, values: int) -> dict[str, tuple]:
        """The shape of every array of a unit's ``.rows.npz`` (``values`` columns after ``role``): one block per
        episode, each with every run of the unit as a lane and every UAV column."""
        n, e = len(runs), self.episodes
        rows = e * n * self.columns
        return {"episode": (e,), "lanes": (e,), "width": (e,), "dense": (e,), "runs": (e * n,), "uavs": (0,),
                "role": (rows,), **{f"v{c}": (rows,) for c in range(values)}}

    def rows_bytes(self, runs, values: int) -> int:
        """Twice the most bytes of a unit's ``.rows.npz``, on disk and inflated alike (``numpy.savez`` stores)."""
        shapes = self.rows_shapes(runs, values)
        data = sum(math.prod(shape) * (1 if name in ("dense", "role") else 8) for name, shape in shapes.items())
        return 2 * (data + _NPZ_MEMBER * (len(shapes) + 1))

    def timeline_bytes(self, runs) -> int:
        """Twice the most bytes of a unit's timeline ``.npz``: one float64 per slot and run."""
        return 2 * (len(runs) * (self.end * 8 + _NPZ_MEMBER) + _NPZ_MEMBER)

    # -- the unit's JSON ------------------------------------------------------
    def unit_json(self, data, label: str, runs) -> str | None:
        """Why ``data`` (a unit's JSON) is not what uavsim writes for mode ``label``'s ``runs``, or None."""
        if not isinstance(data, dict) or sorted(data) != ["allocations", "events"] \
                or not all(isinstance(data[k], list) for k in data):
            return "not a unit file (an object of two lists, allocations and events)"
        bad = self.allocations(data["allocations"], label, runs)
        if bad is not None:
            return f"not a unit file ({bad})"
        bad = self.events(data["events"], label, runs)
        return None if bad is None else f"not a unit file ({bad})"

    def allocations(self, rows: list, label: str, runs) -> str | None:
        """Why allocation rows are not those uavsim writes for mode ``label``'s ``runs``, or None.

        Each row is ``[mode, time, run, uav, role, region, energy, hops]`` with every field in range; the rows
        come by run, then time (as ``allocations.csv``); an allocation lists the initial fleet 0 .. N-1, then the
        UAVs that joined, each once, with one relay at most; every run starts with its allocation at time 0 (in
        a static scenario, its only one)."""
        for n, row in enumerate(rows):
            bad = self._allocation_row(row, label, runs)
            if bad is not None:
                return f"allocation row {n}: {bad}"
        made = {run: 0 for run in runs}
        last = None
        i = 0
        while i < len(rows):  # one allocation at a time: it starts at UAV 0, the rows of one run and time
            _, time, run, uav = rows[i][:4]
            if last is not None and (run, time) < last:
                return f"allocation row {i}: run {run}, time {show(time)} comes after run {last[0]}, time " \
                       f"{show(last[1])} (uavsim writes the rows by run, then time)"
            if uav != 0:
                return f"allocation row {i}: UAV {uav} starts an allocation (each lists UAV 0 first)"
            if not made[run] and time != 0:
                return f"allocation row {i}: run {run} starts at time {show(time)}, not with its allocation at 0"
            j = i + 1
            while j < len(rows) and rows[j][2] == run and rows[j][1] == time and rows[j][3] != 0:
                j += 1
            uavs = [r[3] for r in rows[i:j]]
            if uavs[:self.count] != list(range(self.count)) or any(b <= a for a, b in zip(uavs, uavs[1:])):
                return f"allocation rows {i} .. {j - 1}: UAVs {show(uavs)}, where an allocation lists UAVs 0 .. " \
                       f"{self.count - 1} and then those that joined, each once"
            if sum(r[4] == "relay" for r in rows[i:j]) > 1:
                return f"allocation rows {i} .. {j - 1}: two relays in one allocation"
            made[run] += 1
            if made[run] > self.allocations_per_run:
                return f"allocation row {i}: run {run} has more than the {self.allocations_per_run} allocations " \
                       "uavsim makes at most in this scenario"
            last, i = (run, time), j
        for run in runs:
            if not made[run]:
                return f"allocations: run {run} has none (uavsim writes the first allocation of every run, at time 0)"
        return None

    def _allocation_row(self, row, label: str, runs) -> str | None:
        if not (isinstance(row, list) and len(row) == len(ab.FIELDS) + 1):
            return f"must be a list of {len(ab.FIELDS) + 1} values"
        mode, time, run, uav, role, region, energy, hops = row
        if mode != label:
            return f"mode {show(mode)} in a unit of mode {show(label)}"
        if not _number(time) or not 0 <= time <= self.end:
            return f"time {show(time)} is outside the schedule (0 .. {self.end} = episodes x steps)"
        if not self.dynamic and time != 0:
            return f"time {show(time)}: a static scenario is allocated once, at time 0"
        if not _whole(run) or run not in runs:
            return f"{show(row)} is not a row of mode {show(label)}, runs {sorted(runs)} (run {show(run)})"
        if not _whole(uav) or not 0 <= uav < self.columns:
            return f"UAV {show(uav)} is not one of the scenario's UAVs 0 .. {self.columns - 1}"
        if role not in ab.ROLES:
            return f"{show(row)} is not a row of mode {show(label)}, runs {sorted(runs)} (role {show(role)})"
        if not _whole(region) or not -1 <= region < self.regions:
            return f"region {show(region)} is outside -1 .. {self.regions - 1}"
        if role != "relay" and (role == "sensing") != (region >= 0):
            return f"role {role} with region {region} (a UAV senses exactly when it has a region)"
        if not _number(energy):
            return f"{show(row)} is not a row of mode {show(label)}, runs {sorted(runs)} (energy {show(energy)})"
        if energy > self.max_energy:
            return f"energy {show(energy)} J is more than a UAV of this scenario holds ({self.max_energy:g} J)"
        if not _whole(hops) or not 0 <= hops <= self.max_hops:
            return f"hops {show(hops)} is outside 0 .. {self.max_hops} (a flight inside the grid)"
        return None

    def events(self, rows: list, label: str, runs) -> str | None:
        """Why event rows are not those uavsim writes for mode ``label``'s ``runs``, or None: each is ``[mode, time,
        run, kind, details, dynamicity, reallocated]`` with every field in range, by run, then time."""
        last = None
        counts = {run: 0 for run in runs}
        for n, row in enumerate(rows):
            bad = self._event_row(row, label, runs)
            if bad is not None:
                return f"event row {n}: {bad}"
            if last is not None and (row[2], row[1]) < last:
                return f"event row {n}: comes after run {last[0]}, time {last[1]} (uavsim writes the rows by run, " \
                       "then time)"
            last = (row[2], row[1])
            counts[row[2]] += 1
            if counts[row[2]] > self.events_per_run:
                return f"event row {n}: run {row[2]} has more than the {self.events_per_run} events uavsim logs at most"
        return None

    def _event_row(self, row, label: str, runs) -> str | None:
        if not (isinstance(row, list) and len(row) == 7):
            return "must be a list of 7 values"
        mode, time, run, kind, details, level, again = row
        if mode != label:
            return f"mode {show(mode)} in a unit of mode {show(label)}"
        if not _number(time) or not 0 <= time <= self.end:
            return f"time {show(time)} is outside the schedule (0 .. {self.end} = episodes x steps)"
        if not _whole(run) or run not in runs:
            return f"run {show(run)} is not one of the unit's runs {sorted(runs)}"
        if kind not in self.kinds:
            return f"kind {show(kind)} is not an event uavsim logs in this scenario ({', '.join(self.kinds)})"
        if not (isinstance(details, str) and len(details) <= DETAILS_MAX and details.isascii()
                and details.isprintable()):
            return f"details {show(details)} are not a line uavsim writes"
        if kind == "depletion":
            if level != "" or again is not False:
                return f"a depletion with dynamicity {show(level)} and reallocated {show(again)} (uavsim logs " \
                       "\"\" and false)"
        elif not (_number(level) and level >= 0 and isinstance(again, bool)):
            return f"dynamicity {show(level)} and reallocated {show(again)}: not a level >= 0 and true or false"
        return None

    # -- the rows by column ---------------------------------------------------
    def rows_headers(self, headers: dict, runs, values: int) -> str | None:
        """Why the arrays of a ``.rows.npz`` (``{name: (shape, dtype)}``, read from its headers before any data)
        are not those uavsim writes for ``runs`` with ``values`` columns after ``role``, or None."""
        shapes = self.rows_shapes(runs, values)
        missing = [k for k in shapes if k not in headers]
        if missing:
            return f"no {missing[0]!r} array" + (" (a column is missing)" if missing[0].startswith("v") else "")
        extra = sorted(k for k in headers if k not in shapes)
        if extra:
            return f"unexpected arrays {', '.join(extra[:5])} ({values} columns after role, v0 .. v{values - 1})"
        for name, shape in shapes.items():
            got, dtype = headers[name]
            if tuple(got) != shape:
                what = "a column's length does not match the blocks' shapes" if name.startswith("v") else \
                    "the arrays' lengths do not match the blocks' shapes"
                return f"{what} ({name!r} has shape {show(tuple(got))}, where uavsim writes {shape} for " \
                       f"{len(runs)} runs x {self.episodes} episodes x {self.columns} UAVs)"
            if dtype not in self._dtypes(name):
                return f"{name!r} is {dtype}, where uavsim writes {' or '.join(map(str, self._dtypes(name)))}"
        return None

    def _dtypes(self, name: str) -> tuple:
        if name in _INDEX_DTYPES:
            return (np.dtype(_INDEX_DTYPES[name]),)
        c = int(name[1:])
        if c < len(CSV_METRICS):
            return (np.dtype(np.float64 if CSV_METRICS[c].kind == "float" else np.int64),)
        return _PLUGIN_DTYPES

    def rows_values(self, a: dict, runs) -> str | None:
        """Why the arrays of a ``.rows.npz`` (shapes and dtypes checked) do not hold the rows uavsim writes for
        ``runs``: every episode once, each with every run of the unit and every UAV; roles, regions, moves,
        transmissions and throughput in range; every float finite. None if they do."""
        n = len(runs)
        if sorted(a["episode"].tolist()) != list(range(self.episodes)):
            return f"'episode' holds {show(a['episode'].tolist())}, where uavsim writes each of 0 .. " \
                   f"{self.episodes - 1} once"
        if (a["lanes"] != n).any() or (a["width"] != self.columns).any() or not a["dense"].all():
            return f"a block is not {n} runs x {self.columns} UAVs (uavsim writes every UAV of every run of the unit)"
        if (np.sort(a["runs"].reshape(self.episodes, n), axis=1) != np.array(sorted(runs))).any():
            return "its rows are not those of the runs the manifest lists"
        role = a["role"]
        if role.size and not (0 <= role.min() and role.max() < len(eb.ROLES)):
            return "'role' holds an unknown role code"
        col = {m.name: a[f"v{c}"] for c, m in enumerate(CSV_METRICS)}
        region = col["region"]
        if region.size and not (-1 <= region.min() and region.max() < self.regions):
            return f"'region' holds {int(region.min() if region.min() < -1 else region.max())}, outside -1 .. " \
                   f"{self.regions - 1}"
        if ((role != eb.RELAY) & ((role == eb.SENSING) != (region >= 0))).any():
            return "a role does not go with its region (a UAV senses exactly when it has a region)"
        for name in ("moves", "transmissions"):
            v = col[name]
            if v.size and not (0 <= v.min() and v.max() <= self.steps):
                return f"{name!r} holds {int(v.min() if v.min() < 0 else v.max())}, outside 0 .. {self.steps} (steps)"
        for name, v in a.items():
            if v.dtype == np.float64 and not np.isfinite(v).all():
                return f"{name!r} holds a non-finite number"
        if (col["throughput"] < 0).any():
            return "'throughput' holds a negative number"
        for name in ("energy_start", "energy_75", "energy_end"):
            if (col[name] > self.max_energy).any():
                return f"{name!r} holds {float(col[name].max()):g} J, more than a UAV of this scenario holds " \
                       f"({self.max_energy:g} J)"
        return None

    # -- the timeline ---------------------------------------------------------
    def timeline_headers(self, headers: dict, runs) -> str | None:
        """Why the arrays of a timeline ``.npz`` are not ``r<run>`` for each run of the unit, one float64 per slot."""
        want = {f"r{run}" for run in runs}
        if set(headers) != want:
            return f"arrays {', '.join(sorted(headers)[:5]) or 'none'}, where uavsim writes " \
                   f"{', '.join(sorted(want)[:5])} (one r<run> per run of the unit)"
        for name, (shape, dtype) in headers.items():
            if tuple(shape) != (self.end,) or dtype != np.float64:
                return f"{name!r} is {dtype} of shape {show(tuple(shape))}, where uavsim writes float64 of shape " \
                       f"({self.end},) (episodes x steps)"
        return None

    @staticmethod
    def timeline_values(a: dict) -> str | None:
        for name, v in a.items():
            if not (np.isfinite(v).all() and (v >= 0).all()):
                return f"{name!r} holds a negative or non-finite throughput"
        return None


class AlreadyComplete(Exception):
    """``--resume`` on a folder whose command finished, with the same identity: nothing to do (exit 0)."""

    def __init__(self, out: Path, noun: str) -> None:
        super().__init__(f"uavsim: {out}: the {noun} is complete, with the same scenario: nothing to resume, "
                         "nothing rewritten")


def output_checksums(out: Path, names) -> dict[str, str]:
    """The SHA-256 of each of the files ``names`` in ``out``, for the final manifest (:func:`unfinished`); a
    folder among them (the sweep's dataset) has none: its units carry their own."""
    return {name: file_sha256(Path(out) / name) for name in names if safepath.is_file(Path(out) / name)}


def unfinished(out: Path, manifest: dict, units: str | None = None) -> str | None:
    """Why ``out`` does not hold what its manifest, which says ``"complete": true``, lists; None if it does.

    Checked: ``outputs`` is a list of names; each is a regular file in ``out`` (not a link) or a folder;
    each file the manifest's ``sha256`` lists has that SHA-256 (``run`` and ``compare`` list their data
    files, not the figures and figure tables ``uavsim plot`` redraws in place; a sweep lists every file
    but its dataset); with ``units`` (the sweep's dataset folder),
    ``finished`` is a list and each unit file it names is in that folder with its SHA-256. So a folder whose
    command never finished (an interrupted manifest edited to say ``complete``: it lists no outputs, or
    outputs not written), or whose outputs were deleted, cut or changed since, is not taken as complete by
    ``--resume``.

    Not protected: the checksums are in the manifest itself, with no secret, so whoever rewrites an output
    and its checksum together is not noticed here (``plot`` and ``load_sweep`` check every row they read
    instead); a manifest with no ``sha256`` (written before they were recorded) is checked only for the
    presence of its outputs. The hash reads every output once, the sweep's whole dataset included.
    """
    def said(name: str) -> str:  # a name from the file, on one line
        return name if name.isprintable() and len(name) <= 200 else show(name)

    out = Path(out)
    outputs = manifest.get("outputs")
    if not isinstance(outputs, list) or not all(isinstance(n, str) and n and "/" not in n and n not in (".", "..")
                                                for n in outputs):
        return f"its outputs are not a list of file names (got {show(outputs)})"
    sums = manifest.get("sha256", {})
    if not isinstance(sums, dict):
        return f"its sha256 is not an object of file names to checksums (got {show(sums)})"
    for name in outputs:
        path = out / name
        if safepath.is_link(path) or not (safepath.is_file(path) or path.is_dir()):
            return f"{said(name)}, which it lists, is missing"
        if name in sums and (not safepath.is_file(path) or file_sha256(path) != sums[name]):
            return f"{said(name)} is not the file it finished (its SHA-256 differs from the manifest's)"
    if units is not None:
        finished = manifest.get("finished")
        if not isinstance(finished, list) or not all(isinstance(e, dict) and isinstance(e.get("file"), str)
                                                     for e in finished):
            return f"its finished units are not a list of unit entries (got {show(finished)})"
        for e in finished:
            path = out / units / e["file"]
            if "/" in e["file"] or not safepath.is_file(path):
                return f"{units}/{said(e['file'])}, a unit it lists, is missing"
            if file_sha256(path) != e.get("sha256"):
                return (f"{units}/{said(e['file'])} is not the unit it finished (its SHA-256 differs from the "
                        "manifest's)")
    return None


def interrupted_manifest(out: Path, identity: dict, noun: str = "run",
                         same: str = "scenario, options and modes", warn: bool = True,
                         units: str | None = None, max_bytes: int = MAX_MANIFEST_BYTES) -> dict | None:
    """The manifest of an interrupted command in ``out``, checked for ``--resume`` against ``identity``.

    ``--resume`` is idempotent: None when there is no manifest (nothing ran, or it stopped before it
    wrote one: the command starts from the beginning), and :class:`AlreadyComplete` when the command
    finished with this identity and the folder still holds what it wrote (:func:`unfinished`; ``units``
    is passed on to it). A manifest that says complete over a folder that is not is refused, as is
    another identity. ``warn``: one warning line when the
    interrupted command ran with other versions or on another CPU (:mod:`uavsim.io.provenance`).
    The manifest is read only when it has at most ``max_bytes`` (default: the largest manifest ``plot`` reads)
    and nests at most :data:`MANIFEST_DEPTH` deep, both checked before it is parsed.
    """
    path = Path(out) / "manifest.json"
    src = str(path)
    safepath.no_link(path, "keeps its manifest")
    if not path.exists():
        return None
    try:
        with safepath.open_file(path, "rb", "keeps its manifest") as f:
            old = parse_json(read_bytes(f, max_bytes), MANIFEST_DEPTH)
    except (OSError, UntrustedFile) as exc:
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
        reason = unfinished(Path(out), old, units)
        if reason:
            raise ScenarioError(src, "complete", f"says the {noun} finished, but {reason}; run it again without "
                                "--resume")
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

    def __init__(self, out: Path, identity: dict, manifest: dict, resume: bool, outputs=(), *,
                 labels: list[str]) -> None:
        self.out = Path(out)
        # The labels of the modes the command runs, as its units are named (uavsim.api.planned): a unit of any
        # other label is not this command's.
        self.labels = list(labels)
        self.folder = self.out / ".partial"
        self.identity = json.loads(json.dumps(identity))  # as it will read back from JSON
        self.manifest = manifest
        self.finished: list[dict] = []
        self._done: dict[str, set[int]] = {}  # runs finished, by label (done_runs)
        self.resumed = False  # True once an interrupted command's manifest is continued
        self.lock = claim_out(self.out, self.folder, outputs, "keeps finished runs")
        if resume:
            try:
                self._resume()
            except BaseException:  # refused, or complete already: the folder is left as it was
                release_pid(self.lock)
                raise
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
        old = interrupted_manifest(self.out, self.identity, str(self.identity.get("command", "run")),
                                   max_bytes=self._manifest_bytes())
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
            for name in ("file", "columns", "timeline"):
                if name in entry:  # a planted link is refused now, before anything is rewritten
                    safepath.no_link(self.folder / entry[name], "keeps a file of its own")
            self.finished.append(entry)
            self._done.setdefault(entry["mode"], set()).update(entry["runs"])

    def _bad_entry(self, entry, seen: dict) -> str | None:
        """Why a ``finished`` entry of the manifest cannot be one uavsim wrote, or None (the unit's files are
        checked when they are read, :meth:`load_into`)."""
        if not isinstance(entry, dict):
            return f"must be an object, got {show(entry)}"
        mode, runs = entry.get("mode"), entry.get("runs")
        # A label names the unit's files: one that could name a path elsewhere is never one uavsim wrote. A plain
        # label of another command is the unit's own fault (load_into drops it with a warning).
        if not isinstance(mode, str) or not mode or len(mode) > 200 or not mode.isprintable() \
                or "/" in mode or "\\" in mode:
            return f"mode: not a mode of this command, got {show(mode)}"
        as_json = self.identity["scenario"]  # the scenario as the manifest holds it (a plain dict)
        total = as_json["runs"]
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
        if "timeline" in entry and "timeline_sha256" not in entry:
            return "timeline_sha256: missing"
        return None

    def _manifest_bytes(self) -> int:
        """The most bytes of this folder's manifest that ``--resume`` reads: twice what this command writes with
        every run finished in a unit of its own, and 256 KiB for what another machine's provenance, the
        plugin list and the outputs of a finished command may add."""
        scenario = recorded(self.identity["scenario"])
        labels = self.labels or ["custom"]
        body = {**self.manifest, "identity": self.identity, "complete": False,
                "checkpoint_format": CHECKPOINT_FORMAT, "finished": []}
        empty = len(json.dumps({"finished": []}, indent=2))
        entry = max(len(json.dumps({"finished": [{
            "mode": label, "runs": [scenario.runs - 1], "file": "", "columns": "", "timeline": "",
            "sha256": "0" * 64, "columns_sha256": "0" * 64, "timeline_sha256": "0" * 64}]}, indent=2)) - empty
            + 3 * len(unit_stem(label, [scenario.runs - 1]) + ".rows.npz") for label in labels)
        modes = 4096 * len(labels)  # the finished manifest's "modes": a name and the strategies of every point
        return 2 * (len(json.dumps(body, indent=2)) + len(labels) * scenario.runs * entry + modes) + (256 << 10)

    def done_runs(self) -> dict[str, set[int]]:
        """Runs already finished, by mode label: the checkpoint's own map, kept up to date. :meth:`load_into`
        takes out of it the runs of a unit it cannot use, so that a caller who read it before loading
        simulates those runs again too."""
        return self._done

    def load_into(self, results) -> None:
        """Put the finished units' rows into ``results``, each unit read once and checked whole first
        (:meth:`_read_unit`). A unit that is not what uavsim writes for it is dropped with one warning line
        naming its file and what is wrong; its runs leave :meth:`done_runs` and are simulated again."""
        spec = UnitSpec(recorded(self.identity["scenario"]))
        dropped = False
        for entry in list(self.finished):
            try:
                packed, allocations, events, timeline = self._read_unit(entry, spec, results)
            except Unfit as bad:
                print(one_line(f"uavsim: warning: {bad.path}: {bad.reason}; its runs are simulated again"),
                      file=sys.stderr)
                self.finished.remove(entry)
                self._done.get(entry["mode"], set()).difference_update(entry["runs"])
                dropped = True
                continue
            results.add_unit(entry["mode"], packed, [tuple(r) for r in allocations], [tuple(r) for r in events],
                             timeline)
        if dropped:  # the manifest no longer lists them: interrupted again, they are not read again
            self.write_manifest(False)

    def _read_unit(self, entry: dict, spec: UnitSpec, results):
        """A unit's ``(packed rows, allocation rows, event rows, timeline)``, every read bounded by twice what
        uavsim writes for it (:class:`UnitSpec`), every file matching its checksum, every field checked
        against the scenario; else :class:`Unfit`."""
        label, runs = entry["mode"], entry["runs"]
        unit = self.folder / entry["file"]
        if label not in self.labels or label not in results.labels:
            raise Unfit(unit, f"mode {show(label)} is not a mode of this command ({', '.join(results.labels)})")
        if spec.dynamic != ("timeline" in entry):
            raise Unfit(unit, "no throughput timeline, which every unit of a dynamic scenario has" if spec.dynamic
                        else "a throughput timeline, which no unit of a static scenario has")
        values = len(results.columns) - 5
        caps = {"file": spec.json_bytes(label, runs), "columns": spec.rows_bytes(runs, values),
                "timeline": spec.timeline_bytes(runs)}
        files = {}
        try:
            for name, key in (("file", "sha256"), ("columns", "columns_sha256"), ("timeline", "timeline_sha256")):
                if name in entry:
                    files[name] = self._open_unit_file(entry[name], entry[key], caps[name])
            return self._unit_content(entry, spec, values, files, caps)
        finally:
            for f in files.values():
                f.close()

    def _open_unit_file(self, name: str, sha256: str, cap: int):
        """A unit file, open at its start once it is known to be a regular file of at most ``cap`` bytes whose
        SHA-256 is ``sha256``; else :class:`Unfit`. A link is refused (exit 2), never followed."""
        path = self.folder / name
        if not safepath.is_file(path):
            safepath.no_link(path, "keeps a file of its own")
            raise Unfit(path, "missing")
        try:
            f = safepath.open_file(path, "rb", "keeps a file of its own")
        except OSError as exc:
            raise Unfit(path, f"unreadable ({exc.strerror or exc})") from None
        try:
            size = os.fstat(f.fileno()).st_size
            if size > cap:  # refused unread
                raise Unfit(path, f"{human(size)}: larger than uavsim writes for this unit (it reads at most "
                            f"{human(cap)}, twice the most it writes)")
            h, left = hashlib.sha256(), size
            while left > 0 and (block := f.read(min(1 << 20, left))):
                h.update(block)
                left -= len(block)
            if h.hexdigest() != sha256 or f.read(1):
                raise Unfit(path, "checksum differs from the manifest's (the file was changed)")
            f.seek(0)
            return f
        except BaseException:
            f.close()
            raise

    def _unit_content(self, entry: dict, spec: UnitSpec, values: int, files: dict, caps: dict):
        label, runs = entry["mode"], entry["runs"]
        path = self.folder / entry["file"]
        try:
            data = parse_json(read_bytes(files["file"], caps["file"]), UNIT_DEPTH)
        except (OSError, UntrustedFile) as exc:
            raise Unfit(path, f"not valid JSON ({_cut(exc)})") from None
        bad = spec.unit_json(data, label, runs)
        if bad is not None:
            raise Unfit(path, bad)
        path = self.folder / entry["columns"]
        try:
            f = files["columns"]
            bad = spec.rows_headers(npz_headers(f, caps["columns"]), runs, values)
            if bad is None:
                f.seek(0)
                packed = read_npz(f, spec.rows_shapes(runs, values), caps["columns"])
                bad = spec.rows_values(packed, runs)
            if bad is None:
                eb.unpack(packed)  # what add_unit does with them: cannot fail now, checked here all the same
        except (OSError, UntrustedFile, eb.PackError) as exc:
            bad = _cut(exc)
        if bad is not None:
            raise Unfit(path, f"not a uavsim file of rows by column ({bad})")
        timeline = []
        if "timeline" in entry:
            path = self.folder / entry["timeline"]
            try:
                f = files["timeline"]
                bad = spec.timeline_headers(npz_headers(f, caps["timeline"]), runs)
                if bad is None:
                    f.seek(0)
                    arrays = read_npz(f, [f"r{run}" for run in runs], caps["timeline"])
                    bad = spec.timeline_values(arrays)
            except (OSError, UntrustedFile) as exc:
                bad = _cut(exc)
            if bad is not None:
                raise Unfit(path, f"not a uavsim throughput timeline ({bad})")
            timeline = [(run, arrays[f"r{run}"]) for run in runs]
        return packed, data["allocations"], data["events"], timeline

    # -- saving ---------------------------------------------------------------
    def save(self, label: str, runs, payload) -> None:
        """Keep a finished unit, then record it (with its checksums) in the manifest."""
        self.lock.check()  # a lock removed since the last commit: nothing more is written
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
        self._done.setdefault(label, set()).update(runs)
        self.write_manifest(False)

    def write_manifest(self, complete: bool, extra: dict | None = None) -> None:
        self.lock.check()
        body = {**self.manifest, **(extra or {}), "identity": self.identity, "complete": complete}
        if not complete:
            body["checkpoint_format"] = CHECKPOINT_FORMAT
            body["finished"] = self.finished
        atomic_write_json(self.out / "manifest.json", body)

    def close(self, manifest: dict, checked=None) -> None:
        """Everything is written: the final manifest, with the SHA-256 of the outputs ``checked`` (default: all;
        see :func:`unfinished`), and no partial files."""
        names = manifest.get("outputs", []) if checked is None else checked
        self.write_manifest(True, {**manifest, "sha256": output_checksums(self.out, names)})
        if safepath.is_link(self.folder):  # planted during the command: the link goes, never what it points to
            os.unlink(self.folder)
        else:
            shutil.rmtree(self.folder, ignore_errors=True)
        release_pid(self.lock)


def release_pid(lock) -> None:
    """Remove the holder's name from the lock of a finished command (the lock itself is held until the process
    ends): it served only the message of a second writer, and a finished folder is the same bytes whoever
    wrote it."""
    if isinstance(lock, OutLock):
        lock.clear_holder()


def unit_stem(label: str, runs) -> str:
    """The file name (without suffix) of a unit: derived from its mode and runs, never taken from a file."""
    return f"mode-{label}-runs-{min(runs)}-{max(runs)}"


def _cut(exc, limit: int = 200) -> str:
    """An exception's message for a one-line warning: at most ``limit`` characters."""
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."
