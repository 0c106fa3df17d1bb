"""Figures: one line per mode over episodes, mean over runs with a 95% band."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .output import atomic_savefig
from .results import Results


def drawn_text(text: str, limit: int = 60) -> str:
    """A user's text as a figure shows it: cut to ``limit`` characters, ``$`` not read as mathtext."""
    text = "".join(c if c.isprintable() else " " for c in str(text))
    if len(text) > limit:
        text = text[:limit - 1] + "\u2026"
    return text.replace("\\", "\\\\").replace("$", r"\$")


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


COMPARE_FIGURES = {
    "throughput": ("sum_throughput.png", "Sum throughput per episode (bit/s/Hz x slots)"),
    "lifetime": ("network_lifetime.png", "Network lifetime: relay transmissions"),
    "consumption_rate": ("energy_consumption_rate.png", "Energy consumption rate (J/slot)"),
}


def compare_figures(res: Results, out: Path) -> list[str]:
    """Write the three Part-2 figures of a comparison into ``out``; return their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = res.scenario["runs"]
    written = []
    for metric, (fname, ylabel) in COMPARE_FIGURES.items():
        fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
        for label in res.labels:
            values = per_episode(res, label, metric)
            mean, half = mean_band(values)
            x = np.arange(1, len(mean) + 1)
            line, = ax.plot(x, mean, label=f"mode {label}", linewidth=1.6)
            ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_xlabel("episode")
        ax.set_ylabel(ylabel)
        w = res.scenario["world"]
        ax.set_title(f"{w['grid'][0]}x{w['grid'][1]} grid, {w['regions'][0] * w['regions'][1]} regions, "
                     f"{res.scenario['uav']['count']} UAVs; mean of {runs} runs, 95% band", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=min(5, len(res.labels)))
        fig.tight_layout()
        atomic_savefig(fig, out / fname)
        plt.close(fig)
        written.append(fname)
    return written


def timeline_figure(res: Results, out: Path) -> list[str]:
    """Sum throughput over mission time for each mode, with the re-allocation moments marked.

    Slots are averaged in windows (about 400 points in all), then over runs
    with a 95% band. A dotted line marks every moment at which some run was
    re-allocated; the darker, the more runs.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .output import atomic_write_text

    labels = [lab for lab in res.labels if any(k[0] == lab for k in res.timeline)]
    if not labels:
        return []
    fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=130)
    lines = ["mode,slot_start,slot_end,mean_sum_throughput,band_95,runs_reallocated"]
    realloc = {}
    for row in res.allocations.values():
        label, time, run = row[0], row[1], row[2]
        if time > 0:
            realloc.setdefault(label, {}).setdefault(time, set()).add(run)
    for label in labels:
        runs = sorted(r for (lab, r) in res.timeline if lab == label)
        series = np.stack([res.timeline[(label, r)] for r in runs])
        total = series.shape[1]
        width = max(1, total // 400)
        n = total // width
        windows = series[:, : n * width].reshape(len(runs), n, width).mean(axis=2)
        mean, half = mean_band(windows)
        x = np.arange(n) * width + width / 2
        line, = ax.plot(x, mean, linewidth=1.3, label=f"mode {label}")
        ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2, linewidth=0)
        moments = realloc.get(label, {})
        for time, who in sorted(moments.items()):
            ax.axvline(time, color=line.get_color(), linestyle=":", linewidth=0.9,
                       alpha=0.25 + 0.75 * len(who) / len(runs))
        for i in range(n):
            lo, hi = i * width, (i + 1) * width
            count = sum(len(w) for t, w in moments.items() if lo <= t < hi)
            lines.append(f"{label},{lo},{hi},{mean[i]!r},{half[i]!r},{count}")
    steps = res.scenario["steps"]
    for e in range(1, res.scenario["episodes"]):
        ax.axvline(e * steps, color="0.85", linewidth=0.5, zorder=0)
    ax.set_xlabel("mission time (slots; grey lines: episode starts)")
    ax.set_ylabel("sum throughput per slot (bit/s/Hz)")
    ax.set_title(f"{drawn_text(res.scenario['name'])}: mean of {len(runs)} runs, 95% band; dotted: re-allocations", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, out / "throughput_over_time.png")
    plt.close(fig)
    atomic_write_text(out / "throughput_over_time.csv", "\n".join(lines) + "\n")
    return ["throughput_over_time.png", "throughput_over_time.csv"]
