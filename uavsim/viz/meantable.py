"""The table that ``run`` and ``compare`` end with on stdout: per mode, the mean and 95% interval of each figure's
metric.

The numbers are those of the figures and of a sweep's ``summary.csv``: an episode's network-level value
(:func:`uavsim.figures.per_episode`), a run's mean over its episodes, and over the runs (the samples) the mean
with the half-width of its Student-t 95% interval (:func:`uavsim.viz.figures.mean_band`, which
``uavsim.paper.stats.ci`` also is; 0 with one run).
"""

from __future__ import annotations

from uavsim.io.results import Results
from uavsim.plugin.modenames import legend
from uavsim.viz.figures import mean_band, per_episode
from uavsim.viz.numbers import f

#: (metric of per_episode, column heading)
COLUMNS = (("throughput", "sum throughput"), ("lifetime", "network lifetime"),
           ("consumption_rate", "consumption rate (J/slot)"))
MEAN_DIGITS, HALF_DIGITS = 4, 2  # significant digits of a mean and of its interval's half-width


def mode_means(res: Results, label: str) -> dict[str, tuple[float, float]]:
    """``{metric: (mean, 95% half-width)}`` of one mode, over its runs."""
    out = {}
    for metric, _ in COLUMNS:
        mean, half = mean_band(per_episode(res, label, metric).mean(axis=1).reshape(-1, 1))
        out[metric] = (float(mean[0]), float(half[0]))
    return out


def cell(mean: float, half: float) -> str:
    return f"{f(mean, MEAN_DIGITS)} ± {f(half, HALF_DIGITS)}"


def mean_table(res: Results) -> str:
    """The table's lines: a heading that says what the numbers are, then one row per mode."""
    s = res.scenario
    rows = [["mode", *(heading for _, heading in COLUMNS)]]
    for label in res.labels:
        means = mode_means(res, label)
        rows.append([legend(label, res.names.get(label)), *(cell(*means[m]) for m, _ in COLUMNS)])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [f"per mode: mean ± 95% CI over {s['runs']} run{'s' if s['runs'] != 1 else ''} of each run's mean "
             f"over {s['episodes']} episode{'s' if s['episodes'] != 1 else ''} (sum throughput per episode, "
             "network lifetime in relay transmissions)"]
    lines += ["  " + "   ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
              .rstrip() for r in rows]
    return "\n".join(lines)
