"""The paper's figures as their authors drew them: the transforms of their plotting script.

The authors' repository (docs/model.md#authors-code) holds ``sensorsimulation.py``, the script that
loads their runs and draws the paper's Part-1 and Part-2 figures. Several of the paper's numbers are
made there, after the simulation:

* every UAV's moves curve is min–max rescaled and given an offset and a span of the script's own
  choosing (lines 454–462, with ``normalize`` at line 47): any falling curve becomes
  "about 2,250 → 100";
* two points are overwritten by hand: UAV[3]'s accumulated reward in episode 1 (line 483) and its
  lifetime in episode 1 (line 549);
* Part-2's sum throughput of modes 2 and 3 is divided by 67 and 70 (lines 628 and 630);
* Part-1's throughput figure is each UAV's curve min–max normalised (lines 431–439; it is saved at
  line 450 to the same file as the unnormalised one of line 427, which it replaces);
* both consumption-rate figures divide an energy drop by a lifetime (lines 509–517 and 648–662).

Each transform here is one function with that citation, applied to uavsim's own mean curves (the mean
over runs, as the script transforms ``np.mean(..., axis=0)``). ``uavsim reproduce`` draws every
Part-1 and Part-2 figure twice, raw and through its transform (``STEM_asdrawn.png``), and never
applies a transform to a figure or a verdict silently: a claim whose number comes from a transform is
classified by :mod:`uavsim.paper.verdicts` as drawn, with the transform named.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

SCRIPT = "sensorsimulation.py"
REPOSITORY = "AlirezaShamsoshoara/Multi-Independent-Agent-Reinforcement-Learning-UAV-Autonomous-Spectrum-QLearning"
#: The moves figure's offset and span for UAV[0]..UAV[4] (sensorsimulation.py:454-462).
MOVES_OFFSET = (100.0, 50.0, 100.0, 100.0, 100.0)
MOVES_SPAN = (2150.0, 2000.0, 2250.0, 2450.0, 2050.0)
REWARD_UAV3_EPISODE1 = 9150.0  # sensorsimulation.py:483
LIFETIME_UAV3_EPISODE1 = 6250.0  # sensorsimulation.py:549
#: Part-2's sum throughput divisors (sensorsimulation.py:628, 630); modes 0, 1 and 4 are drawn as they are.
THROUGHPUT_DIVISOR = {"2": 67.0, "3": 70.0}


def normalize(d) -> np.ndarray:
    """Min–max over the episodes, ``(d - min) / (max - min)`` (sensorsimulation.py:47).

    A flat curve has no range: the script divides 0 by 0 there and draws nothing; so does this (NaN).
    """
    d = np.asarray(d, dtype=float)
    span = np.ptp(d, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (d - d.min(axis=0)) / np.where(span == 0, np.nan, span)


def moves_rescaled(moves: np.ndarray) -> np.ndarray:
    """``offset_i + span_i * normalize(moves_i)`` for UAV i (sensorsimulation.py:454-462).

    ``moves``: ``(episodes, 5)`` mean moves per UAV. The curve runs from ``offset_i`` at its lowest
    episode to ``offset_i + span_i`` at its highest, whatever the counts were.
    """
    moves = _five(moves)
    return np.asarray(MOVES_OFFSET) + np.asarray(MOVES_SPAN) * normalize(moves)


def reward_overwritten(reward: np.ndarray) -> np.ndarray:
    """UAV[3]'s accumulated reward in episode 1 set to 9150 (sensorsimulation.py:483)."""
    out = np.array(_five(reward), dtype=float)
    out[0, 3] = REWARD_UAV3_EPISODE1
    return out


def lifetime_overwritten(lifetime: np.ndarray) -> np.ndarray:
    """UAV[3]'s lifetime in episode 1 set to 6250 (sensorsimulation.py:549)."""
    out = np.array(_five(lifetime), dtype=float)
    out[0, 3] = LIFETIME_UAV3_EPISODE1
    return out


def throughput_normalised(throughput: np.ndarray) -> np.ndarray:
    """Every UAV's throughput curve min–max normalised (sensorsimulation.py:431-439, ``normalize`` at 47)."""
    return normalize(np.asarray(throughput, dtype=float))


