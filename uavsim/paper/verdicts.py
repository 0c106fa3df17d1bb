"""One statistical rule for every verdict of ``uavsim reproduce`` on the paper's orderings and trends.

A claim of the paper is one or more *tests*, each a sample of one value per run:

* ``trend``: last-k minus first-k episodes of a per-run curve (k = 3 of 40), paired by run;
* ``order``: one mode (or UAV) minus another, paired by run (the same seed and run index);
* ``null``: a difference the paper says is absent;
* ``level``: a level the paper states with a number (``around 2000``: within ±25%; ``less than 500``).

The rule (Student-t 95% interval of the mean over runs, ``[m - h, m + h]``):

* ``trend``/``order`` in the paper's direction ``d`` (+1 or -1): **agrees** when the interval lies on
  the paper's side of 0, **disagrees** when it lies on the other side, **within noise** otherwise;
* ``null``: **agrees** when the interval contains 0, **disagrees** when it does not;
* ``level`` with the paper's range ``[low, high]``: **agrees** when the interval lies inside it,
  **disagrees** when it lies wholly outside, **within noise** otherwise.

A claim agrees when all its tests agree, disagrees when any test disagrees, and is within noise
otherwise. Every test's per-run values go to a CSV (:func:`rows`) from which anyone can recompute
the verdict: ``claim, figure, profile, test, kind, direction, low, high, run, value, mean, half,
test_verdict, claim_verdict``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.io.atomic import atomic_write
from uavsim.io.csvcells import Writer
from uavsim.paper.stats import ci, f, window

AGREES, NOISE, DISAGREES = "agrees", "within noise", "disagrees"
COLUMNS = ("claim", "figure", "profile", "test", "kind", "direction", "low", "high", "run", "value", "mean", "half",
           "test_verdict", "claim_verdict")
K = 3  # episodes at each end of a trend
MODES = ("0", "1", "2", "3", "4")


@dataclass(frozen=True)
class Test:
    name: str
    kind: str  # trend, order, null, level
    values: np.ndarray  # one per run
    direction: int = 0  # +1 / -1 for trend and order
    low: float = -np.inf  # level: the paper's range
    high: float = np.inf

    def verdict(self) -> tuple[str, float, float]:
        return rule(self.values, self.kind, self.direction, self.low, self.high)


def rule(values, kind: str, direction: int = 0, low: float = -np.inf, high: float = np.inf) -> tuple[str, float, float]:
    """The verdict of one test from its per-run ``values``: ``(verdict, mean, half-width)``."""
    m, h = ci(values)
    lo, hi = m - h, m + h
    if kind == "level":
        if low <= lo and hi <= high:
            return AGREES, m, h
        return (DISAGREES if hi < low or lo > high else NOISE), m, h
    above, below = lo > 0, hi < 0
    if kind == "null":
        return (DISAGREES if above or below else AGREES), m, h
    if (above and direction > 0) or (below and direction < 0):
        return AGREES, m, h
    return (DISAGREES if above or below else NOISE), m, h


def combine(verdicts) -> str:
    verdicts = list(verdicts)
    if all(v == AGREES for v in verdicts):
        return AGREES
    return DISAGREES if DISAGREES in verdicts else NOISE


# ----------------------------------------------------------------------------- the per-run samples

def trend(v: np.ndarray) -> np.ndarray:
    """Last-k minus first-k episodes of ``v`` ``(runs, episodes)``, per run."""
    k = window(v.shape[1], K)
    return v[:, -k:].mean(axis=1) - v[:, :k].mean(axis=1)


def relay(o) -> np.ndarray:
    """The relay UAV of mode 0 in every run."""
    return np.argmax(o.col("0", "role")[:, 0, :] == "relay", axis=1)


def _uav_mean(o, name: str) -> np.ndarray:
    return o.col("0", name).mean(axis=2)


def _tail(o, metric: str) -> dict:
    w = min(10, o.net("0", metric).shape[1])
    return {m: o.net(m, metric)[:, -w:].mean(axis=1) for m in MODES}


def _whole(o, metric: str) -> dict:
    return {m: o.net(m, metric).mean(axis=1) for m in MODES}


def _orders(per_run: dict, high, low, what: str) -> list[Test]:
    """``mode a > mode b`` for every a in ``high`` and b in ``low``, paired by run."""
    return [Test(f"{what}: mode {a} − mode {b}", "order", per_run[a] - per_run[b], +1) for a in high for b in low]


def _relay_vs_others(o, name: str, direction: int) -> list[Test]:
    v = o.col("0", name).mean(axis=1)  # (runs, uavs): mean over episodes
    r = relay(o)
    runs = np.arange(v.shape[0])
    out = []
    for u in range(v.shape[1]):
        others = r != u
        if others.all():
            out.append(Test(f"{name}: relay − UAV {u}", "order", v[runs, r] - v[:, u], direction))
    return out


def _per_uav(o, name: str, direction: int) -> list[Test]:
    """The trend of every UAV: the paper's Part-1 figures draw one curve per UAV and speak of "the UAVs"."""
    v = o.col("0", name)
    return [Test(f"{name} of UAV {u}, last 3 − first 3 episodes", "trend", trend(v[:, :, u]), direction)
            for u in range(v.shape[2])]


