"""Figures over episodes and over mission time, each with the CSV of what it draws.

Every figure is made from a table, and the table is written beside it as
``STEM.csv``: ``compare`` and ``reproduce`` compute the table from their
results, ``uavsim plot`` from the files of an output folder, and both draw it
with the same function (in the house style of :mod:`uavsim.viz.style`).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from uavsim.viz import style
from uavsim.io.atomic import atomic_write_text
from uavsim.io.csvcells import Writer
from uavsim.io.results import ResultError, Results
from uavsim.plugin.modenames import legend
from uavsim.scenario.schema import Scenario


def mean_band(values: np.ndarray, level: float = 0.95):
    """Mean over axis 0 and the half-width of a Student-t confidence interval of that mean.

    With a single run the band has zero width (nothing to estimate it from).
    """
    from scipy import stats

    values = np.asarray(values, dtype=float)
    mean = values.mean(axis=0)
    n = values.shape[0]
    if n < 2:
        return mean, np.zeros_like(mean)
    sem = values.std(axis=0, ddof=1) / np.sqrt(n)
    return mean, stats.t.ppf(0.5 + level / 2, n - 1) * sem


def per_episode(res: Results, label: str, metric: str) -> np.ndarray:
    """``(runs, episodes)`` of a network-level metric for one mode.

    ``throughput``: sum over UAVs; ``lifetime``: the relay's (network lifetime);
    ``consumption_rate``: mean over UAVs.
    """
    role = res.column("role", label)
    if metric == "throughput":
        return res.column("throughput", label).sum(axis=2)
    if metric == "lifetime":
        life = res.column("lifetime", label)
        return np.where(role == "relay", life, 0.0).sum(axis=2)
    if metric == "consumption_rate":
        return res.column("consumption_rate", label).mean(axis=2)
    raise ValueError(metric)


def _num(v) -> str:
    """A figure table's number; NaN or infinity there is a bug, never written."""
    x = float(v)
    if not np.isfinite(x):
        raise ResultError(f"a figure table would hold {x!r}: a non-finite figure value is a bug; it was not written")
    return repr(x)


def _non_finite(v) -> bool:
    # Numbers reach a table as floats or as the text of _num, which refuses a non-finite one itself; a text
    # cell such as a scenario named "nan" is text.
    return isinstance(v, (float, np.floating)) and not np.isfinite(v)


def write_table(out: Path, stem: str, header, rows) -> str:
    """``STEM.csv`` of a figure; a table holding NaN or infinity is a bug and is never written."""
    rows = list(rows)
    bad = next((v for row in rows for v in row if _non_finite(v)), None)
    if bad is not None:
        raise ResultError(f"{stem}.csv would hold {bad}: a non-finite figure value is a bug; it was not written")
    buf = io.StringIO()
    w = Writer(buf)
    w.writerow(header)
    w.writerows(rows)
    atomic_write_text(Path(out) / f"{stem}.csv", buf.getvalue())
    return f"{stem}.csv"


# ----------------------------------------------------------------------------- curves that coincide

def resolution(ax) -> float:
    """How far apart in y two curves of ``ax`` must be to be seen apart: a line's width, in data units."""
    import matplotlib as mpl

    height_pt = ax.get_window_extent().height * 72.0 / ax.figure.dpi
    low, high = ax.get_ylim()
    return float(mpl.rcParams["lines.linewidth"]) / max(height_pt, 1e-9) * (high - low)


def coinciding(drawn: list[tuple[str, np.ndarray, np.ndarray]], tol: float, modes: bool = False) -> list[str]:
    """Notes on the curves that hide one another: groups of ``(label, plotted y, data)`` whose plotted y
    differ by at most ``tol`` at every point (:func:`resolution`); "identical data" when their data are equal.

    ``modes``: name a curve by its mode number (the first word of its label)."""
    groups: list[list[int]] = []
    for i, (_, y, _) in enumerate(drawn):
        for g in groups:
            ref = drawn[g[0]][1]
            if ref.shape == y.shape and np.all(np.abs(ref - y) <= tol):
                g.append(i)
                break
        else:
            groups.append([i])
    notes = []
    for g in (g for g in groups if len(g) > 1):
        names = [drawn[i][0].split()[0] if modes else drawn[i][0] for i in g]
        same = all(np.array_equal(drawn[g[0]][2], drawn[i][2]) for i in g[1:])
        joined = ", ".join(names[:-1]) + " and " + names[-1]
        notes.append(f"{'modes ' if modes else ''}{joined}: " + ("identical data, one line" if same else
                                                                  "on one line at this scale"))
    return notes


# ----------------------------------------------------------------------------- curves over episodes

