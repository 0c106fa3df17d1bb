"""Reading files uavsim did not necessarily write: JSON and ``.npz`` with every size checked before it is read.

An output folder or a policy file may have been edited, cut short or forged.
These readers never let such a file decide how much memory is used or how
deep the parser recurses:

- :func:`read_json` refuses a file larger than its limit before reading it
  (:func:`read_bytes`), and a text nested deeper than its limit before
  ``json.loads`` sees it (so no ``RecursionError``);
- :func:`npz_headers` reads the sizes of a ``.npz`` archive's members from the
  zip's central directory (``ZipInfo.file_size``) and each member's ``.npy``
  header (shape and dtype), without inflating any data; :func:`read_npz` then
  reads only the members asked for, each into a buffer of exactly the size its
  header declares, and only when the declared size is what the member holds.

Every refusal is an :class:`UntrustedFile` (a ``ValueError``) whose message
says what is wrong, without the path: the caller names the file and the key.
"""

from __future__ import annotations

import json
import math
import os
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

#: A .npy header is a few hundred bytes; numpy's own limit for untrusted input is 10,000.
MAX_NPY_HEADER = 10_000
#: Members of a .npz a reader looks at; more is no archive uavsim wrote.
MAX_MEMBERS = 100_000
#: How reading a zip that uavsim did not write can fail: a broken archive or deflate stream, a member cut
#: short, a compression method zipfile does not implement (it raises ``NotImplementedError``), an
#: encrypted member (``RuntimeError``: it needs a password).
ZIP_FAULTS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError)

_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"')


class UntrustedFile(ValueError):
    """A file that cannot be used: the message says why, on one line (without the file's name)."""


def human(n: int) -> str:
    """``n`` bytes, for a message: 1.5 KiB, 40.0 TiB."""
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n} bytes" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError


def json_depth(data: bytes) -> int:
    """How deeply ``[`` and ``{`` nest in the JSON text ``data`` (brackets inside strings do not count)."""
    bare = _STRINGS.sub(b'""', data)
    codes = np.frombuffer(bare, dtype=np.uint8)
    step = (codes == ord("[")).astype(np.int64) + (codes == ord("{")) - (codes == ord("]")) - (codes == ord("}"))
    return int(np.cumsum(step).max(initial=0))


def read_bytes(source, max_bytes: int) -> bytes:
    """The bytes of ``source`` (a path, or a binary file open at its start), refused unread when larger than
    ``max_bytes`` (its size is taken from ``stat`` first; a file that grows while being read is refused too).
    Raises :class:`UntrustedFile` (and ``OSError`` when unreadable)."""
    if isinstance(source, (str, Path)):
        with open(source, "rb") as f:
            return read_bytes(f, max_bytes)
    size = os.fstat(source.fileno()).st_size
    if size > max_bytes:
        raise UntrustedFile(f"{human(size)}, more than the {human(max_bytes)} such a file can have")
    data = source.read(max_bytes + 1)
    if len(data) > max_bytes:  # it grew while being read
        raise UntrustedFile(f"more than the {human(max_bytes)} such a file can have")
    return data


def read_json(path, max_bytes: int, max_depth: int):
    """The JSON value of the file ``path`` (or a binary file open at its start), refused unread when larger than
    ``max_bytes``, and refused unparsed when nested deeper than ``max_depth``. Raises :class:`UntrustedFile` (and
    ``OSError`` when unreadable)."""
    return parse_json(read_bytes(path, max_bytes), max_depth)


def parse_json(data: bytes, max_depth: int):
    """``json.loads`` of ``data`` once its nesting is known to be at most ``max_depth``."""
    depth = json_depth(data)
    if depth > max_depth:
        raise UntrustedFile(f"nested {depth} deep, more than the {max_depth} such a file can have")
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError:
        raise UntrustedFile("not UTF-8 text") from None
    except RecursionError:  # cannot happen below max_depth; kept so that none ever escapes
        raise UntrustedFile("nested too deep") from None
    except ValueError as exc:
        raise UntrustedFile(f"not JSON ({str(exc)[:120]})") from None


def _no_constant(name: str):
    # Python's json reads NaN and Infinity, which no JSON uavsim writes holds.
    raise ValueError(f"{name} is not a JSON number")


def _member(name: str) -> str:
    return name[:-4] if name.endswith(".npy") else name


