"""Intervals across topologies: every claim judged again with a fresh topology for each run (``--topologies K``).

Every run of one seed shares that seed's topology (the UAVs' start cells and energies, and PT, PR and
the EC when ``world.nodes = "random"``): the report's intervals are over runs *within one topology*.
With ``uavsim reproduce --topologies K`` the Part-1/Part-2 setting runs once more for each of the seeds
1..K, one run each, so that each run has a topology of its own, and every claim of the claims table is
judged by the same rule (:mod:`uavsim.paper.verdicts`) on those K runs: the interval *across
topologies*, shown beside the one within the topology of seed 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.api import compare
from uavsim.io.atomic import atomic_write
from uavsim.io.csvcells import Writer
from uavsim.paper import verdicts
from uavsim.paper.claims import MODE_CLAIMS
from uavsim.paper.reproduction import MODES
from uavsim.paper.sensitivity import SETTINGS, SYMBOL, Outcome, _observed

#: The smallest K: a Student-t interval needs two runs.
MIN_TOPOLOGIES = 2


@dataclass
class Pooled:
    """Modes 0-4 over several topologies, one run each: the outcomes of the seeds stacked along the runs."""

    parts: list  # one Outcome per seed, each of one run
    seeds: list
    steps: int

    def col(self, mode: str, name: str) -> np.ndarray:
        return np.concatenate([o.col(mode, name) for o in self.parts], axis=0)

    def net(self, mode: str, metric: str) -> np.ndarray:
        return np.concatenate([o.net(mode, metric) for o in self.parts], axis=0)

    def best_array(self, name: str) -> np.ndarray:
        return np.concatenate([o.best_array(name) for o in self.parts], axis=0)


def run(base: dict, k: int) -> Pooled:
    """Modes 0-4 of ``base`` (the Part-1/Part-2 scenario) once for each of the seeds 1..``k``, one run each."""
    if k < MIN_TOPOLOGIES:
        raise ValueError(f"--topologies needs at least {MIN_TOPOLOGIES} topologies, got {k}")
    parts = []
    for seed in range(1, k + 1):
        sess, best = _observed(base, {"seed": seed, "runs": 1})
        res = compare(session=sess, modes=tuple(int(m) for m in MODES), jobs=1)
        parts.append(Outcome(SETTINGS[0], {m: (res, m) for m in MODES}, best, sess.scenario.steps))
    return Pooled(parts, list(range(1, k + 1)), parts[0].steps)


@dataclass
class Across:
    """Every claim within the topology of seed 1 (the report's runs) and across ``k`` topologies."""

    within: dict  # claim key -> Judgement on the report's runs (seed 1)
    across: dict  # claim key -> Judgement on one run of each of seeds 1..k
    runs: int  # the report's runs within one topology
    k: int

    def judgements(self) -> list:
        return list(self.within.values()) + list(self.across.values())

    def write_csv(self, path) -> None:
        """``topologies_verdicts.csv``: every test's per-run values, as the other ``*_verdicts.csv`` files."""
        def write(fh):
            w = Writer(fh)
            w.writerow(verdicts.COLUMNS)
            w.writerows(verdicts.rows(self.judgements()))

        atomic_write(path, write)

    def section(self) -> str:
        """The report's section (markdown)."""
        within, across = f"within one topology (seed 1, {self.runs} runs)", \
            f"across {self.k} topologies (seeds 1–{self.k}, one run each)"
        lines = ["## Within one topology and across topologies", "",
                 "Every run of one seed shares its topology (the UAVs' start cells and energies), so the intervals "
                 "above are over runs within one topology. Here the Part-1/Part-2 setting (the paper's text) ran once "
                 f"more for each of the seeds 1–{self.k}, one run each, each with a topology of its own, and every "
                 "claim is judged by the same rule on those runs. A claim that holds within one topology and not "
                 "across them depends on the topology drawn. Every test's per-run values: "
                 "[topologies_verdicts.csv](topologies_verdicts.csv).", "",
                 f"| claim | {within} | {across} |", "|---|---|---|"]
        for key in self.within:
            cells = [f"{SYMBOL[j.verdict]} {j.verdict}" + (f" ({j.short()})" if j.tests else f" ({j.reason})")
                     for j in (self.within[key], self.across[key])]
            lines.append(f"| `{key}` | " + " | ".join(cells) + " |")
        lines.append("")
        return "\n".join(lines)


def judge(default: Outcome, pooled: Pooled, runs: int) -> Across:
    """Every claim of the claims table judged on the runs of modes 0-4, on the report's runs (``default``) and
    on ``pooled``."""
    keys = [c.key for c in MODE_CLAIMS]  # the timings and fleet changes have no topology of their own
    return Across({k: verdicts.judge(k, default, "within one topology") for k in keys},
                  {k: verdicts.judge(k, pooled, f"across {len(pooled.seeds)} topologies") for k in keys},
                  runs, len(pooled.seeds))
