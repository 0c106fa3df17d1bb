"""The cells of every CSV uavsim writes, and how they are read back.

Numbers are written as the shortest text that reads back as the same double
(``repr``): stable bytes, no digit lost. Text that a spreadsheet would take
for a formula (a cell starting with ``=``, ``+``, ``-``, ``@``, a tab or a
carriage return, OWASP's "CSV injection" list) gets a leading apostrophe,
the spreadsheets' own mark for "this is text": a scenario name or mode label
``=cmd|' /C calc'!A0`` is shown, never run. A text that is a plain number
(``-1.5``, a negative mode) is left alone, and a text that starts with an
apostrophe gets one more, so that :func:`text_of` gives back every text
exactly. Every CSV writer of uavsim (``episodes.csv``, ``events.csv``,
``allocations.csv``, ``trace.csv``, the figures' tables, ``summary.csv``,
``sensitivity.csv``) writes its cells through :func:`cell`.
"""

from __future__ import annotations

import csv

import numpy as np

#: A cell starting with one of these is read as a formula by Excel, LibreOffice or Google Sheets.
FORMULA_START = frozenset("=+-@\t\r")
ESCAPE = "'"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def safe_text(text: str) -> str:
    """``text`` as a CSV cell no spreadsheet runs: an apostrophe before a formula's first character."""
    if text and (text[0] == ESCAPE or (text[0] in FORMULA_START and not _is_number(text))):
        return ESCAPE + text
    return text


def text_of(cell_text: str) -> str:
    """The text a cell written by :func:`safe_text` holds (its escape removed)."""
    return cell_text[1:] if cell_text.startswith(ESCAPE) else cell_text


def cell(v):
    """One value as uavsim writes it into a CSV: floats by ``repr``, text through :func:`safe_text`."""
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return safe_text(v)
    return v if isinstance(v, int) else str(v)


class Writer:
    """``csv.writer`` whose rows go through :func:`cell` (LF line ends, as every uavsim CSV)."""

    def __init__(self, f) -> None:
        self._w = csv.writer(f, lineterminator="\n")

    def writerow(self, row) -> None:
        self._w.writerow([cell(v) for v in row])

    def writerows(self, rows) -> None:
        for row in rows:
            self.writerow(row)

    def writerows_plain(self, rows) -> None:
        """Rows of Python ints, Python floats and texts already through :func:`safe_text`, as they are: the
        csv module writes a float as ``str``, which is its ``repr``, so the cells are those of :func:`cell`."""
        self._w.writerows(rows)
