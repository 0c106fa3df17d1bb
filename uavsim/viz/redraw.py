"""``uavsim plot``: every figure of a ``run`` or ``compare`` folder, redrawn from its files.

Nothing is simulated. The curves over episodes come from ``episodes.csv`` (or ``episodes.parquet``)
(through the same :class:`Results` and the same functions ``compare`` uses, so
their CSVs are those ``compare`` wrote); the sum throughput over time comes
from ``throughput_over_time.csv`` with the re-allocation moments of
``allocations.csv``. Everything is read and checked before anything is written.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from uavsim.extras import require
from uavsim.viz import style
from uavsim.viz.figures import (COMPARE_FIGURES, TIMELINE, TIMELINE_HEADER, compare_figures, reallocation_moments,
                      timeline_plot, write_table)
from uavsim.plugin.modenames import names_of
from uavsim.io.columns import COLUMNS, CSV_METRICS
from uavsim.io.csvcells import text_of
from uavsim.io.outfolder import CMDLINE, check_out_folder, mode_labels, read_manifest
from uavsim.io.episode_blocks import ROLES, Block
from uavsim.io.results import ALLOCATION_COLUMNS, Results
from uavsim.plugin.params import available as choices
from uavsim.plugin.errors import ScenarioError, show
from uavsim.scenario.budget import PLOT_ROWS, check_plot_rows, default_limit, human
from uavsim.scenario.schema import Scenario, uav_columns

METRICS = (*COMPARE_FIGURES, "timeline")
_INTS = {"run", "episode", "uav", *(m.name for m in CSV_METRICS if m.kind == "int")}
# Numbers as uavsim writes them (ASCII digits: repr of a float, str of an int). Python's float() and int()
# also take "1_000", surrounding spaces and other scripts' digits ("٣"): no uavsim CSV holds those.
_FLOAT = re.compile(r"^(?:np\.float64\()?([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|nan))\)?$",
                    re.ASCII)  # early versions wrote numpy's repr, np.float64(...)
_INT = re.compile(r"^-?[0-9]+$", re.ASCII)


def add_arguments(p) -> None:
    p.add_argument("folder", metavar="OUT", help="output folder of `uavsim run` or `uavsim compare`")
    p.add_argument("--format", default="png,pdf", help="comma-separated: png, pdf, svg (default: png,pdf)")
    p.add_argument("--modes", help="comma-separated modes to draw (default: all in the folder)")
    p.add_argument("--metrics", help=f"comma-separated figures to draw: {', '.join(METRICS)} (default: all)")
    p.add_argument("--out", metavar="DIR", help="where the figures go (default: OUT itself)")
    p.add_argument("--max-rows", type=int, default=PLOT_ROWS, metavar="N",
                   help=f"refuse to read more than N rows of episodes.csv (default {PLOT_ROWS}: about 45 s of "
                   "reading and checking)")
    p.add_argument("--quiet", action="store_true", help="no summary line")


def _choice(text: str | None, key: str, available: list[str], what: str) -> list[str]:
    if text is None:
        return list(available)
    chosen = [x.strip() for x in text.split(",") if x.strip()]
    if not chosen:
        raise ScenarioError(CMDLINE, key, f"expected comma-separated {what}, got {text!r}")
    for x in chosen:
        if x not in available:
            raise ScenarioError(CMDLINE, key, f"unknown {what[:-1]} {x!r} {choices(available)}")
    return list(dict.fromkeys(chosen))


#: The largest magnitude of a number read back: no quantity uavsim computes comes near it, and sums, squares and
#: means of such numbers over any fleet and any number of runs stay finite.
MAX_VALUE = 1e100
#: The most bytes a row of a CSV uavsim wrote takes, per column (a float's repr is at most 24 characters).
ROW_BYTES_PER_COLUMN = 64
#: A mode label, a header: no cell uavsim writes is longer.
MAX_CELL = 4096


def _bounded_size(path: Path, rows: int, columns: int) -> None:
    """Refuse, unread, a file larger than ``rows`` rows of ``columns`` columns can be."""
    limit = (rows + 1) * (ROW_BYTES_PER_COLUMN * columns + MAX_CELL)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ScenarioError(str(path), "", f"unreadable ({exc.strerror or exc})") from None
    if size > limit:
        raise ScenarioError(str(path), "size", f"{human(size)} is more than the {rows} rows manifest.json "
                            f"announces can take ({human(limit)}): not the file uavsim wrote")


def _csv_rows(path: Path, header: tuple, rows: int, extra_columns: bool = False):
    """The header and then each row of ``path`` as ``(line, cells)``: at most ``rows`` rows, each as long as the
    header; the header starts with ``header`` (``extra_columns``: columns may follow it)."""
    _bounded_size(path, rows, len(header) + 64 * extra_columns)
    try:
        with open(path, encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            first = next(reader, None)
            if first is None or tuple(first[:len(header)]) != tuple(header) or \
                    (len(first) != len(header) and not extra_columns):
                raise ScenarioError(str(path), "header", f"expected the columns {','.join(header)}")
            yield 1, first
            for n, row in enumerate(reader, start=2):
                if n - 1 > rows:
                    raise ScenarioError(str(path), f"line {n}", f"more rows than the {rows} manifest.json announces")
                if len(row) != len(first):
                    raise ScenarioError(str(path), f"line {n}", f"{len(row)} cells where the header has {len(first)}")
                yield n, row
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioError(str(path), "", f"unreadable ({str(exc)[:200]})") from None


def _float(text: str) -> float:
    if len(text) > 40:
        raise ValueError(text)
    number = _FLOAT.fullmatch(text)
    if number is None:
        raise ValueError(text)
    x = float(number.group(1))
    if not abs(x) <= MAX_VALUE:  # NaN, infinity or absurdly large
        raise ValueError(text)
    return x


def _int(text: str) -> int:
    if len(text) > 20 or not _INT.fullmatch(text):
        raise ValueError(text)
    x = int(text)
    if abs(x) >= 2**53:
        raise ValueError(text)
    return x


def episode_file(folder: Path) -> str:
    """``episodes.csv``, or ``episodes.parquet`` for a folder written with ``--format parquet``."""
    return "episodes.parquet" if not (folder / "episodes.csv").is_file() and \
        (folder / "episodes.parquet").is_file() else "episodes.csv"


def _parquet_rows(path: Path, rows: int):
    """The core columns of ``episodes.parquet`` as rows of Python values; its size read from its footer first."""
    require(f"uavsim plot of {path.name}", ("pyarrow",))
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        size = path.stat().st_size
        if size > (rows + 1) * ROW_BYTES_PER_COLUMN * 128 + (64 << 20):
            raise ScenarioError(str(path), "size", f"{human(size)} is more than the {rows} rows manifest.json "
                                "announces can take: not the file uavsim wrote")
        pf = pq.ParquetFile(path)
        meta = pf.metadata
        if tuple(pf.schema_arrow.names[:len(COLUMNS)]) != COLUMNS:
            raise ScenarioError(str(path), "header", f"expected the columns {','.join(COLUMNS)}")
        if meta.num_rows != rows:
            raise ScenarioError(str(path), "rows", f"{meta.num_rows} rows, where manifest.json announces {rows} "
                                "(every mode x run x episode x UAV once)")
        inflated = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        if inflated > (rows + 1) * ROW_BYTES_PER_COLUMN * meta.num_columns:
            raise ScenarioError(str(path), "size", f"its row groups inflate to {human(inflated)}, more than "
                                f"{rows} rows can take: not the file uavsim wrote")
        tbl = pf.read(columns=list(COLUMNS))
    except ScenarioError:
        raise
    except (OSError, pa.ArrowException) as exc:
        raise ScenarioError(str(path), "", f"unreadable ({str(exc).splitlines()[0][:200]})") from None
    return enumerate(zip(*(tbl.column(c).to_pylist() for c in COLUMNS)), start=2)


def _wanted(column: str) -> str:
    return "text" if column in ("mode", "role") else "an integer of at most 2^53 in size" if column in _INTS else \
        "a finite number of at most 1e100 in size"


def _csv_values(row) -> tuple:
    # COLUMNS come first; columns added after them are not drawn.
    values = []
    for c, v in zip(COLUMNS, row[:len(COLUMNS)], strict=True):
        try:
            values.append(text_of(v) if c == "mode" else v if c == "role" else _int(v) if c in _INTS else _float(v))
        except (ValueError, AttributeError):
            raise ValueError(f"{c}: {show(v)} is not {_wanted(c)}") from None
    return tuple(values)


def _parquet_values(row) -> tuple:
    for c, v in zip(COLUMNS, row):
        kind = str if c in ("mode", "role") else int if c in _INTS else float
        if v is None or isinstance(v, bool) or not isinstance(v, kind) or \
                (kind is not str and not abs(v) <= (2**53 - 1 if kind is int else MAX_VALUE)):
            raise ValueError(f"{c}: {show(v)} is not {_wanted(c)}")
    return tuple(row)


def _problem(values: tuple, labels: dict, shape: tuple) -> str | None:
    """Why an episode row cannot be one uavsim wrote for the manifest, or None."""
    label, run, episode, uav, role = values[:5]
    if label not in labels:
        return f"mode {show(label)} is not in manifest.json"
    for what, v, n in (("run", run, shape[0]), ("episode", episode, shape[1]), ("UAV", uav, shape[2])):
        if not 0 <= v < n:
            return f"{what} {v} is outside 0..{n - 1}, the manifest's {what}s"
    if role not in ROLES:
        return f"role {show(role)} is none of {', '.join(ROLES)}"
    return None


def expected_rows(manifest: dict) -> tuple[int, int, int]:
    """``(runs, episodes, UAV columns)``: every mode of the manifest has one row for each."""
    s = manifest["scenario"]
    return s.runs, s.episodes, uav_columns(s)


def _memory_check(path: Path, rows: int) -> None:
    need = rows * ROW_MEMORY
    if need > default_limit():
        raise ScenarioError(str(path), "rows", f"manifest.json announces {rows} rows, which need about {human(need)} "
                            f"to draw, more than 75% of this machine's memory ({human(default_limit())})")


#: Bytes of memory a row of episodes.csv takes while it is read (the Python values of a Parquet file's
#: columns, read at once; kept, a row takes 82 B of numpy columns).
ROW_MEMORY = 600


def load_results(folder: Path, manifest: dict, max_rows: int = PLOT_ROWS) -> Results:
    """The rows of ``episodes.csv`` (or ``episodes.parquet``) as the :class:`Results` the command had.

    Every mode x run x episode x UAV of the manifest must have exactly one row; every number must be finite
    (and at most :data:`MAX_VALUE` in size), every index in range. More than ``max_rows`` rows are refused
    before the first is read (:func:`uavsim.scenario.budget.check_plot_rows`).
    """
    name = episode_file(folder)
    path = folder / name
    labels = mode_labels(manifest)
    shape = expected_rows(manifest)
    total = len(labels) * shape[0] * shape[1] * shape[2]
    check_plot_rows(str(path), total, max_rows, timeline=f"{TIMELINE}.csv" in manifest["outputs"])
    _memory_check(path, total)
    if name.endswith(".parquet"):
        rows, parse = _parquet_rows(path, total), _parquet_values
    else:
        rows, parse = _csv_rows(path, COLUMNS, total, extra_columns=True), _csv_values
        next(rows)  # the header
    at = {label: i for i, label in enumerate(labels)}
    role_code = {role: i for i, role in enumerate(ROLES)}
    res = Results(manifest["scenario"], labels=labels)
    res.names = legend_names(manifest)
    # Every row has its place in arrays (mode, run, episode, UAV), filled as the rows are read.
    grid = (len(labels), *shape)
    seen = np.zeros(grid, dtype=bool)
    role = np.zeros(grid, dtype=np.int8)
    metrics = [np.zeros(grid, dtype=np.float64 if m.kind == "float" else np.int64) for m in CSV_METRICS]
    count = 0
    for n, row in rows:
        try:
            values = parse(row)
        except ValueError as exc:
            raise ScenarioError(str(path), f"line {n}", str(exc)) from None
        reason = _problem(values, at, shape)
        if reason:
            raise ScenarioError(str(path), f"line {n}", reason)
        key = (at[values[0]], *values[1:4])
        if seen[key]:
            raise ScenarioError(str(path), f"line {n}", f"a second row for mode {values[0]}, run {values[1]}, "
                                f"episode {values[2]}, UAV {values[3]}")
        seen[key] = True
        count += 1
        role[key] = role_code[values[4]]
        for column, v in zip(metrics, values[5:]):
            column[key] = v
    if count != total:
        missing = tuple(int(i) for i in np.argwhere(~seen)[0])
        raise ScenarioError(str(path), "rows", f"no row for mode {labels[missing[0]]}, run {missing[1]}, episode "
                            f"{missing[2]}, UAV {missing[3]}: {count} of the {total} rows manifest.json "
                            "announces (every mode x run x episode x UAV once)")
    runs = np.arange(shape[0], dtype=np.int64)
    for li in range(len(labels)):
        for e in range(shape[1]):
            res.add_block(li, Block(e, runs, None, role[li, :, e], tuple(m[li, :, e] for m in metrics)))
    return res


def timeline_windows(s: Scenario) -> tuple[int, int]:
    """``(width, count)`` of the windows of ``throughput_over_time.csv`` (as :func:`uavsim.viz.figures.timeline_table`)."""
    total = s.episodes * s.steps
    width = max(1, total // 400)
    return width, total // width


def load_timeline(folder: Path, manifest: dict) -> tuple[list[list], dict]:
    """The rows of ``throughput_over_time.csv`` (every mode's every window once, finite) and the re-allocation
    moments of ``allocations.csv``."""
    s = manifest["scenario"]
    labels = mode_labels(manifest)
    width, count = timeline_windows(s)
    path = folder / f"{TIMELINE}.csv"
    rows, seen = [], set()
    lines = _csv_rows(path, tuple(TIMELINE_HEADER), len(labels) * count)
    next(lines)
    for n, r in lines:
        try:
            label, lo, hi, mean, band, moved = text_of(r[0]), _int(r[1]), _int(r[2]), _float(r[3]), _float(r[4]), \
                _int(r[5])
        except (ValueError, IndexError, AttributeError):
            raise ScenarioError(str(path), f"line {n}", f"not a row of {TIMELINE}.csv") from None
        i = lo // width
        reason = f"mode {show(label)} is not in manifest.json" if label not in labels else \
            f"slots {lo}..{hi} are not a window of {width} slots of the mission" \
            if lo % width or hi != lo + width or not 0 <= i < count else \
            f"a second row for mode {label}, slots {lo}..{hi}" if (label, i) in seen else \
            f"band_95 {band!r} is negative" if band < 0 else \
            f"runs_reallocated {moved} is outside 0..{s.runs * width}" if not 0 <= moved <= s.runs * width \
            else None
        if reason:
            raise ScenarioError(str(path), f"line {n}", reason)
        seen.add((label, i))
        rows.append([label, lo, hi, repr(mean), repr(band), moved])
    drawn = {label for label, _ in seen}
    for label in drawn:
        gap = next((i for i in range(count) if (label, i) not in seen), None)
        if gap is not None:
            raise ScenarioError(str(path), "rows", f"no row for mode {label}, slots {gap * width}..{(gap + 1) * width}"
                                f" (every mode's {count} windows once)")
    if not rows:
        raise ScenarioError(str(path), "rows", "no rows")
    return rows, _moments(folder, s, labels)


def _moments(folder: Path, s: Scenario, labels: list[str]) -> dict:
    """The re-allocation moments of ``allocations.csv``: every row's mode, time and run checked."""
    path = folder / "allocations.csv"
    mission = s.episodes * s.steps
    # At most one allocation per UAV per slot and run (and the first, at time 0).
    bound = len(labels) * s.runs * uav_columns(s) * (mission + 1)
    lines = _csv_rows(path, ALLOCATION_COLUMNS, bound)
    next(lines)
    checked = []
    for n, row in lines:
        try:
            label, time, run = text_of(row[0]), _int(row[1]), _int(row[2])
        except (ValueError, IndexError):
            raise ScenarioError(str(path), f"line {n}", "not a row of allocations.csv") from None
        reason = f"mode {show(label)} is not in manifest.json" if label not in labels else \
            f"time {time} is outside the mission 0..{mission}" if not 0 <= time <= mission else \
            f"run {run} is outside 0..{s.runs - 1}" if not 0 <= run < s.runs else None
        if reason:
            raise ScenarioError(str(path), f"line {n}", reason)
        checked.append((label, time, run))
    return reallocation_moments(checked)


def legend_names(manifest: dict) -> dict[str, str]:
    """Each mode's legend name: as ``manifest.json`` records it, or (a folder written before the names were
    recorded) derived from its strategies against the proposed mode of the installed plugins."""
    modes = manifest.get("modes", [])
    reference = None
    if any("name" not in m for m in modes):
        from uavsim.plugin.manager import default_registry

        reference = default_registry().modes.get(0)
    return names_of(modes, reference)


def needs(metric: str, folder: Path) -> list[str]:
    return [episode_file(folder)] if metric in COMPARE_FIGURES else [f"{TIMELINE}.csv", "allocations.csv"]


def plot(folder, formats: str | None = "png,pdf", modes: str | None = None, metrics: str | None = None,
         out=None, max_rows: int = PLOT_ROWS) -> list[str]:
    """Redraw the figures of ``folder`` (into ``out``, default the folder); return the files written.

    ``episodes.csv`` of more than ``max_rows`` rows is refused before it is read."""
    folder = Path(folder)
    if max_rows < 1:
        raise ScenarioError(CMDLINE, "--max-rows", f"must be >= 1, got {max_rows}")
    manifest = read_manifest(folder)
    fmts = _choice(formats, "--format", list(style.FORMATS), "formats")
    labels = _choice(modes, "--modes", mode_labels(manifest), "modes")
    dynamic = f"{TIMELINE}.csv" in manifest["outputs"]
    available = [m for m in METRICS if m != "timeline" or dynamic]
    if metrics is not None and "timeline" in metrics.split(",") and not dynamic:
        raise ScenarioError(CMDLINE, "--metrics", "timeline: the scenario is not dynamic, so there is no "
                            "throughput over time to draw")
    chosen = _choice(metrics, "--metrics", available, "metrics")
    missing = {m: [f for f in needs(m, folder) if not (folder / f).is_file()] for m in chosen}
    if any(missing.values()):
        metric = next(m for m in chosen if missing[m])
        drawable = [m for m in chosen if not missing[m]]
        hint = f"draw the rest with --metrics {','.join(drawable)}" if drawable else "nothing else can be drawn"
        raise ScenarioError(str(folder / missing[metric][0]), "missing",
                            f"needed for the {metric} figure; {hint}")
    target = Path(out) if out is not None else folder
    check_out_folder(target)
    # Everything is read and checked before the first file is written.
    res = load_results(folder, manifest, max_rows) if any(m in COMPARE_FIGURES for m in chosen) else None
    timeline = load_timeline(folder, manifest) if "timeline" in chosen else None
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # checked above; what changed since is said as the check says it
        raise ScenarioError(CMDLINE, "--out", f"cannot create {show(str(target), 200)} ({exc.strerror or exc})") \
            from None
    written = []
    if res is not None:
        written += compare_figures(res, target, fmts, metrics=chosen, labels=labels)
    if timeline is not None:
        rows = [r for r in timeline[0] if r[0] in labels]
        names = res.names if res is not None else legend_names(manifest)
        written += timeline_plot(target, rows, timeline[1], manifest["scenario"], fmts, names)
        written.append(write_table(target, TIMELINE, TIMELINE_HEADER, rows))
    return written


def main(args) -> int:
    files = plot(args.folder, args.format, args.modes, args.metrics, args.out, getattr(args, "max_rows", PLOT_ROWS))
    if not args.quiet:
        print(f"wrote {', '.join(files)} to {args.out or args.folder}")
    return 0
