"""``summary.csv`` and the figures of a sweep, from its dataset.

The network-level metrics of an episode are those of ``compare``'s figures
(:func:`uavsim.viz.figures.per_episode`): the sum of the UAVs' throughput, the
relay's lifetime (the network lifetime), the UAVs' mean consumption rate, and
the sum of their moves. A run's value is its mean over episodes; runs are the
samples of the mean and its Student-t 95% interval.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from uavsim.viz import style
from uavsim.viz.figures import mean_band, write_table

#: (column of summary.csv, axis label of the figures)
METRICS = (("sum_throughput", "sum throughput per episode (bit/s/Hz·slot)"),
           ("network_lifetime", "network lifetime (relay transmissions)"),
           ("consumption_rate", "consumption rate (J/slot)"), ("moves", "moves (per episode)"))


def per_run(df):
    """Each (point, mode, run)'s metrics: the per-episode network values, averaged over episodes."""
    df = df.assign(_relay_life=np.where(df["role"] == "relay", df["lifetime"], 0))
    episodes = df.groupby(["point", "mode", "run", "episode"], sort=False).agg(
        sum_throughput=("throughput", "sum"), network_lifetime=("_relay_life", "sum"),
        consumption_rate=("consumption_rate", "mean"), moves=("moves", "sum"))
    return episodes.groupby(level=["point", "mode", "run"], sort=False).mean().reset_index()


def _cell(v) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def write_summary(out: Path, runs, points, keys: list[str], labels: list[str]) -> str:
    """``summary.csv``: per point and mode, the mean and 95% CI half-width of each metric over runs."""
    header = ["point", *keys, "mode", "runs"]
    for name, _ in METRICS:
        header += [f"{name}_mean", f"{name}_ci95"]
    rows = []
    groups = {key: g for key, g in runs.groupby(["point", "mode"], sort=False)}
    for p in points:
        for label in labels:
            if (p.index, label) not in groups:  # a label that names a swept strategy exists at its points only
                continue
            g = groups[(p.index, label)].sort_values("run")
            row = [p.index, *(_cell(p.values[k]) for k in keys), label, len(g)]
            for name, _ in METRICS:
                m, h = mean_band(g[name].to_numpy(dtype=float).reshape(-1, 1))
                row += [repr(float(m[0])), repr(float(h[0]))]
            rows.append(row)
    return write_table(out, "summary", header, rows)


def figure_stem(keys) -> str:
    """An axis's figure's file name without suffix: ``sweep-learning.epsilon``, ``sweep-uav.count+world.regions``."""
    return "sweep-" + re.sub(r"[^A-Za-z0-9.+=-]", "_", "+".join(keys))


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def axis_figures(out: Path, runs, points, axes, labels: list[str]) -> list[str]:
    """One figure per axis: each metric against the axis value, one line per mode, with 95% CI bands.

    A mode's line gathers its labels: with a swept strategy (``0+relay=random``
    at one point, ``0+relay=max-residual-energy`` at the next) it is still mode 0.

    With several axes, a value's samples are the runs of every point at that
    value (the other axes pooled): the figure shows the axis's marginal effect.
    """
    names = []
    series: dict[str, list[str]] = {}  # a line per mode: its labels differ by point when a strategy is swept
    for label in labels:
        series.setdefault(_series(label), []).append(label)
    for axis in axes:
        distinct: list[tuple] = []
        at = {}
        for p in points:
            v = tuple(p.values[k] for k in axis.keys)
            if v not in distinct:
                distinct.append(v)
            at[p.index] = distinct.index(v)
        first = [v[0] for v in distinct]
        xs = first if len(axis.keys) == 1 and _numeric(first) else list(range(len(distinct)))
        ticks = None if xs is first else [", ".join(_cell(x) for x in v) for v in distinct]
        frame = runs.assign(_x=runs["point"].map(at), _series=runs["mode"].map(_series))
        table, curves = [], {}
        for name, _ in METRICS:
            for label in series:
                mine = frame[frame["_series"] == label]
                mean, half = [], []
                for j in range(len(distinct)):
                    samples = mine.loc[mine["_x"] == j, name].to_numpy(dtype=float)
                    if not samples.size:  # this label does not run at this value (a swept strategy): a gap
                        mean.append(float("nan"))
                        half.append(float("nan"))
                        continue
                    m, h = mean_band(samples.reshape(-1, 1))
                    mean.append(float(m[0]))
                    half.append(float(h[0]))
                    table.append([_cell(distinct[j][0]) if len(axis.keys) == 1 else json.dumps(list(distinct[j])),
                                  label, name, repr(mean[-1]), repr(mean[-1] - half[-1]), repr(mean[-1] + half[-1])])
                curves[(name, label)] = (np.array(mean), np.array(half))
        stem = figure_stem(axis.keys)
        names.append(write_table(out, stem, ["value", "mode", "metric", "mean", "ci95_low", "ci95_high"], table))
        names += _draw(out, stem, axis, xs, ticks=ticks, curves=curves, series=series)
    return names


def _series(label: str) -> str:
    """The line a mode label belongs to: ``0+relay=random`` is on mode 0's line."""
    return label.split("+", 1)[0]


def _draw(out: Path, stem: str, axis, xs, ticks, curves, series: dict) -> list[str]:
    pyplot = style.plt()
    with pyplot.rc_context(style.rc()):
        fig, grid = pyplot.subplots(2, 2, figsize=(style.COLUMN[0] * 2, style.COLUMN[1] * 1.8))
        try:
            for ax, (name, ylabel) in zip(grid.ravel(), METRICS):
                for label, members in series.items():
                    mean, half = curves[(name, label)]
                    text = members[0] if len(members) == 1 else f"{label}, strategy as on the axis"
                    ax.plot(xs, mean, color=style.mode_colour(label), linestyle=style.mode_dash(label),
                            marker="o", markersize=2.5, label=f"mode {style.drawn_text(text, 40)}")
                    ax.fill_between(xs, mean - half, mean + half, color=style.mode_colour(label), alpha=0.18,
                                    linewidth=0)
                ax.set_ylabel(ylabel)
                ax.set_xlabel(style.drawn_text(" / ".join(axis.keys), 60))
                if ticks is not None:
                    ax.set_xticks(xs, [style.drawn_text(t, 16) for t in ticks])
                ax.grid(True, alpha=0.3)
            grid[0, 0].legend(frameon=False)
            fig.tight_layout()
            return style.save(fig, out, stem)
        finally:
            pyplot.close(fig)