def curve_table(series: list[tuple[str, np.ndarray]]) -> tuple[list[str], list[list]]:
    """Header and rows of a curve figure: per series and episode, the mean over runs, its 95% band, every run."""
    runs = series[0][1].shape[0]
    rows = []
    for label, values in series:
        mean, half = mean_band(values)
        for e in range(len(mean)):
            rows.append([label, e + 1, _num(mean[e]), _num(mean[e] - half[e]), _num(mean[e] + half[e]),
                         *(_num(v) for v in values[:, e])])
    return ["series", "episode", "mean", "ci95_low", "ci95_high", *(f"run_{r}" for r in range(runs))], rows


def curves(out: Path, stem: str, series: list[tuple[str, np.ndarray]], ylabel: str, *, scale: float = 1.0,
           ylim=None, clip=(-np.inf, np.inf), inset: list[str] | None = None, modes: bool = False,
           formats=("png", "pdf")) -> list[str]:
    """One line per series over episodes: the mean over runs with a Student-t 95% band.

    ``series`` holds ``(label, values)`` with ``values`` of shape ``(runs, episodes)``;
    the plot shows ``values * scale``, the CSV the unscaled values (mean, band, every run).
    ``clip`` bounds the drawn band (in plotted units) where the quantity itself is bounded;
    ``inset`` names series to show again, zoomed, in an inset (when one series dwarfs the others);
    ``modes``: the series are modes, and take the modes' colours and dashes.
    A single series keeps its legend inside the axes, several get theirs below.
    """
    header, rows = curve_table(series)
    runs = series[0][1].shape[0]
    drawn = []
    size = style.COLUMN if len(series) == 1 else (style.COLUMN[0], style.COLUMN[1] + 0.45)
    with style.figure(size=size) as (fig, ax):
        for label, values in series:
            mean, half = mean_band(values)
            x = np.arange(1, len(mean) + 1)
            lo, hi = np.clip((mean - half) * scale, *clip), np.clip((mean + half) * scale, *clip)
            look = {"color": style.mode_colour(label), "linestyle": style.mode_dash(label)} if modes else {}
            line, = ax.plot(x, mean * scale, label=label, **look)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
            drawn.append((label, x, mean * scale, lo, hi, line.get_color(), line.get_linestyle(), values))
        ax.set_xlabel("episode")
        ax.set_ylabel(ylabel)
        ax.set_xlim(1, max(2, len(x)))
        if ylim is not None:
            ax.set_ylim(*ylim)
        ax.grid(True, alpha=0.3)
        title = f"mean of {runs} runs, 95% CI band"
        notes = coinciding([(d[0], d[2], d[7]) for d in drawn], resolution(ax), modes=modes)
        if len(series) == 1:
            ax.legend(loc="best", title=title, framealpha=0.85, handlelength=1.5, borderaxespad=0.3)
        else:
            longest = max(len(label) for label, _ in series)
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3 if longest <= 14 else 2 if
                      longest <= 24 else 1, title="\n".join([title, *notes]), frameon=False, handlelength=1.4,
                      columnspacing=0.8, handletextpad=0.4)
        if inset:
            ins = ax.inset_axes([0.13, 0.22, 0.84, 0.5])
            for label, x, m, lo, hi, colour, dash, _ in drawn:
                if label in inset:
                    ins.plot(x, m, color=colour, linestyle=dash, linewidth=0.9)
                    ins.fill_between(x, lo, hi, color=colour, alpha=0.2, linewidth=0)
            ins.set_xlim(ax.get_xlim())
            ins.tick_params(labelsize=5.5, pad=1)
            ins.grid(True, alpha=0.3)
            ins.set_title("zoom: " + ("modes " + ", ".join(style.mode_key(lab) for lab in inset) if modes else
                                      ", ".join(lab.split(":")[0] for lab in inset)), fontsize=5.5, pad=2)
        files = style.save(fig, out, stem, formats)
    return files + [write_table(out, stem, header, rows)]


def figure_files(stems, formats=("png", "pdf")) -> tuple[str, ...]:
    """The files a figure of each stem is written to (:func:`curves`, :func:`timeline_figure`): one per format, and its CSV."""
    return tuple(f"{stem}.{ext}" for stem in stems for ext in (*formats, "csv"))


#: The figures of a comparison: metric -> (file stem, y label).
COMPARE_FIGURES = {
    "throughput": ("sum_throughput", "sum throughput per episode (bit/s/Hz·slot)"),
    "lifetime": ("network_lifetime", "network lifetime (relay transmissions)"),
    "consumption_rate": ("energy_consumption_rate", "energy consumption rate (J/slot)"),
}


