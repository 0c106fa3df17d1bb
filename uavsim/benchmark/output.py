"""What ``uavsim benchmark`` writes: ``table.csv``, ``table.md``, ``tasks.md``, ``benchmark.png``, ``timings.csv``
and ``timings.md``.

``table.csv``, ``table.md`` and ``tasks.md`` hold only numbers that the same arguments reproduce bit for bit (the simulations
and PPO's training on one torch thread are deterministic): scores, oracles, shares and agent-steps. The wall
times, which vary from run to run, are in ``timings.csv`` and ``timings.md`` alone. The figure is drawn from the same numbers with
no timestamp in its metadata.
"""

from __future__ import annotations

import csv
import io

import numpy as np
from scipy import stats

from uavsim.benchmark.tasks import SCORE
from uavsim.io.atomic import atomic_savefig, atomic_write_text

TABLE_COLUMNS = ("task", "learner", "training_seeds", "score_mean", "score_ci95", "oracle_mean", "share_mean_pct",
                 "share_ci95_pct", "agent_steps_per_seed", "note")
TIMING_COLUMNS = ("task", "learner", "training_seed", "train_seconds", "eval_seconds")
#: The learners that need neither training nor the rate map: what a learner must beat to have learnt anything.
BLIND = ("random walk", "constant up", "constant down", "constant left", "constant right", "constant stay")
#: The baseline that reads the rate map of its neighbouring cells (the yardstick, docs/guide/benchmark.md).
CLIMB = "hill-climb"


def paired(learner, reference) -> tuple[float, float, str]:
    """``learner``'s score minus ``reference``'s, paired by training seed (each seed's held-out topologies are the
    same for every learner): mean, 95% half-width and ``higher``, ``lower`` or ``within noise``."""
    d = np.asarray(learner.scores, dtype=float) - np.asarray(reference.scores, dtype=float)
    n = d.size
    m = float(d.mean())
    h = float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    return m, h, "higher" if m - h > 0 else "lower" if m + h < 0 else "within noise"


