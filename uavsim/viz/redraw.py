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

from uavsim.viz import style
from uavsim.viz.figures import (COMPARE_FIGURES, TIMELINE, TIMELINE_HEADER, compare_figures, reallocation_moments,
                      timeline_plot, write_table)
from uavsim.io.outfolder import CMDLINE, read_manifest
from uavsim.io.columns import COLUMNS, CSV_METRICS
from uavsim.io.results import ALLOCATION_COLUMNS, Results
from uavsim.plugin.params import available as choices
from uavsim.plugin.params import ScenarioError

METRICS = (*COMPARE_FIGURES, "timeline")
_INTS = {"run", "episode", "uav", *(m.name for m in CSV_METRICS if m.kind == "int")}
_FLOAT = re.compile(r"^(?:np\.float64\()?([^()]*)\)?$")  # early versions wrote numpy's repr


def add_arguments(p) -> None:
    p.add_argument("folder", metavar="OUT", help="output folder of `uavsim run` or `uavsim compare`")
    p.add_argument("--format", default="png,pdf", help="comma-separated: png, pdf, svg (default: png,pdf)")
    p.add_argument("--modes", help="comma-separated modes to draw (default: all in the folder)")
    p.add_argument("--metrics", help=f"comma-separated figures to draw: {', '.join(METRICS)} (default: all)")
    p.add_argument("--out", metavar="DIR", help="where the figures go (default: OUT itself)")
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


def _rows(path: Path, header: tuple) -> list[list[str]]:
    try:
        with open(path, encoding="utf-8", newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioError(str(path), "", f"unreadable ({exc})") from None
    if not rows or tuple(rows[0][:len(header)]) != tuple(header):
        raise ScenarioError(str(path), "header", f"expected the columns {','.join(header)}")
    return rows[1:]


def _float(text: str) -> float:
    return float(_FLOAT.match(text).group(1))


def episode_file(folder: Path) -> str:
    """``episodes.csv``, or ``episodes.parquet`` for a folder written with ``--format parquet``."""
    return "episodes.parquet" if not (folder / "episodes.csv").is_file() and \
        (folder / "episodes.parquet").is_file() else "episodes.csv"


def _parquet_rows(path: Path):
    """The core columns of ``episodes.parquet`` as rows of Python values (row 2 is the first, as in the CSV)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        tbl = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise ScenarioError(str(path), "", f"unreadable ({str(exc).splitlines()[0][:200]})") from None
    if tuple(tbl.column_names[:len(COLUMNS)]) != COLUMNS:
        raise ScenarioError(str(path), "header", f"expected the columns {','.join(COLUMNS)}")
    return zip(*(tbl.column(c).to_pylist() for c in COLUMNS))


def _csv_values(row) -> tuple:
    # COLUMNS come first; columns added after them are not drawn.
    return tuple(v if c in ("mode", "role") else int(v) if c in _INTS else _float(v)
                 for c, v in zip(COLUMNS, row[:len(COLUMNS)], strict=True))


def _parquet_values(row) -> tuple:
    if any(v is None or not isinstance(v, str if c in ("mode", "role") else int if c in _INTS else float)
           for c, v in zip(COLUMNS, row)):
        raise ValueError("a value of the wrong type")
    return tuple(row)


def load_results(folder: Path, manifest: dict) -> Results:
    """The rows of ``episodes.csv`` (or ``episodes.parquet``) as the :class:`Results` the command had."""
    name = episode_file(folder)
    path = folder / name
    rows, parse = (_parquet_rows(path), _parquet_values) if name.endswith(".parquet") else \
        (_rows(path, COLUMNS), _csv_values)
    res = Results(manifest["scenario"], labels=[str(m["mode"]) for m in manifest.get("modes", [])])
    for n, row in enumerate(rows, start=2):
        try:
            values = parse(row)
        except (ValueError, AttributeError):
            raise ScenarioError(str(path), f"line {n}", f"not a row of uavsim's {name}") from None
        if values[0] not in res.labels:
            raise ScenarioError(str(path), f"line {n}", f"mode {values[0]!r} is not in manifest.json")
        res.rows[(res.labels.index(values[0]), *values[1:4])] = values
    for label in res.labels:
        if not any(k[0] == res.labels.index(label) for k in res.rows):
            raise ScenarioError(str(path), "mode", f"no rows for mode {label}, which manifest.json lists")
    return res


def load_timeline(folder: Path) -> tuple[list[list], dict]:
    """The rows of ``throughput_over_time.csv`` and the re-allocation moments of ``allocations.csv``."""
    path = folder / f"{TIMELINE}.csv"
    rows = []
    for n, r in enumerate(_rows(path, TIMELINE_HEADER), start=2):
        try:
            rows.append([r[0], int(r[1]), int(r[2]), repr(_float(r[3])), repr(_float(r[4])), int(r[5])])
        except (ValueError, IndexError, AttributeError):
            raise ScenarioError(str(path), f"line {n}", f"not a row of {TIMELINE}.csv") from None
    alloc = folder / "allocations.csv"
    try:
        moments = reallocation_moments(_rows(alloc, ALLOCATION_COLUMNS))
    except (ValueError, IndexError):
        raise ScenarioError(str(alloc), "time", "not a row of allocations.csv") from None
    return rows, moments


def needs(metric: str, folder: Path) -> list[str]:
    return [episode_file(folder)] if metric in COMPARE_FIGURES else [f"{TIMELINE}.csv", "allocations.csv"]


def plot(folder, formats: str | None = "png,pdf", modes: str | None = None, metrics: str | None = None,
         out=None) -> list[str]:
    """Redraw the figures of ``folder`` (into ``out``, default the folder); return the files written."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    fmts = _choice(formats, "--format", list(style.FORMATS), "formats")
    labels = _choice(modes, "--modes", [str(m["mode"]) for m in manifest.get("modes", [])], "modes")
    dynamic = f"{TIMELINE}.csv" in manifest.get("outputs", [])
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
    res = load_results(folder, manifest) if any(m in COMPARE_FIGURES for m in chosen) else None
    timeline = load_timeline(folder) if "timeline" in chosen else None
    target = Path(out) if out is not None else folder
    target.mkdir(parents=True, exist_ok=True)
    written = []
    if res is not None:
        written += compare_figures(res, target, fmts, metrics=chosen, labels=labels)
    if timeline is not None:
        rows = [r for r in timeline[0] if r[0] in labels]
        written += timeline_plot(target, rows, timeline[1], manifest["scenario"], fmts)
        written.append(write_table(target, TIMELINE, TIMELINE_HEADER, rows))
    return written


def main(args) -> int:
    files = plot(args.folder, args.format, args.modes, args.metrics, args.out)
    if not args.quiet:
        print(f"wrote {', '.join(files)} to {args.out or args.folder}")
    return 0