def modes_throughput_divided(curves: dict) -> dict:
    """Mode 2's sum throughput divided by 67 and mode 3's by 70 (sensorsimulation.py:628, 630)."""
    return {m: np.asarray(c, dtype=float) / THROUGHPUT_DIVISOR.get(m, 1.0) for m, c in curves.items()}


def consumption_per_lifetime(drop: np.ndarray, lifetime: np.ndarray) -> np.ndarray:
    """An energy drop per episode divided by a lifetime (sensorsimulation.py:509-517 and 648-662).

    Part-1 (line 357) takes the drop over the whole episode and each UAV's lifetime; Part-2 (lines
    610-612) the drop to slot ⌊0.75 T⌋, averaged over UAVs, and the relay's lifetime.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(drop, dtype=float) / np.where(np.asarray(lifetime) == 0, np.nan, lifetime)


def _five(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.ndim != 2 or v.shape[1] != 5:
        raise ValueError(f"the authors' script draws 5 UAVs; got curves of shape {v.shape}")
    return v


@dataclass(frozen=True)
class Transform:
    """One transform of the authors' plotting script, with where it is."""

    name: str
    lines: str  # line numbers in sensorsimulation.py
    what: str  # one sentence for the report
    function: Callable | None  # None: the figure is drawn as computed
    note: str = ""  # where else in the script the transform reaches

    @property
    def cite(self) -> str:
        return f"{SCRIPT}:{self.lines}"


#: The transform of every Part-1 and Part-2 figure of ``uavsim reproduce`` (stem -> Transform).
TRANSFORMS = {
    "part1_sum_throughput": Transform(
        "per-UAV min–max normalisation", "431-439",
        "each UAV's throughput curve is rescaled to run from 0 at its lowest episode to 1 at its highest",
        throughput_normalised, "normalize at line 47; saved at line 450 over the file of line 427"),
    "part1_reward": Transform(
        "UAV[3]'s episode 1 overwritten", "483", "UAV[3]'s accumulated reward in episode 1 is set to 9150 by hand",
        reward_overwritten),
    "part1_moves": Transform(
        "moves min–max rescaled", "454-462",
        "UAV i's moves curve is drawn as offset_i + span_i · normalize(moves_i), offsets 100, 50, 100, 100, 100 "
        "and spans 2150, 2000, 2250, 2450, 2050", moves_rescaled, "normalize at line 47"),
    "part1_lifetime": Transform(
        "UAV[3]'s episode 1 overwritten", "549", "UAV[3]'s lifetime in episode 1 is set to 6250 by hand",
        lifetime_overwritten),
    "part1_consumption_rate": Transform(
        "energy drop ÷ lifetime", "509-517",
        "each UAV's energy drop over the whole episode (mean over runs) is divided by its lifetime",
        consumption_per_lifetime, "the drop over the whole episode at line 357"),
    "part2_sum_throughput": Transform(
        "modes 2 and 3 divided by 67 and 70", "628, 630",
        "mode 2's sum throughput is divided by 67 and mode 3's by 70; modes 0, 1 and 4 are drawn as they are",
        modes_throughput_divided),
    "part2_network_lifetime": Transform(
        "none", "677-685", "the relay's lifetime is drawn as computed", None),
    "part2_consumption_rate": Transform(
        "energy drop ÷ the relay's lifetime", "648-662",
        "the energy drop to slot ⌊0.75 T⌋ (mean over UAVs and runs) is divided by the relay's lifetime",
        consumption_per_lifetime, "the drop to slot ⌊0.75 T⌋ at lines 610-612"),
}


# ----------------------------------------------------------------------------- uavsim's data, as drawn

#: The raw panel's quantity (the drawn panel is in the script's units).
YLABEL = {"part1_sum_throughput": "throughput per UAV (bit/s/Hz·slot)", "part1_reward": "accumulated reward (Σβ)",
          "part1_moves": "moves per episode", "part1_lifetime": "lifetime (transmissions)",
          "part1_consumption_rate": "consumption rate (J/slot)", "part2_sum_throughput": "sum throughput",
          "part2_network_lifetime": "network lifetime", "part2_consumption_rate": "consumption rate (J/slot)"}

