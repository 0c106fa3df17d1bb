"""Output files, always written atomically (temporary file in the same folder, then rename).

A crash or Ctrl-C therefore never leaves a half-written file behind: either
the old file (or none) or the complete new one. The files get the mode the
umask gives a new file (``0666 & ~umask``), as any other tool writes them,
not ``mkstemp``'s private 0600. A write that fails (full disk, read-only
file system, no permission) raises :class:`OutputError`, with the file and
the reason, after removing its temporary file. No write follows a symbolic
link: the temporary file is new (``O_EXCL``) and a link at the file's name is
refused (see :mod:`uavsim.io.safepath`).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
import threading
from pathlib import Path

from uavsim.io import safepath

_STOPS = {signal.SIGINT, signal.SIGTERM}


class OutputError(OSError):
    """An output file could not be written: ``path`` and the system's reason."""

    def __init__(self, path, exc: OSError) -> None:
        super().__init__(exc.errno, exc.strerror or str(exc))
        self.path = str(path)


def file_mode() -> int:
    """The mode a new file gets under the current umask (read without changing it for long)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


#: Set while a file is being written and renamed: a forced exit waits for it (see uavsim.engine.interrupt).
WRITING = threading.Event()


@contextlib.contextmanager
def signals_held():
    """Hold Ctrl-C and SIGTERM while a file is written and renamed; they arrive right after.

    Without this a signal landing between creating the temporary file and the
    ``try`` that removes it could leave the temporary file behind.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def _replacing(path: str | Path, suffix: str):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success, remove it on failure."""
    path = Path(path)
    safepath.no_link(path, "writes an output")  # a rename would replace the link; refused, so that it is noticed
    with signals_held():
        WRITING.set()
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
            try:
                os.fchmod(fd, file_mode())
            finally:
                os.close(fd)
            yield tmp
            os.replace(tmp, path)
        except BaseException as exc:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
            if isinstance(exc, OSError) and not isinstance(exc, OutputError):
                raise OutputError(path, exc) from None
            raise
        finally:
            WRITING.clear()


def replacing(path: str | Path, suffix: str):
    """``with replacing(path, ".png") as tmp:`` write ``tmp``; it becomes ``path`` only if the block succeeds."""
    return _replacing(path, suffix)


def atomic_write(path: str | Path, write) -> None:
    """Create ``path`` by calling ``write(file)`` on a temporary file, then renaming it."""
    with _replacing(path, ".tmp") as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text))


def atomic_write_json(path: str | Path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def atomic_savefig(fig, path: str | Path, **kwargs) -> None:
    """Save a matplotlib figure atomically (the format follows ``path``'s suffix)."""
    path = Path(path)
    with _replacing(path, path.suffix) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip("."), **kwargs)


def atomic_savez(path: str | Path, arrays: dict) -> None:
    """Save numpy arrays as a compressed ``.npz`` atomically (no pickled objects)."""
    import numpy as np

    with _replacing(path, ".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
