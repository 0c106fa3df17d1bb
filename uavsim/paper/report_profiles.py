"""The section of ``report.md`` that judges every claim under three rule sets (:mod:`uavsim.paper.profiles`),
with the single statistical rule of :mod:`uavsim.paper.verdicts`, and its figures."""

from __future__ import annotations

from uavsim.paper import verdicts
from uavsim.paper.claims import CLAIM, figure_section
from uavsim.paper.profiles import PROFILES
from uavsim.paper.reproduction import FIGURES

#: The figures of the section: stem -> (what each profile's line is, y label, scale).
PROFILE_FIGURES = {
    "part1_profiles_sum_throughput": ("norm", "sum throughput (% of best-cell bound)", 100.0),
    "part1_profiles_reward": ("reward", "accumulated reward per UAV (mean over UAVs)", 1.0),
    "part1_profiles_moves": ("moves", "moves per UAV and episode (mean over UAVs)", 1.0),
    "part1_profiles_lifetime": ("lifetime", "lifetime per UAV (10³, mean over UAVs)", 1e-3),
}
RULE = ("**The rule** (every verdict of this report on an ordering, a trend or a stated number; six outcomes): "
        "each claim is one or more tests, each a sample of one value per run — a trend is the learning after "
        "episode 1 (the last 3 minus episodes 2–4 of a run, reported with the step from episode 1 and the slope "
        "after it, so a one-episode transient is not read as learning), an ordering the difference of two modes "
        "(or UAVs) in the same run, paired by run. A test is *untestable*, with its reason, when both sides have "
        "zero variance and the same value (a saturated metric) or, for a trend or an ordering, are equal in every "
        "run; otherwise it *agrees* when the Student-t 95% interval of its mean over the runs lies on the paper's "
        "side of 0, *disagrees* when it lies on the other side, and is *within noise* otherwise. A claim that "
        "something has no effect is judged by TOST against the margin the claims table declares for it (e.g. 1% of "
        "mode 0's mean): *equivalent* when the 90% interval lies inside ±margin, *disagrees* when the 95% interval "
        "lies wholly outside it, within noise otherwise. A stated number (“= 100%”) agrees when the interval lies "
        "inside the paper's range, disagrees when it lies wholly outside, and is within noise otherwise. A claim "
        "disagrees when any test disagrees, is within noise when any other is, untestable when any other is, and "
        "agrees otherwise. A claim whose number the authors' plotting script made (their `sensorsimulation.py`: "
        "the moves' rescaling, the division of modes 2 and 3) is *drawn by the authors' plotting script*, with the "
        "transform named, and its tests are what the raw data can say: does the curve move at all, and after "
        "episode 1. Every test's per-run values are in the CSV beside its figure (`STEM_verdicts.csv`: `claim, "
        "figure, profile, test, kind, direction, low, high, run, value, mean, half, test_verdict, claim_verdict, "
        "margin, episode1, slope, reason`), so each verdict can be recomputed from it.")


def curve(o, what: str):
    """``(runs, episodes)`` of mode 0 under one profile: ``what`` is a column (mean over UAVs) or ``norm``."""
    if what == "norm":
        return verdicts.norm_throughput(o)
    return o.col("0", what).mean(axis=2)


def write_figures(rep, out) -> list[str]:
    from uavsim.paper import paperfigs as pf

    files = []
    for stem, (what, ylabel, scale) in PROFILE_FIGURES.items():
        series = [(p.name, curve(rep.sensitivity.profile(p.name), what)) for p in PROFILES]
        files += pf.curves(out, stem, series, ylabel, scale=scale)
    return files


def section(rep) -> str:
    s = rep.scenario
    judged = rep.judged
    lines = ["## Which rules reproduce which claim: the paper's text, with ε decay, and the authors' code", "",
             f"Setting: the Part-1/Part-2 world ({s.world.grid[0]}×{s.world.grid[1]} grid, 9 regions, "
             f"5 UAVs, modes 0–4), {s.runs} runs × {s.episodes} episodes × {s.steps} steps, seed 1, under "
             "three rule sets:", ""]
    lines += [f"- **{p.name}**: {p.effect}" for p in PROFILES]
    lines += ["", RULE, ""]
    setting = (f"mode 0, {s.runs} runs × {s.episodes} episodes × {s.steps} steps; one line per rule set: "
               "the mean over runs of the mean over the 5 UAVs, band: Student-t 95% interval over the runs.")
    for stem in PROFILE_FIGURES:
        lines.append(figure_section(rep, stem, setting, [], "Part-1"))
    heads = [p.name for p in PROFILES]
    lines += ["| claim | figure | " + " | ".join(heads) + " | reproduced by | why |",
              "|---|---|" + "---|" * (len(heads) + 2)]
    for key in verdicts.KEYS:
        cells = [judged[(key, h)] for h in heads]
        by = [h for h, j in zip(heads, cells) if j.verdict in verdicts.HOLDS]
        stem = verdicts.FIGURE[key]
        c = CLAIM[key]
        margin = f" Margin: ±{100 * c.margin:g}% of {c.margin_of}." if c.margin else ""
        why = f"{c.ref}, “{c.quote} …”: {c.why}{margin}"
        lines.append(f"| `{key}` | [{stem}]({stem}_verdicts.csv) | "
                     + " | ".join(f"**{j.verdict}** ({j.short()})" for j in cells)
                     + f" | {', '.join(by) if by else 'none of the three'} | {why} |")
    lines.append("")
    return "\n".join(lines)


def summary(rep) -> dict:
    return {"profile_verdicts": {f"{k}|{p}": j.verdict for (k, p), j in rep.judged.items()}}


def write_csvs(rep, out) -> list[str]:
    """``STEM_verdicts.csv`` beside every judged figure (the three profiles) and ``sensitivity_verdicts.csv``."""
    files = []
    for stem in sorted(set(verdicts.FIGURE.values())):
        js = [j for (k, _), j in rep.judged.items() if verdicts.FIGURE[k] == stem]
        verdicts.write_csv(out / f"{stem}_verdicts.csv", js)
        files.append(f"{stem}_verdicts.csv")
    verdicts.write_csv(out / "sensitivity_verdicts.csv", rep.sensitivity.judgements())
    return files + ["sensitivity_verdicts.csv"]


def judge_all(sens, paces: dict) -> dict:
    """Every claim under every profile; ``paces``: profile name -> :class:`uavsim.paper.pace.Pace`."""
    return {(k, p.name): verdicts.judge(k, sens.profile(p.name), p.name, paces[p.name])
            for p in PROFILES for k in verdicts.KEYS}


assert all(stem in FIGURES for stem in PROFILE_FIGURES)
