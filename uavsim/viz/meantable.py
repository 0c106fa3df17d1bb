"""The table that ``run`` and ``compare`` end with on stdout: per mode, the mean and 95% interval of each figure's
metric.

The numbers are those of the figures and of a sweep's ``summary.csv``: an episode's network-level value
(:func:`uavsim.viz.figures.per_episode`), a run's mean over its episodes, and over the runs (the samples) the mean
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


#: A half-width this small beside its mean is the rounding of equal samples' float sum, not spread: shown as 0.
NOISE = 1e-9


def cell(mean: float, half: float) -> str:
    if abs(half) <= NOISE * abs(mean):
        half = 0.0
    return f"{f(mean, MEAN_DIGITS)} ± {f(half, HALF_DIGITS)}"


#: The heading of the column ``compare`` adds beside the sum throughput, and the note under the table that says what
#: it is (:func:`uavsim.paper.bestcell.best_cell_bound`).
BOUND_HEADING = "of best cell"
BOUND_NOTE = ("of best cell: the sum throughput as a share of the mode's best-cell bound, every UAV at its region's "
              "best cell from slot 0 with nothing lost (T x the sum of the UAVs' best rates, the mode's own allocation)")
#: The note where the rate maps change within an episode: the bound sums every slot's best rates.
BOUND_NOTE_SLOTS = ("of best cell: the sum throughput as a share of the mode's best-cell bound, every UAV with a task at "
                    "its region's best cell of every slot with nothing lost (the sum over the slots of those UAVs' best "
                    "rates, the mode's own allocations)")


def bound_share(res: Results, label: str, bound) -> str:
    """The mode's mean sum throughput over its mean best-cell bound (the same runs and episodes), in percent."""
    top = float(bound.mean())
    return f"{100 * per_episode(res, label, 'throughput').mean() / top:.1f}%" if top > 0 else "n/a"


def mean_table(res: Results, bound: dict | None = None, per_slot: bool = False) -> str:
    """The table's lines: a heading that says what the numbers are, then one row per mode; with ``bound`` (per
    mode label, the best-cell bound of every run and episode) a column of each mode's share of it, and a note
    (``per_slot``: the bound sums every slot's maps, :func:`uavsim.paper.bestcell.best_cell_bound`)."""
    s = res.scenario
    rows = [["mode", *(heading for _, heading in COLUMNS)]]
    if bound is not None:
        rows[0].insert(2, BOUND_HEADING)
    for label in res.labels:
        means = mode_means(res, label)
        rows.append([legend(label, res.names.get(label)), *(cell(*means[m]) for m, _ in COLUMNS)])
        if bound is not None:
            rows[-1].insert(2, bound_share(res, label, bound[label]))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [f"per mode: mean ± 95% CI over {s.runs} run{'s' if s.runs != 1 else ''} of each run's mean "
             f"over {s.episodes} episode{'s' if s.episodes != 1 else ''} (sum throughput per episode, "
             "network lifetime in relay transmissions)"]
    lines += ["  " + "   ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
              .rstrip() for r in rows]
    if bound is not None:
        lines.append(BOUND_NOTE_SLOTS if per_slot else BOUND_NOTE)
    return "\n".join(lines)
