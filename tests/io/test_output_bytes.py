"""What uavsim writes is the same bytes every time, and no CSV cell of it is a spreadsheet formula."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from conftest import run_cli

TINY = ["--runs", "2", "--episodes", "2", "--steps", "20", "--modes", "0,4", "--quiet"]


@pytest.mark.slow
def test_two_compare_runs_give_byte_identical_folders_pdfs_included(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        r = run_cli("compare", *TINY, "--out", out)
        assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert {"sum_throughput.pdf", "network_lifetime.pdf", "energy_consumption_rate.pdf"} <= set(names)
    for name in names:  # manifest.json included: it keeps no wall time
        if (a / name).is_dir():  # the lock folder, left empty: its holder file goes with the command
            assert [] == list((a / name).iterdir()) == list((b / name).iterdir()), name
            continue
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert b"/CreationDate" not in (a / "sum_throughput.pdf").read_bytes()
    # plot redraws them as the same bytes, SVG included
    for out in ("p", "q"):
        r = run_cli("plot", a, "--format", "pdf,svg,png", "--out", tmp_path / out)
        assert r.returncode == 0, r.stderr
    for f in sorted((tmp_path / "p").iterdir()):
        assert f.read_bytes() == (tmp_path / "q" / f.name).read_bytes(), f.name
        if f.suffix == ".pdf":
            assert f.read_bytes() == (a / f.name).read_bytes(), f.name


FORMULAS = {
    "=cmd|' /C calc'!A0": "'=cmd|' /C calc'!A0",
    "+1+1": "'+1+1",
    "-1+1": "'-1+1",
    "@SUM(A1)": "'@SUM(A1)",
    "\t=1": "'\t=1",
    "\r=1": "'\r=1",
    "'quoted": "''quoted",
    "-": "'-",
    "-1.5": "-1.5",  # a number stays a number
    "+2": "+2",
    "1e-3": "1e-3",
    "mode 0": "mode 0",
    "0+mobility=patrol": "0+mobility=patrol",
}


@pytest.mark.parametrize("text", list(FORMULAS))
def test_a_formula_is_escaped_and_reads_back_as_written(text):
    from uavsim.io.csvcells import safe_text, text_of

    assert safe_text(text) == FORMULAS[text]
    assert text_of(safe_text(text)) == text


def _cells(data: str) -> list[str]:
    return [c for row in csv.reader(io.StringIO(data)) for c in row]


def test_every_csv_writer_escapes_formulas(tmp_path):
    from uavsim.viz.figures import curve_table, write_table
    from uavsim.io.results import Results
    from uavsim.io.columns import COLUMNS

    bad = "=HYPERLINK(\"http://x\",\"y\")"
    # A figure's table (curves, the sweep's summary.csv and the paper's tables are written by write_table).
    header, rows = curve_table([(bad, np.array([[1.0, -2.0]]))])
    write_table(tmp_path, "fig", header, rows)
    cells = _cells((tmp_path / "fig.csv").read_text())
    assert "'" + bad in cells and bad not in cells and "-2.0" in cells
    # episodes.csv, allocations.csv, events.csv
    res = Results({}, labels=[bad])
    row = (bad, 0, 0, 0, "sensing", 0, 1.0, -1.0, 0, 0, 1.0, 1.0, 1.0, 0.5, 3)
    assert len(row) == len(COLUMNS)
    res.add_row(bad, row)
    res.add_event(bad, (5, 0, "@kind", "-x+1", 0.5, 1))
    res.add_allocation(bad, (0, 0, 0, "sensing", 0, 1.0, 2))
    texts = [res.csv_text()]
    for name in ("events", "allocations"):
        buf = io.StringIO()
        res.write_table(buf, name)
        texts.append(buf.getvalue())
    for text in texts:
        cells = _cells(text)
        assert "'" + bad in cells and bad not in cells
    assert {"'@kind", "'-x+1"} <= set(_cells(texts[1]))
    assert "-1.0" in _cells(texts[0])  # numbers are never escaped