def norm_throughput(o) -> np.ndarray:
    thr = o.col("0", "throughput").sum(axis=2)
    return thr / (o.steps * o.best_array("best_rate").sum(axis=2))


def tests_for(key: str, o) -> list[Test]:
    """The tests of claim ``key`` on outcome ``o`` (modes 0-4 of one profile or setting)."""
    if key == "part1_throughput_rises":
        return [Test("normalised sum throughput, last 3 − first 3 episodes", "trend", trend(norm_throughput(o)), +1)]
    if key == "part1_reward_rises":
        return _per_uav(o, "reward", +1)
    if key == "part1_reward_alike":
        v = o.col("0", "reward")
        return [Test(f"reward of UAV {u}, last 3 − first 3 episodes", "trend", trend(v[:, :, u]), +1)
                for u in range(v.shape[2])]
    if key == "part1_fewer_moves":
        return _per_uav(o, "moves", -1)
    if key == "part1_moves_2000_500":
        v = _uav_mean(o, "moves")
        k = window(v.shape[1], K)
        return [Test("moves per UAV, first 3 episodes, around 2000 (±25%)", "level", v[:, :k].mean(axis=1),
                     low=1500.0, high=2500.0),
                Test("moves per UAV, last 3 episodes, less than 500", "level", v[:, -k:].mean(axis=1),
                     low=-np.inf, high=500.0)]
    if key == "part1_lifetime_rises":
        return _per_uav(o, "lifetime", +1)
    if key == "part1_relay_longest_life":
        return _relay_vs_others(o, "lifetime", +1)
    if key == "part1_relay_least_consumption":
        return _relay_vs_others(o, "consumption_rate", -1)
    if key == "part2_modes01_top":
        return _orders(_tail(o, "throughput"), "01", "234", "sum throughput, last 10 episodes")
    if key == "part2_mode1_as_mode0":
        t = _tail(o, "throughput")
        return [Test("sum throughput, last 10 episodes: mode 1 − mode 0", "null", t["1"] - t["0"])]
    if key == "part2_modes23_lower":
        return _orders(_tail(o, "throughput"), "01", "23", "sum throughput, last 10 episodes")
    if key == "part2_mode4_worst":
        return _orders(_tail(o, "throughput"), "0123", "4", "sum throughput, last 10 episodes")
    if key == "part2_mode0_longest_life":
        return _orders(_whole(o, "lifetime"), "0", "1234", "network lifetime, all episodes")
    if key == "part2_modes03_live_longer":
        return _orders(_whole(o, "lifetime"), "03", "124", "network lifetime, all episodes")
    if key == "part2_regions_affect_life":
        lv = _whole(o, "lifetime")
        return [Test("network lifetime: mode 0 (chosen regions) − mode 3 (random)", "order", lv["0"] - lv["3"], +1),
                Test("network lifetime: mode 1 (chosen regions) − mode 2 (random)", "order", lv["1"] - lv["2"], +1)]
    if key == "part2_consumption_order":
        cv = _whole(o, "consumption_rate")
        order = ("0", "3", "1", "2", "4")
        return [Test(f"consumption rate: mode {b} − mode {a}", "order", cv[b] - cv[a], +1)
                for a, b in zip(order, order[1:])]
    if key == "beyond_greedy_at_best_cell":
        share = o.best_array("reached").mean(axis=2)
        return [Test("share of UAVs whose greedy policy reaches the best cell, last episode, = 100%", "level",
                     share[:, -1], low=1.0, high=1.0)]
    if key == "beyond_gap_shrinks":
        return [Test("throughput gap to the best cells (mean over UAVs), last 3 − first 3 episodes", "trend",
                     trend(o.best_array("gap").mean(axis=2)), -1)]
    raise KeyError(key)


