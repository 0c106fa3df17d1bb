"""The one look of every figure: colour-blind-safe colours, one colour per mode, sized for a paper's column.

The palette is Okabe and Ito's (*Color Universal Design*, 2008), which stays
distinguishable under the common colour-vision deficiencies. A mode has the
same colour (and line style, for greyscale print) in ``compare``, ``plot``,
``reproduce`` and ``animate``. Figures are 3.5 in wide, one column of a
two-column paper, with fonts that stay readable at that size.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from uavsim.io.atomic import atomic_savefig

#: Okabe-Ito, in the order the modes and other series take them.
BLUE, ORANGE, GREEN, VERMILLION, PURPLE, SKY, YELLOW, BLACK = (
    "#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000")
PALETTE = (BLUE, ORANGE, GREEN, VERMILLION, PURPLE, SKY, BLACK, YELLOW)
#: Modes 0-4 of the paper; any other label (``custom``, a plugin's mode) takes the next free colour.
MODE_COLOURS = {"0": BLUE, "1": ORANGE, "2": GREEN, "3": VERMILLION, "4": PURPLE}
_OTHER = (SKY, BLACK, YELLOW)
_DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)))
#: The paper's node colours in the palette: emergency centre red, primary users blue, UAVs green.
EC_COLOUR, PRIMARY_COLOUR, UAV_COLOUR = VERMILLION, BLUE, GREEN
FIRE_COLOUR, BURNT_COLOUR = ORANGE, "#6e6e6e"

COLUMN = (3.5, 2.6)  # inches: one column
DPI = 200  # PNG
FORMATS = ("png", "pdf", "svg")
RC = {
    "font.size": 7, "axes.labelsize": 7, "axes.titlesize": 7, "xtick.labelsize": 6.5, "ytick.labelsize": 6.5,
    "legend.fontsize": 6, "legend.title_fontsize": 6, "lines.linewidth": 1.1, "axes.linewidth": 0.6,
    "grid.linewidth": 0.4, "pdf.fonttype": 42, "svg.fonttype": "none", "svg.hashsalt": "uavsim", "savefig.bbox": "tight",
    "savefig.pad_inches": 0.03, "axes.prop_cycle": None,  # set below, once cycler is imported
}


def mode_key(label: str) -> str:
    """The mode number in a series label: ``"mode 3: random"`` and ``"3"`` both give ``"3"``."""
    label = str(label)
    if label.startswith("mode "):
        label = label[5:]
    return label.split(":")[0].strip()


def mode_colour(label: str) -> str:
    key = mode_key(label)
    if key in MODE_COLOURS:
        return MODE_COLOURS[key]
    # A stable choice for other labels (no hash(): it differs between processes).
    return _OTHER[sum(map(ord, key)) % len(_OTHER)]


def mode_dash(label: str):
    key = mode_key(label)
    return _DASHES[int(key) % len(_DASHES)] if key.isdigit() else (0, (1, 1))


def plt():
    """pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot


def rc() -> dict:
    from cycler import cycler

    return {**RC, "axes.prop_cycle": cycler(color=PALETTE)}


@contextmanager
def figure(size=COLUMN, projection=None):
    """A one-column figure and its axes in the house style; closed on exit."""
    pyplot = plt()
    with pyplot.rc_context(rc()):
        fig = pyplot.figure(figsize=size)
        ax = fig.add_subplot(projection=projection)
        try:
            yield fig, ax
        finally:
            pyplot.close(fig)


#: Per format, the metadata that would change on every save: left out, so that the same figure is the same bytes.
STABLE_METADATA = {"pdf": {"CreationDate": None}, "svg": {"Date": None}, "png": {}}


def save(fig, out: Path, stem: str, formats=("png", "pdf")) -> list[str]:
    """Write ``stem.<format>`` for each format, atomically; return the file names.

    No date goes into a file (:data:`STABLE_METADATA`): two runs of a command give byte-identical figures.
    """
    names = []
    for fmt in formats:
        atomic_savefig(fig, Path(out) / f"{stem}.{fmt}", metadata=STABLE_METADATA.get(fmt, {}),
                       **({"dpi": DPI} if fmt == "png" else {}))
        names.append(f"{stem}.{fmt}")
    return names


def drawn_text(text: str, limit: int = 60) -> str:
    """A user's text as a figure shows it: cut to ``limit`` characters, ``$`` not read as mathtext."""
    text = "".join(c if c.isprintable() else " " for c in str(text))
    if len(text) > limit:
        text = text[:limit - 1] + "\u2026"
    return text.replace("\\", "\\\\").replace("$", r"\$")