def _header(f, name: str) -> tuple[tuple, np.dtype, bool]:
    fmt = np.lib.format
    try:
        version = fmt.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(f, max_header_size=MAX_NPY_HEADER)
        elif version == (2, 0):
            shape, fortran, dtype = fmt.read_array_header_2_0(f, max_header_size=MAX_NPY_HEADER)
        else:
            raise ValueError(f"unknown .npy version {version}")
    except (ValueError, EOFError, SyntaxError, TypeError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise UntrustedFile(f"array {name!r}: not a .npy array ({first[:100]})") from None
    if dtype.hasobject:
        raise UntrustedFile(f"array {name!r} holds Python objects, which are never read (no pickles)")
    return shape, dtype, fortran


def _open_zip(source) -> zipfile.ZipFile:
    """The zip at ``source``: a path, or a binary file (left open: its owner closes it)."""
    try:
        return zipfile.ZipFile(Path(source) if isinstance(source, str) else source)
    except (zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise UntrustedFile(f"not a .npz archive ({str(exc)[:100]})") from None


def _infos(zf: zipfile.ZipFile, max_bytes: int, wanted=None) -> dict[str, zipfile.ZipInfo]:
    """The members by array name; those in ``wanted`` (default: all) may hold at most ``max_bytes`` together."""
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise UntrustedFile(f"{len(infos)} members, more than {MAX_MEMBERS}")
    out: dict[str, zipfile.ZipInfo] = {}
    total = 0
    for info in infos:
        name = _member(info.filename)
        if not info.filename.endswith(".npy") or name in out:
            raise UntrustedFile(f"member {info.filename[:60]!r} is not one array of a numpy.savez archive")
        if wanted is not None and name not in wanted:
            out[name] = info
            continue
        total += info.file_size
        if info.file_size > max_bytes or total > max_bytes:
            raise UntrustedFile(f"its arrays hold {human(max(info.file_size, total))} once inflated, more than the "
                                f"{human(max_bytes)} such a file can have (sizes read from the zip's directory)")
        out[name] = info
    return out


def npz_headers(path, max_bytes: int) -> dict[str, tuple[tuple, np.dtype]]:
    """``{array: (shape, dtype)}`` of every member of the ``.npz`` at ``path`` (or in a binary file), read from the
    zip's directory and the members' ``.npy`` headers only; refused when the arrays together would hold more than
    ``max_bytes``, or when a header declares other than what its member holds."""
    try:
        with _open_zip(path) as zf:
            out = {}
            for name, info in _infos(zf, max_bytes).items():
                with zf.open(info) as f:
                    shape, dtype, _ = _header(f, name)
                    _declared(name, shape, dtype, info.file_size - f.tell())
                out[name] = (shape, dtype)
            return out
    except UntrustedFile:
        raise
    except (*ZIP_FAULTS, ValueError) as exc:  # ValueError: zipfile seeking to an offset a forged directory gives
        raise UntrustedFile(f"not a .npz archive ({str(exc)[:100] or type(exc).__name__})") from None


def _declared(name: str, shape: tuple, dtype: np.dtype, holds: int) -> int:
    count = math.prod(shape)
    declared = count * dtype.itemsize
    if declared != holds:
        raise UntrustedFile(f"array {name!r} declares shape {shape[:6]} of {dtype} ({human(declared)}) but holds "
                            f"{human(max(holds, 0))}")
    return declared


def read_npz(path, names, max_bytes: int) -> dict[str, np.ndarray]:
    """The arrays ``names`` of the ``.npz`` at ``path`` or in a binary file (those it has), each read into a buffer
    of the size its header declares, after every check of :func:`npz_headers`."""
    wanted = set(names)
    try:
        with _open_zip(path) as zf:
            out = {}
            for name, info in _infos(zf, max_bytes, wanted).items():
                if name not in wanted:
                    continue
                with zf.open(info) as f:
                    shape, dtype, fortran = _header(f, name)
                    size = _declared(name, shape, dtype, info.file_size - f.tell())
                    buf = bytearray(size)
                    if f.readinto(memoryview(buf)) != size:
                        raise UntrustedFile(f"array {name!r} is cut short")
                out[name] = np.frombuffer(buf, dtype=dtype).reshape(shape, order="F" if fortran else "C")
            return out
    except UntrustedFile:
        raise
    except (*ZIP_FAULTS, ValueError) as exc:  # ValueError: zipfile seeking to an offset a forged directory gives
        raise UntrustedFile(f"not a .npz archive ({str(exc)[:100] or type(exc).__name__})") from None
