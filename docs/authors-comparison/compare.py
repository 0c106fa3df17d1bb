"""The authors' published code against uavsim's ``scenarios/authors-code.toml``, side by side.

    python docs/authors-comparison/compare.py [--runs 10] [--out docs/authors-comparison]

Regenerates the uavsim side (``uavsim run`` of the profile on 27x27 / 600 steps and 81x81 / 6000
steps, 9 regions, 5 UAVs, seed 1, RUNS runs x 40 episodes) and compares it, episode by episode, with
the authors' side: ``authors_27.csv`` and ``authors_81.csv`` beside this script, per-episode totals
measured from their code (how: docs/guide/authors-code.md#how-the-authors-side-was-run). Writes
``comparison.png`` and ``comparison.csv`` (per grid, metric, source and episode: runs, mean, 95%
half-width) and prints the summary docs/guide/authors-code.md quotes.

Metrics per episode: moves per UAV and reward per UAV (means over the 5 UAVs), the relay's
throughput (the same R_PU cell by cell in both: their |h|^2 = 2/d^4 reproduced by the profile's
radio), the network's sum throughput over the 5 UAVs (the sensing UAVs' rates are their two-hop link
cell by cell too, ``radio.sensing_link = "two-hop"``, so the level compares), and that sum relative
to the run's first episode (its shape).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy import stats

HERE = Path(__file__).resolve().parent
PROFILE = HERE.parent.parent / "scenarios" / "authors-code.toml"
GRIDS = {27: 600, 81: 6000}
METRICS = ("moves", "reward", "relay_throughput", "sum_throughput", "sum_throughput_rel")
LABELS = {"moves": "moves per UAV", "reward": "reward per UAV", "relay_throughput": "relay throughput",
          "sum_throughput": "sum throughput", "sum_throughput_rel": "sum throughput / episode 1"}


def per_episode(rows: list[dict], key, relay_key, episodes: int = 40) -> dict:
    """``{metric: (runs, episodes) array, nan where a run did not reach the episode}`` from per-UAV rows."""
    runs = sorted({key(r) for r in rows})
    index = {k: i for i, k in enumerate(runs)}
    out = {m: np.full((len(runs), episodes), np.nan) for m in METRICS}
    acc: dict = {}
    for r in rows:
        i, e = index[key(r)], int(r["episode"])
        a = acc.setdefault((i, e), {"moves": [], "reward": [], "thr": 0.0, "relay": 0.0})
        a["moves"].append(float(r["moves"]))
        a["reward"].append(float(r["reward"]))
        a["thr"] += float(r["throughput"])
        if relay_key(r):
            a["relay"] += float(r["throughput"])
    for (i, e), a in acc.items():
        if len(a["moves"]) != 5:
            continue
        out["moves"][i, e] = np.mean(a["moves"])
        out["reward"][i, e] = np.mean(a["reward"])
        out["relay_throughput"][i, e] = a["relay"]
        out["sum_throughput"][i, e] = a["thr"]
    out["sum_throughput_rel"] = out["sum_throughput"] / out["sum_throughput"][:, :1]
    return out


def band(v: np.ndarray):
    """Per episode: runs, mean, Student-t 95% half-width (nan with fewer than 2 runs)."""
    n = np.sum(~np.isnan(v), axis=0)
    m = np.nanmean(np.where(np.isnan(v), np.nan, v), axis=0) if v.size else np.array([])
    sd = np.array([np.nanstd(v[:, e], ddof=1) if n[e] > 1 else np.nan for e in range(v.shape[1])])
    h = np.array([stats.t.ppf(0.975, n[e] - 1) * sd[e] / np.sqrt(n[e]) if n[e] > 1 else np.nan
                  for e in range(v.shape[1])])
    return n, m, h


def read(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def uavsim_side(grid: int, runs: int, out: Path, reuse: bool = False) -> list[dict]:
    folder = out / f"uavsim_{grid}"
    if reuse and (folder / "episodes.csv").exists():
        return read(folder / "episodes.csv")
    cmd = [sys.executable, "-m", "uavsim.cli", "run", str(PROFILE), "--runs", str(runs), "--grid", str(grid),
           "--steps", str(GRIDS[grid]), "--out", str(folder), "--quiet"]
    subprocess.run(cmd, check=True)
    return read(folder / "episodes.csv")


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--out", default=str(HERE))
    p.add_argument("--work", default=None, help="where uavsim's runs go (default: a temporary folder)")
    p.add_argument("--reuse", action="store_true", help="use uavsim's runs already in --work")
    p.add_argument("--complete-only", action="store_true",
                   help="the authors' side from their complete runs only (by default a run cut short counts in the "
                        "episodes it finished: it was stopped for time, not for its outcome)")
    a = p.parse_args(argv)
    out = Path(a.out)
    import tempfile

    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="uavsim-authors-"))
    data = {}
    for grid in GRIDS:
        ours = per_episode(uavsim_side(grid, a.runs, work, a.reuse), lambda r: r["run"], lambda r: r["role"] == "relay")
        measured = read(HERE / f"authors_{grid}.csv")
        if a.complete_only:
            done = {(r["proc"], r["run"]) for r in measured if int(r["episode"]) == 39}
            measured = [r for r in measured if (r["proc"], r["run"]) in done]
        theirs = per_episode(measured, lambda r: (r["proc"], r["run"]), lambda r: r["relay"] == "1")
        data[grid] = {"uavsim": ours, "authors": theirs}
    rows = []
    lines = []
    table = ["| grid | per episode | CIs overlap | first 3 episodes: uavsim | the authors | last 3 episodes: uavsim "
             "| the authors |", "|---|---|---|---|---|---|---|"]
    for grid, sides in data.items():
        for m in METRICS:
            b = {s: band(v[m]) for s, v in sides.items()}
            for s, (n, mean, h) in b.items():
                for e in range(len(n)):
                    rows.append((grid, m, s, e + 1, int(n[e]), repr(float(mean[e])), repr(float(h[e]))))
            (n1, m1, h1), (n2, m2, h2) = b["uavsim"], b["authors"]
            both = (n1 > 1) & (n2 > 1)
            overlap = both & (np.abs(m1 - m2) <= h1 + h2)
            eps = np.flatnonzero(both)
            first, last = (eps[:3], eps[-3:]) if len(eps) else ([], [])
            fmt = lambda mm, hh, idx: f"{np.mean(mm[idx]):.4g} ± {np.mean(hh[idx]):.2g}"  # noqa: E731
            span = lambda idx: f"{idx[0] + 1}–{idx[-1] + 1}" if len(idx) else "–"  # noqa: E731
            table.append(f"| {grid}×{grid} | {LABELS[m]} | {int(overlap.sum())} of {int(both.sum())} | "
                         f"{fmt(m1, h1, first)} | {fmt(m2, h2, first)} (ep. {span(first)}) | {fmt(m1, h1, last)} | "
                         f"{fmt(m2, h2, last)} (ep. {span(last)}) |")
            lines.append(f"{grid}x{grid} {LABELS[m]}: CIs overlap in {int(overlap.sum())}/{int(both.sum())} episodes "
                         f"(authors' runs per episode {int(n2.min())}-{int(n2.max())}, uavsim {int(n1.max())}); "
                         f"episodes {first[0] + 1 if len(first) else '-'}-{first[-1] + 1 if len(first) else '-'}: "
                         f"uavsim {fmt(m1, h1, first)}, authors {fmt(m2, h2, first)}; episodes "
                         f"{last[0] + 1 if len(last) else '-'}-{last[-1] + 1 if len(last) else '-'}: "
                         f"uavsim {fmt(m1, h1, last)}, authors {fmt(m2, h2, last)}")
    with open(out / "comparison.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(("grid", "metric", "source", "episode", "runs", "mean", "ci95_half"))
        w.writerows(rows)
    runs = {g: {s: (int(np.sum(~np.isnan(v["moves"][:, -1]))), v["moves"].shape[0]) for s, v in sides.items()}
            for g, sides in data.items()}
    table.append("")
    table.append("Runs (complete / started): " + "; ".join(
        f"{g}×{g}: uavsim {r['uavsim'][0]}/{r['uavsim'][1]}, the authors {r['authors'][0]}/{r['authors'][1]}"
        for g, r in runs.items()) + ". A mean ± half-width is the average over the episodes named of the "
        "per-episode mean and 95% half-width; an episode counts when both sides have at least 2 runs there.")
    (out / "summary.md").write_text("\n".join(table) + "\n")
    draw(data, out / "comparison.png")
    print("\n".join(lines))
    return 0


def draw(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(GRIDS), len(METRICS), figsize=(16, 5.6), constrained_layout=True)
    colours = {"uavsim": "#1f77b4", "authors": "#d62728"}
    names = {"uavsim": "uavsim, scenarios/authors-code.toml", "authors": "the authors' code (measured)"}
    for row, (grid, sides) in enumerate(data.items()):
        for col, m in enumerate(METRICS):
            ax = axes[row, col]
            for s, v in sides.items():
                n, mean, h = band(v[m])
                e = np.arange(1, len(n) + 1)
                ok = n > 0
                ax.plot(e[ok], mean[ok], color=colours[s], lw=1.4, label=names[s])
                ax.fill_between(e[ok], (mean - np.nan_to_num(h))[ok], (mean + np.nan_to_num(h))[ok],
                                color=colours[s], alpha=0.2, lw=0)
            ax.set_title(f"{grid}×{grid}, {GRIDS[grid]} steps: {LABELS[m]}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.set_xlabel("episode", fontsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    sys.exit(main())
