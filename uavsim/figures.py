"""Figures: one line per mode over episodes, mean over runs with a 95% band."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .output import atomic_savefig
from .results import Results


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
