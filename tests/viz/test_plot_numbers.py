"""``uavsim plot`` reads numbers from a run's CSVs only as uavsim writes them: ASCII digits.

Python's ``float()`` and ``int()`` also take ``1_000``, spaces around the digits and the digits of other
scripts (Arabic-Indic ``٣``, full-width ``３``); a cell spelt so is refused as any other bad cell is.
"""

from __future__ import annotations

import csv
import math
import shutil

import pytest
from hypothesis import given, settings, strategies as st

from conftest import examples, run_cli, run_main
from uavsim.viz.redraw import MAX_VALUE, _float, _int

SPELLINGS = ["1_000", "\u0663", "\u06f3", "\uff13", "1\u0660", " 3", "3 ", "1e1_0", "\u0663.5", "0x10"]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("plotnumbers") / "run"
    r = run_cli("run", "--runs", "1", "--episodes", "2", "--steps", "5", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    return out


def with_cell(run_folder, tmp_path, column: str, text: str):
    out = tmp_path / "run"
    shutil.copytree(run_folder, out)
    path = out / "episodes.csv"
    rows = list(csv.reader(path.open(encoding="utf-8", newline="")))
    rows[1][rows[0].index(column)] = text
    with path.open("w", encoding="utf-8", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    return out, path


def test_the_folder_as_written_plots(run_folder, tmp_path):
    out, _ = with_cell(run_folder, tmp_path, "throughput", "9.25")
    r = run_main("plot", out, "--quiet", "--format", "png")
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("column, wanted", [("throughput", "a finite number of at most 1e100 in size"),
                                            ("moves", "an integer of at most 2^53 in size")])
@pytest.mark.parametrize("text", SPELLINGS, ids=[ascii(s) for s in SPELLINGS])
def test_other_spellings_of_a_number_are_refused(run_folder, tmp_path, column, wanted, text):
    out, path = with_cell(run_folder, tmp_path, column, text)
    r = run_main("plot", out, "--quiet", "--format", "png")
    assert (r.returncode, r.stdout, r.stderr) == (2, "", f"uavsim: error: {path}: line 2: {column}: {text!r} is not "
                                                         f"{wanted}\n")
    assert not list(out.glob("*.png"))


@settings(max_examples=examples(300))
@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-MAX_VALUE, max_value=MAX_VALUE))
def test_every_float_uavsim_writes_reads_back(x):
    assert _float(repr(x)) == x and math.copysign(1, _float(repr(x))) == math.copysign(1, x)


@settings(max_examples=examples(300))
@given(st.integers(min_value=-(2**53) + 1, max_value=2**53 - 1))
def test_every_int_uavsim_writes_reads_back(n):
    assert _int(str(n)) == n


@settings(max_examples=examples(300))
@given(st.text(min_size=1, max_size=12).filter(lambda s: not s.isascii()))
def test_a_cell_with_any_other_character_is_no_number(text):
    for read in (_float, _int):
        with pytest.raises(ValueError):
            read(text)