#: The figure each claim is about (its verdict CSV is written beside it).
FIGURE = {
    "part1_throughput_rises": "part1_sum_throughput", "part1_reward_rises": "part1_reward",
    "part1_reward_alike": "part1_reward", "part1_fewer_moves": "part1_moves", "part1_moves_2000_500": "part1_moves",
    "part1_lifetime_rises": "part1_lifetime", "part1_relay_longest_life": "part1_lifetime",
    "part1_relay_least_consumption": "part1_consumption_rate", "part2_modes01_top": "part2_sum_throughput",
    "part2_mode1_as_mode0": "part2_sum_throughput", "part2_modes23_lower": "part2_sum_throughput",
    "part2_mode4_worst": "part2_sum_throughput", "part2_mode0_longest_life": "part2_network_lifetime",
    "part2_modes03_live_longer": "part2_network_lifetime", "part2_regions_affect_life": "part2_network_lifetime",
    "part2_consumption_order": "part2_consumption_rate", "beyond_greedy_at_best_cell": "beyond_best_cell_share",
    "beyond_gap_shrinks": "beyond_best_cell_gap",
}
KEYS = tuple(FIGURE)


@dataclass(frozen=True)
class Judgement:
    key: str
    profile: str
    tests: tuple  # ((Test, verdict, mean, half), ...)
    verdict: str

    def text(self, digits: int = 3) -> str:
        """The tests' means and 95% half-widths, in one line."""
        return "; ".join(f"{t.name}: {f(m, digits)} ± {_half(m, h)} ({v})" for t, v, m, h in self.tests)

    def short(self) -> str:
        """The worst test's numbers (the one that decides the verdict)."""
        order = {DISAGREES: 0, NOISE: 1, AGREES: 2}
        t, v, m, h = min(self.tests, key=lambda x: order[x[1]])
        return f"{t.name}: {f(m)} ± {_half(m, h)}"


def _half(m: float, h: float) -> str:
    # Equal values in every run give a half-width of rounding size: print it as 0.
    return "0" if h <= 1e-9 * max(abs(m), 1e-300) else f(h, 2)


def judge(key: str, o, profile: str) -> Judgement:
    tests = tuple((t, *t.verdict()) for t in tests_for(key, o))
    return Judgement(key, profile, tests, combine(v for _, v, _, _ in tests))


def rows(judgements) -> list[tuple]:
    out = []
    for j in judgements:
        for t, v, m, h in j.tests:
            for run, x in enumerate(np.asarray(t.values, dtype=float)):
                out.append((j.key, FIGURE[j.key], j.profile, t.name, t.kind, t.direction, repr(float(t.low)),
                            repr(float(t.high)), run, repr(float(x)), repr(float(m)), repr(float(h)), v, j.verdict))
    return out


def write_csv(path, judgements) -> None:
    def write(fh):
        w = Writer(fh)
        w.writerow(COLUMNS)
        w.writerows(rows(judgements))

    atomic_write(path, write)
