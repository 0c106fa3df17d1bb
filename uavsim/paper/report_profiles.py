"""The section of ``report.md`` that judges every claim under three rule sets (:mod:`uavsim.paper.profiles`),
with the single statistical rule of :mod:`uavsim.paper.verdicts`, and its figures."""

from __future__ import annotations

from uavsim.paper import verdicts
from uavsim.paper.claims import figure_section
from uavsim.paper.profiles import PROFILES
from uavsim.paper.reproduction import FIGURES

#: The figures of the section: stem -> (what each profile's line is, y label, scale).
PROFILE_FIGURES = {
    "part1_profiles_sum_throughput": ("norm", "sum throughput (% of best-cell bound)", 100.0),
    "part1_profiles_reward": ("reward", "accumulated reward per UAV (mean over UAVs)", 1.0),
    "part1_profiles_moves": ("moves", "moves per UAV and episode (mean over UAVs)", 1.0),
    "part1_profiles_lifetime": ("lifetime", "lifetime per UAV (10³, mean over UAVs)", 1e-3),
}
RULE = ("**The rule** (every verdict of this report on an ordering, a trend or a stated number): each claim is "
        "one or more tests, each a sample of one value per run — a trend is the last 3 minus the first 3 episodes "
        "of a run, an ordering the difference of two modes (or UAVs) in the same run, paired by run. A test "
        "*agrees* when the Student-t 95% interval of its mean over the runs lies on the paper's side of 0, "
        "*disagrees* when it lies on the other side, and is *within noise* otherwise; a claim that something has "
        "no effect agrees when the interval contains 0 and disagrees when it does not; a stated number (“around "
        "2000”: within ±25%; “less than 500”) agrees when the interval lies inside the paper's range, disagrees "
        "when it lies wholly outside, and is within noise otherwise. A claim agrees when all its tests agree, "
        "disagrees when any disagrees, and is within noise otherwise; the Part-1 trends of reward, moves and "
        "lifetime test every UAV, as their figures draw one curve per UAV. Every test's per-run values are in the CSV "
        "beside its figure (`STEM_verdicts.csv`: `claim, figure, profile, test, kind, direction, low, high, run, "
        "value, mean, half, test_verdict, claim_verdict`), so each verdict can be recomputed from it.")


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
             f"Setting: the Part-1/Part-2 world ({s['world']['grid'][0]}×{s['world']['grid'][1]} grid, 9 regions, "
             f"5 UAVs, modes 0–4), {s['runs']} runs × {s['episodes']} episodes × {s['steps']} steps, seed 1, under "
             "three rule sets:", ""]
    lines += [f"- **{p.name}**: {p.effect}" for p in PROFILES]
    lines += ["", RULE, ""]
    setting = (f"mode 0, {s['runs']} runs × {s['episodes']} episodes × {s['steps']} steps; one line per rule set: "
               "the mean over runs of the mean over the 5 UAVs, band: Student-t 95% interval over the runs.")
    for stem in PROFILE_FIGURES:
        lines.append(figure_section(rep, stem, setting, [], "Part-1"))
    heads = [p.name for p in PROFILES]
    lines += ["| claim | figure | " + " | ".join(heads) + " | reproduced by |", "|---|---|" + "---|" * (len(heads) + 1)]
    for key in verdicts.KEYS:
        cells = [judged[(key, h)] for h in heads]
        by = [h for h, j in zip(heads, cells) if j.verdict == verdicts.AGREES]
        stem = verdicts.FIGURE[key]
        lines.append(f"| `{key}` | [{stem}]({stem}_verdicts.csv) | "
                     + " | ".join(f"**{j.verdict}** ({j.short()})" for j in cells)
                     + f" | {', '.join(by) if by else 'none of the three'} |")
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


def judge_all(sens) -> dict:
    return {(k, p.name): verdicts.judge(k, sens.profile(p.name), p.name) for p in PROFILES for k in verdicts.KEYS}


assert all(stem in FIGURES for stem in PROFILE_FIGURES)
