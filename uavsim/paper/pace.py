"""``uavsim reproduce``: the paper's statements on processing time and on independent UAVs, measured under
each rule set of :mod:`uavsim.paper.profiles`, so that the claims table judges them like every other claim.

The paragraph after the Part-1 figures says that "the processing time in this work is not increasing at
the same pace" as a centralised learner's, that "the behavior of one agent does not affect the other
ones", and that "the region size of 4 × 4 in both grid sizes of 32 × 32 and 64 × 64 has the same total
simulation time". Each becomes a sample of one value per repetition (timings) or per run (throughput):

* **pace**: ``ln(t_team(4) / t_team(2)) - ln(t_ind(4) / t_ind(2))``, the growth of the wall time of a
  whole simulation from 2 to 4 UAVs (regions of 3×3 cells) under ``team-q-learning`` less its growth
  under ``q-learning``; the paper says it is positive (the centralised learner's time grows faster);
* **same time 4×4**: ``t(32×32, 64 regions) / t(64×64, 256 regions) - 1`` for the Table's two columns with
  regions of 4×4 cells (125 steps, 5 UAVs, 20 runs × 40 episodes as in the paper's Table); the paper says it
  is 0, judged by TOST against the claim's margin (:data:`uavsim.paper.claims.PAPER_CLAIMS`);
* **independence**: the other UAVs' throughput, as a share of their best-cell bound, after a sensing UAV
  fails (or a UAV joins) at the start of the middle episode, less the same runs without the change
  (:func:`uavsim.paper.scalability.fleet_change_rows`); the paper says it is 0, judged by TOST against
  :data:`uavsim.paper.scalability.NEGLIGIBLE`.

:func:`uavsim.paper.verdicts.tests_for` makes the tests from a :class:`Pace`.

Wall times vary with the host's load by up to 2× within minutes, so every repetition times both sides
back to back (each the least of three simulations), in an order that alternates between repetitions, and each test pairs them by repetition:
a drift of the host's speed then moves both sides of a pair alike. Every scenario runs once untimed
first, so no timing includes compiling or loading a kernel.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from uavsim.api import simulate
from uavsim.paper.bench import column_scenario
from uavsim.paper.profiles import PROFILES
from uavsim.paper.scalability import Schedule, base_scenario, fleet_change_rows
from uavsim.scenario.schema import deep_update, nest

#: scale -> repetitions of every timing (pairs of whole simulations).
REPETITIONS = {"quick": 5, "paper": 10}
#: scale -> (runs, episodes, steps) of the fleet changes (regions of 3×3 cells, 3 UAVs).
FLEET = {"quick": (5, 16, 120), "paper": (10, 40, 300)}
#: The pace's simulations: 1 run × 8 episodes × 600 steps, regions of 3×3 cells (team tables of 2 and 4 UAVs:
#: 3.2 KB and 33 MB); long enough that a simulation's fixed cost does not hide the learner's.
PACE = Schedule(1, 8, 600)
PACE_FLEETS = (2, 4)
#: The Table's two columns with regions of 4×4 cells: (grid, regions, steps), :data:`COLUMN_RUNS` each.
COLUMNS_4X4 = ((32, 64, 125), (64, 256, 125))
COLUMN_RUNS = (20, 40)  # runs x episodes, the paper's Table's
#: A repetition's time of a scenario: the least of this many back-to-back simulations (the least disturbed
#: by other work on the host, as ``timeit`` reports).
BEST_OF = 3


@dataclass
class Pace:
    """What one rule set measured: per repetition (timings) or per run (fleet changes)."""

    profile: str
    growth: dict = field(default_factory=dict)  # learner -> ln(t(4 UAVs) / t(2 UAVs)) per repetition
    seconds: dict = field(default_factory=dict)  # "learner/uavs" or "grid/regions" -> seconds per repetition
    ratio_4x4: np.ndarray = field(default_factory=lambda: np.zeros(0))  # t(32, 64) / t(64, 256) per repetition
    fleet: list = field(default_factory=list)  # uavsim.paper.scalability.fleet_change_rows of q-learning


def profile_sets(profile) -> dict:
    """The nested scenario keys of a rule set for mode 0 (its own keys and mode 0's strategies)."""
    out: dict = {}
    for key, value in {**profile.sets, **profile.per_mode.get("0", {})}.items():
        deep_update(out, nest(key, value))
    return out


def _with(scenario: dict, sets: dict) -> dict:
    import copy

    return deep_update(copy.deepcopy(scenario), copy.deepcopy(sets))


def _timed(scenario: dict, run) -> float:
    best = float("inf")
    for _ in range(BEST_OF):
        t0 = time.perf_counter()
        run(scenario)
        best = min(best, time.perf_counter() - t0)
    return best


def time_alternating(scenarios: dict, repetitions: int, run=simulate) -> dict:
    """Seconds of each named scenario per repetition (the least of :data:`BEST_OF`); each runs once untimed
    first, and the order of the names is reversed in every other repetition. ``run(scenario)`` simulates one."""
    names = list(scenarios)
    for name in names:
        run(scenarios[name])
    seconds = {name: [] for name in names}
    for r in range(repetitions):
        for name in (names if r % 2 == 0 else names[::-1]):
            seconds[name].append(_timed(scenarios[name], run))
    return {name: np.array(v) for name, v in seconds.items()}


def measure(profile, scale: str) -> Pace:
    """The three samples under one rule set."""
    reps = REPETITIONS[scale]
    sets = profile_sets(profile)
    pace = Pace(profile.name)
    runs = {f"{learner}/{n}": _with(base_scenario((3, 3), n, learner, PACE), sets)
            for learner in ("q-learning", "team-q-learning") for n in PACE_FLEETS}
    cols = {f"{g}/{m}": _with(column_scenario(g, m, steps, *COLUMN_RUNS), sets) for g, m, steps in COLUMNS_4X4}
    pace.seconds = time_alternating({**runs, **cols}, reps)
    lo, hi = PACE_FLEETS
    for learner in ("q-learning", "team-q-learning"):
        pace.growth[learner] = np.log(pace.seconds[f"{learner}/{hi}"] / pace.seconds[f"{learner}/{lo}"])
    (g1, m1, _), (g2, m2, _) = COLUMNS_4X4
    pace.ratio_4x4 = pace.seconds[f"{g1}/{m1}"] / pace.seconds[f"{g2}/{m2}"]
    pace.fleet = [r for r in fleet_change_rows(Schedule(*FLEET[scale]), sets=sets) if r["learner"] == "q-learning"]
    return pace


def run(scale: str, stage) -> dict:
    """Every rule set's :class:`Pace`, by profile name."""
    out = {}
    for p in PROFILES:
        with stage(f"processing time and independent UAVs under {p.name}"):
            out[p.name] = measure(p, scale)
    return out
