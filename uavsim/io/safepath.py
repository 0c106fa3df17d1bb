"""Nothing outside an output folder is read, written or removed through a symbolic link.

The folder the user names (``--out``, the folder ``plot`` reads) is taken as
given, a link included: the user chose it. Every name uavsim makes inside it
is not: a link planted there (``OUT/.uavsim.lock`` pointing at a user's file,
``OUT/episodes.parquet`` at a user's folder) would make uavsim truncate, fill
or empty what it points to. So every command (``run``, ``compare``,
``sweep``, ``plot``, ``animate``, and every output written through
:mod:`uavsim.io.atomic`) goes through this module:

* files are opened with ``O_NOFOLLOW`` (the lock, the journal, the unit
  files and manifests read on ``--resume``);
* folders uavsim keeps inside ``--out`` (``.partial``, the dataset) are
  checked with ``lstat`` before they are made, emptied or removed, and
  removed with :func:`shutil.rmtree`, which never follows a link inside;
* a new output is a fresh temporary file (``O_EXCL``) renamed over its name,
  and a link at that name is refused.

A planted link is refused with one line (``uavsim: error: FILE: symlink: ...``,
exit 2) and nothing is done through it.
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from uavsim.plugin.errors import ScenarioError

KEY = "symlink"


def refused(path, what: str) -> ScenarioError:
    """The one line for a link planted where uavsim ``what`` (e.g. "keeps its lock")."""
    return ScenarioError(str(path), KEY, f"a symbolic link, where uavsim {what}; uavsim never follows a link inside "
                         "an output folder: remove it")


def is_link(path) -> bool:
    return os.path.islink(path)


def no_link(path, what: str) -> None:
    """Refuse ``path`` if it is a symbolic link (dangling or not)."""
    if os.path.islink(path):
        raise refused(path, what)


def open_fd(path, flags: int, what: str, mode: int = 0o666) -> int:
    """``os.open`` that never follows a link at ``path`` (refused with one line instead)."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, mode)
    except OSError as exc:
        if exc.errno == errno.ELOOP or (exc.errno in (errno.EEXIST, errno.ENOTDIR) and os.path.islink(path)):
            raise refused(path, what) from None
        raise


def open_file(path, mode: str = "rb", what: str = "reads a file of its own", encoding: str | None = None):
    """A file object for ``path`` opened without following a link: ``"rb"``, ``"r"``, ``"a"`` or ``"r+"``."""
    flags = {"rb": os.O_RDONLY, "r": os.O_RDONLY, "a": os.O_WRONLY | os.O_APPEND | os.O_CREAT,
             "r+": os.O_RDWR | os.O_CREAT}[mode]
    fd = open_fd(path, flags, what)
    try:
        if mode == "rb":
            return os.fdopen(fd, "rb")
        return os.fdopen(fd, mode, encoding=encoding or "utf-8", newline="" if mode == "a" else None)
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path, what: str = "reads a file of its own") -> bytes:
    with open_file(path, "rb", what) as f:
        return f.read()


def read_text(path, what: str = "reads a file of its own") -> str:
    return read_bytes(path, what).decode("utf-8")


def is_file(path) -> bool:
    """A regular file, not a link to one."""
    try:
        import stat

        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def make_folder(path, what: str) -> Path:
    """Make the folder ``path`` (its parent exists); refuse a link there, before and after."""
    path = Path(path)
    no_link(path, what)
    try:
        path.mkdir(exist_ok=True)
    except FileExistsError:
        pass  # a file: the caller's own check says so
    no_link(path, what)
    return path


def remove_folder(path, what: str) -> None:
    """Remove the folder ``path`` and what it holds; a link at ``path`` is refused, links inside are removed, not
    followed (:func:`shutil.rmtree` works on file descriptors)."""
    no_link(path, what)
    if os.path.isdir(path):
        shutil.rmtree(path)


def clear_folder(path, keep: set[str]) -> None:
    """Remove every entry of the folder ``path`` whose name is not in ``keep``; a link is removed, not followed."""
    with os.scandir(path) as entries:
        for entry in list(entries):
            if entry.name in keep:
                continue
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