def part1_drawn(res, stem: str, label: str = "0") -> tuple[list, list]:
    """Mode ``label``'s Part-1 curves for figure ``stem``: ``(raw, drawn)``, each ``[(UAV name, curve)]``.

    ``raw`` holds ``(runs, episodes)`` per UAV (the raw figure's values); ``drawn`` the script's
    transform of their mean over runs, ``(episodes,)`` per UAV.
    """
    col = {"part1_sum_throughput": "throughput", "part1_reward": "reward", "part1_moves": "moves",
           "part1_lifetime": "lifetime", "part1_consumption_rate": "consumption_rate"}[stem]
    values = res.column(col, label)
    mean = values.mean(axis=0)
    if stem == "part1_consumption_rate":
        drop = (res.column("energy_start", label) - res.column("energy_end", label)).mean(axis=0)
        drawn = consumption_per_lifetime(drop, res.column("lifetime", label).mean(axis=0))
    else:
        drawn = TRANSFORMS[stem].function(mean)
    names = [f"UAV {u}" for u in range(values.shape[2])]
    return ([(n, values[:, :, u]) for u, n in enumerate(names)],
            [(n, drawn[:, u]) for u, n in enumerate(names)])


def part2_drawn(res, stem: str, labels, per_episode) -> tuple[list, list]:
    """Modes ``labels``' Part-2 curves for figure ``stem``: ``(raw, drawn)`` keyed by mode label."""
    metric = {"part2_sum_throughput": "throughput", "part2_network_lifetime": "lifetime",
              "part2_consumption_rate": "consumption_rate"}[stem]
    raw = {m: per_episode(res, m, metric) for m in labels}
    if stem == "part2_sum_throughput":
        drawn = modes_throughput_divided({m: v.mean(axis=0) for m, v in raw.items()})
    elif stem == "part2_consumption_rate":
        drawn = {}
        for m in labels:
            drop = (res.column("energy_start", m) - res.column("energy_75", m)).mean(axis=2).mean(axis=0)
            drawn[m] = consumption_per_lifetime(drop, per_episode(res, m, "lifetime").mean(axis=0))
    else:
        drawn = {m: v.mean(axis=0) for m, v in raw.items()}
    return [(m, raw[m]) for m in labels], [(m, drawn[m]) for m in labels]


def write_figures(rep, out) -> list[str]:
    """``STEM_asdrawn.{png,pdf,csv}`` for every Part-1 and Part-2 figure with a transform."""
    from uavsim.paper import paperfigs as pf
    from uavsim.plugin.modenames import legend
    from uavsim.viz.figures import per_episode

    res = rep.results
    files = []
    for stem, t in TRANSFORMS.items():
        if t.function is None:
            continue
        if stem.startswith("part1_"):
            raw, drawn = part1_drawn(res, stem)
        else:
            raw, drawn = part2_drawn(res, stem, list(res.labels), per_episode)
            name = {m: legend(m, res.names.get(m)) for m in res.labels}
            raw = [(name[m], v) for m, v in raw]
            drawn = [(name[m], v) for m, v in drawn]
        files += pf.raw_and_drawn(out, f"{stem}_asdrawn", raw, drawn, f"as drawn: {t.name} ({t.cite})",
                                  ylabel=YLABEL[stem], modes=stem.startswith("part2_"))
    return files


def section_text(stem: str) -> str:
    """The lines under a figure of the report: its as-drawn panel and the transform's citation."""
    t = TRANSFORMS[stem]
    if t.function is None:
        return (f"*As the authors drew it:* no transform — their script draws it as computed "
                f"({t.cite}, in {REPOSITORY}).")
    return "\n".join([
        f"*As the authors drew it* (left: uavsim's curve, the mean over runs; right: the same data through "
        f"their plotting script): **{t.name}** — {t.what} ({t.cite}{'; ' + t.note if t.note else ''}, in "
        f"{REPOSITORY}). Files: "
        f"[{stem}_asdrawn.png]({stem}_asdrawn.png) · [{stem}_asdrawn.pdf]({stem}_asdrawn.pdf) · "
        f"[{stem}_asdrawn.csv]({stem}_asdrawn.csv)", "",
        f"![{stem} as drawn]({stem}_asdrawn.png)"])