def compare_figures(res: Results, out: Path, formats=("png", "pdf"), metrics=None, labels=None) -> list[str]:
    """The Part-2 figures of a comparison (one line per mode over the episodes), each with its CSV."""
    written = []
    for metric, (stem, ylabel) in COMPARE_FIGURES.items():
        if metrics is None or metric in metrics:
            series = [(legend(label, res.names.get(label)), per_episode(res, label, metric))
                      for label in labels or res.labels]
            written += curves(out, stem, series, ylabel, modes=True, formats=formats)
    return written


# ----------------------------------------------------------------------------- sum throughput over time

TIMELINE = "throughput_over_time"
TIMELINE_HEADER = ["mode", "slot_start", "slot_end", "mean_sum_throughput", "band_95", "runs_reallocated"]


def reallocation_moments(allocation_rows) -> dict[str, dict[int, set]]:
    """``{mode: {time: runs re-allocated then}}`` from rows of ``allocations.csv`` (time 0 is the first allocation)."""
    out: dict = {}
    for row in allocation_rows:
        label, time, run = str(row[0]), int(row[1]), int(row[2])
        if time > 0:
            out.setdefault(label, {}).setdefault(time, set()).add(run)
    return out


def timeline_table(res: Results) -> list[list]:
    """Rows of ``throughput_over_time.csv``: per mode, slots averaged in windows (about 400 in all), then over
    runs with a 95% band, and how many re-allocations fall in each window."""
    realloc = reallocation_moments(res.iter_allocation_rows())
    rows = []
    for label in [lab for lab in res.labels if any(k[0] == lab for k in res.timeline)]:
        runs = sorted(r for (lab, r) in res.timeline if lab == label)
        series = np.stack([res.timeline[(label, r)] for r in runs])
        total = series.shape[1]
        width = max(1, total // 400)
        n = total // width
        windows = series[:, : n * width].reshape(len(runs), n, width).mean(axis=2)
        mean, half = mean_band(windows)
        moments = realloc.get(label, {})
        for i in range(n):
            lo, hi = i * width, (i + 1) * width
            count = sum(len(w) for t, w in moments.items() if lo <= t < hi)
            rows.append([label, lo, hi, _num(mean[i]), _num(half[i]), count])
    return rows


def timeline_plot(out: Path, rows: list[list], moments: dict, scenario: Scenario, formats=("png",),
                  names: dict | None = None) -> list[str]:
    """Sum throughput over mission time for each mode (``rows`` of :func:`timeline_table`), the re-allocation
    moments dotted: the darker, the more runs. ``names``: each mode's legend name (:mod:`uavsim.plugin.modenames`)."""
    runs, names = scenario.runs, names or {}
    drawn = []
    with style.figure(size=(style.COLUMN[0], style.COLUMN[1] + 0.2)) as (fig, ax):
        labels = list(dict.fromkeys(str(r[0]) for r in rows))
        for label in labels:
            mine = [r for r in rows if str(r[0]) == label]
            x = np.array([(int(r[1]) + int(r[2])) / 2 for r in mine])
            mean = np.array([float(r[3]) for r in mine])
            half = np.array([float(r[4]) for r in mine])
            colour = style.mode_colour(label)
            ax.plot(x, mean, linewidth=0.9, color=colour, label=legend(label, names.get(label)))
            drawn.append((label, mean, mean))
            ax.fill_between(x, mean - half, mean + half, color=colour, alpha=0.2, linewidth=0)
            for time, who in sorted(moments.get(label, {}).items()):
                ax.axvline(time, color=colour, linestyle=":", linewidth=0.7, alpha=0.25 + 0.75 * len(who) / runs)
        steps = scenario.steps
        for e in range(1, scenario.episodes):
            ax.axvline(e * steps, color="0.85", linewidth=0.5, zorder=0)
        ax.set_xlabel("mission time (slots; grey: episode starts)")
        ax.set_ylabel("sum throughput per slot (bit/s/Hz)")
        ax.set_title(f"{style.drawn_text(scenario.name)}: mean of {runs} runs, 95% band\ndotted: re-allocations (darker: more runs)")
        ax.grid(True, alpha=0.3)
        notes = coinciding(drawn, resolution(ax), modes=True)
        ax.legend(loc="best", framealpha=0.85, title="\n".join(notes) or None)
        return style.save(fig, out, TIMELINE, formats)


def timeline_figure(res: Results, out: Path, formats=("png",)) -> list[str]:
    """The sum throughput over mission time of a dynamic scenario, and its CSV; nothing for a static one."""
    rows = timeline_table(res)
    if not rows:
        return []
    files = timeline_plot(out, rows, reallocation_moments(res.iter_allocation_rows()), res.scenario, formats,
                          res.names)
    return files + [write_table(out, TIMELINE, TIMELINE_HEADER, rows)]