def paired_lines(cells, names) -> list[str]:
    """The learners against the best blind baseline of each task (the highest mean of :data:`BLIND`, the hardest
    of them to beat) and against the hill-climb, paired by training seed."""
    by = {(c.task, c.learner): c for c in cells}
    learners = [n for n in dict.fromkeys(c.learner for c in cells) if n not in BLIND and n != CLIMB]
    lines = ["", "Paired by training seed (every learner is scored on the same held-out topologies for a seed): a "
             "learner's score minus that of the best of the random walk and the five constant actions on the task, "
             "and minus the hill-climb's; mean ± 95% interval over the training seeds, **higher** or **lower** where "
             "the interval leaves out 0:", "", "| learner | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for name in learners:
        row = [name]
        for t in names:
            c = by.get((t, name))
            blind = [by[(t, b)] for b in BLIND if (t, b) in by and not by[(t, b)].note]
            climb = by.get((t, CLIMB))
            if c is None or c.note or not blind:
                row.append(_short(c.note) if c is not None and c.note else "")
                continue
            best = max(blind, key=lambda b: float(np.mean(b.scores)))
            parts = []
            for ref in (best, climb):
                if ref is not None and not ref.note:
                    m, h, word = paired(c, ref)
                    parts.append(f"− {ref.learner}: {m:+,.1f} ± {h:,.1f} (**{word}**)")
            row.append("; ".join(parts))
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _num(x: float) -> str:
    return f"{x:.4f}"


def table_rows(cells) -> list[list[str]]:
    rows = []
    for c in cells:
        if c.note:
            rows.append([c.task, c.learner, "0", "", "", "", "", "", "", c.note])
            continue
        (m, h), (p, ph) = c.score(), c.share()
        rows.append([c.task, c.learner, str(len(c.scores)), _num(m), _num(h), _num(c.oracle()), _num(p), _num(ph),
                     str(c.agent_steps), ""])
    return rows


def _csv(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def write_table(out, cells) -> None:
    atomic_write_text(out / "table.csv", _csv(TABLE_COLUMNS, table_rows(cells)))


def write_timings(out, cells) -> None:
    rows = [[c.task, c.learner, str(k + 1), f"{tr:.2f}", f"{ev:.2f}"]
            for c in cells for k, (tr, ev) in enumerate(zip(c.train_seconds, c.eval_seconds))]
    atomic_write_text(out / "timings.csv", _csv(TIMING_COLUMNS, rows))


def _short(note: str) -> str:
    """A note in a table cell: its first clause (``table.csv`` has the whole of it)."""
    return note.split(":")[0].replace("|", "/")


def markdown(cells, tasks, command: str, budget) -> str:
    """The learner x task tables for the docs: score ± 95% half-width (share of the oracle ± its half-width), then
    the training cost in agent-steps."""
    names = [t.name for t in tasks]
    by = {(c.task, c.learner): c for c in cells}
    learners = list(dict.fromkeys(c.learner for c in cells))
    head = ["| learner | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    lines = [f"Made by `{command}`: {budget.seeds} training seeds, each scored on {budget.eval_seeds} held-out "
             f"seed{'s' * (budget.eval_seeds != 1)} ({budget.eval_runs} run{'s' * (budget.eval_runs != 1)} each); a "
             f"cell is the mean ± the 95% interval over the training seeds of the {SCORE}, and in brackets its "
             "share of the oracle.", "", *head]
    for name in learners:
        row = [name]
        for t in names:
            c = by.get((t, name))
            if c is None or c.note:
                row.append(_short(c.note) if c is not None else "")
            else:
                (m, h), (p, ph) = c.score(), c.share()
                row.append(f"{m:,.1f} ± {h:,.1f} ({p:.1f} ± {ph:.1f}%)")
        lines.append("| " + " | ".join(row) + " |")
    oracle_row = ["oracle (best-cell bound)"]
    for t in names:
        scored = [c for c in cells if c.task == t and not c.note]
        oracle_row.append(f"{scored[0].oracle():,.1f} (100%)" if scored else "")
    lines.append("| " + " | ".join(oracle_row) + " |")
    lines += ["", "Training cost, agent-steps (one UAV, one slot) per training seed:", "", *head]
    for name in learners:
        row = [name]
        for t in names:
            c = by.get((t, name))
            row.append("" if c is None else _short(c.note) if c.note else f"{c.agent_steps:,}")
        lines.append("| " + " | ".join(row) + " |")
    lines += paired_lines(cells, names)
    return "\n".join(lines) + "\n"


def timings_markdown(cells, tasks, reference_s: float) -> str:
    """Wall seconds per training seed (training; evaluation) of every cell, with the host's speed beside them.
    Not byte-stable: the wall times of one run on one host."""
    names = [t.name for t in tasks]
    by = {(c.task, c.learner): c for c in cells}
    learners = list(dict.fromkeys(c.learner for c in cells))
    lines = [f"Wall seconds per training seed, training; held-out evaluation (mean over the seeds). Host "
             f"reference: {reference_s:.3f} s for a pure-Python loop of 10^6 additions.", "",
             "| learner | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for name in learners:
        row = [name]
        for t in names:
            c = by.get((t, name))
            row.append("" if c is None or not c.train_seconds else
                       f"{np.mean(c.train_seconds):.1f}; {np.mean(c.eval_seconds):.1f}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def write_timings_markdown(out, cells, tasks, reference_s: float) -> None:
    atomic_write_text(out / "timings.md", timings_markdown(cells, tasks, reference_s))


def tasks_markdown(tasks, horizons: dict, budget) -> str:
    """The tasks as the docs list them: ``horizons`` is ``{task: (slots per episode, the scenario's episodes)}``;
    the training and evaluation episodes are ``budget``'s where it sets them."""
    lines = ["| task | file | what leaves headroom | horizon | PPO's reward | what a policy observes |",
             "|---|---|---|---|---|---|"]
    for t in tasks:
        steps, episodes = horizons[t.name]
        train, play = budget.train_episodes or episodes, budget.eval_episodes or t.eval_episodes
        lines.append(f"| `{t.name}` | `scenarios/{t.file}` | {t.what} | {steps} slots an episode; {train} training "
                     f"episodes, {play} in a held-out run | `{t.reward}` | {t.observation} |")
    return "\n".join(lines) + "\n"


def write_tasks(out, tasks, horizons: dict, budget) -> None:
    atomic_write_text(out / "tasks.md", tasks_markdown(tasks, horizons, budget))


def write_markdown(out, cells, tasks, command: str, budget) -> None:
    atomic_write_text(out / "table.md", markdown(cells, tasks, command, budget))


#: Panels per row of the figure: a page's width.
FIGURE_COLUMNS = 4


def write_figure(out, cells, tasks) -> None:
    """``benchmark.png``: per task, every learner's share of the oracle with its 95% interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learners = list(dict.fromkeys(c.learner for c in cells))
    by = {(c.task, c.learner): c for c in cells}
    cols = min(len(tasks), FIGURE_COLUMNS)
    rows = -(-len(tasks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, (0.35 * len(learners) + 1.6) * rows), sharey=True,
                             squeeze=False)
    y = np.arange(len(learners))
    for ax in axes.flat[len(tasks):]:
        ax.set_visible(False)
    for ax, task in zip(axes.flat, tasks):
        shares, halves, notes = [], [], []
        for name in learners:
            c = by.get((task.name, name))
            p, h = c.share() if c is not None and not c.note else (np.nan, 0.0)
            shares.append(p)
            halves.append(h)
            notes.append(_short(c.note) if c is not None and c.note else "")
        ax.barh(y, shares, xerr=halves, color="#4c72b0", ecolor="black", capsize=2)
        low = np.nanmin(shares) if np.isfinite(shares).any() else 0.0
        ax.set_xlim(max(0.0, np.floor(low / 5) * 5 - 5), 100.5)
        ax.axvline(100, color="grey", lw=0.8)
        ax.set_title(task.name, fontsize=10)
        ax.set_xlabel("% of the oracle (held-out seeds)")
        for yi, note in zip(y, notes):
            if note:
                ax.text(ax.get_xlim()[0], yi, f" {note}", va="center", fontsize=7, color="grey")
    for row in axes:
        row[0].set_yticks(y, learners, fontsize=8)
    axes[0][0].invert_yaxis()  # the axes share y: every row's order follows
    fig.tight_layout()
    atomic_savefig(fig, out / "benchmark.png", dpi=100, metadata={"Software": None})
    plt.close(fig)
