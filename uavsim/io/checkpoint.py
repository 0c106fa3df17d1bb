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
with a one-line warning and its runs are simulated again. The final manifest
records each output's SHA-256 too: ``--resume`` takes a folder as finished only
if it still holds them (:func:`unfinished` says what that does and does not
protect).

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
import zipfile
from pathlib import Path

import numpy as np

from uavsim.io import allocation_blocks as ab
from uavsim.io import episode_blocks as eb
from uavsim.io import safepath
from uavsim.io.atomic import atomic_write_json, atomic_write_text, replacing
from uavsim.plugin.params import ScenarioError, show
from uavsim.io.provenance import differences, provenance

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
                         units: str | None = None) -> dict | None:
    """The manifest of an interrupted command in ``out``, checked for ``--resume`` against ``identity``.

    ``--resume`` is idempotent: None when there is no manifest (nothing ran, or it stopped before it
    wrote one: the command starts from the beginning), and :class:`AlreadyComplete` when the command
    finished with this identity and the folder still holds what it wrote (:func:`unfinished`; ``units``
    is passed on to it). A manifest that says complete over a folder that is not is refused, as is
    another identity. ``warn``: one warning line when the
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

    def __init__(self, out: Path, identity: dict, manifest: dict, resume: bool, outputs=()) -> None:
        self.out = Path(out)
        self.folder = self.out / ".partial"
        self.identity = json.loads(json.dumps(identity))  # as it will read back from JSON
        self.manifest = manifest
        self.finished: list[dict] = []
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
    """Remove the holder's name from the lock of a finished command (the lock itself is held until the process
    ends): it served only the message of a second writer, and a finished folder is the same bytes whoever
    wrote it."""
    if isinstance(lock, OutLock):
        lock.clear_holder()


def unit_stem(label: str, runs) -> str:
    """The file name (without suffix) of a unit: derived from its mode and runs, never taken from a file."""
    return f"mode-{label}-runs-{min(runs)}-{max(runs)}"
