"""One verdict rule with six outcomes for every claim of ``uavsim reproduce`` on the paper's results.

A claim of the paper (:data:`uavsim.paper.claims.PAPER_CLAIMS`) is one or more *tests*, each a sample
of one value per run:

* ``trend``: the learning after episode 1 — the last k minus episodes 2..k+1 of a per-run curve
  (k = 3 of 40), paired by run. Episode 1 is reported apart (episodes 2..k+1 minus episode 1), with
  the per-run least-squares slope over episodes 2..E, so a one-episode transient is not read as
  learning;
* ``order``: one mode (or UAV) minus another, paired by run (the same seed and run index);
* ``null``: a difference the paper says is absent, with the margin the claims table declares;
* ``level``: a level the paper states with a number (``= 100%``).

The rule (Student-t interval of the mean over runs; 95% ``[m - h, m + h]``):

* **untestable** first, with its reason: the claim has no test in any run of modes 0-4, or both
  sides of a difference have zero variance and the same value (a saturated metric), or, for a
  trend or an ordering, the two sides are equal in every run. No verdict reads "within noise" on a
  difference whose two sides have zero variance;
* ``trend``/``order`` in the paper's direction ``d`` (+1 or -1): **agrees** (the claim holds) when the
  interval lies on the paper's side of 0, **disagrees** (contradicted) when it lies on the other side,
  **within noise** otherwise;
* ``null`` with margin δ: **equivalent** (within ±δ) when the two one-sided tests at 5% both reject,
  i.e. the 90% interval lies inside ``(-δ, δ)`` (TOST); **disagrees** when the 95% interval lies
  wholly outside ``[-δ, δ]``; **within noise** otherwise;
* ``level`` with the paper's range ``[low, high]``: **agrees** when the interval lies inside it,
  **disagrees** when it lies wholly outside, **within noise** otherwise.

A claim disagrees when any test disagrees, is within noise when any other is, untestable when any
other is, and otherwise agrees (equivalent when all its tests are). A claim whose number was made by
the authors' plotting script (:mod:`uavsim.paper.asdrawn`) is **drawn by the authors' plotting
script**, with the transform named; its tests are then what the raw data can say (does the curve
fall at all, and does it after episode 1) and keep their own verdicts. Every test's per-run values
go to a CSV (:func:`rows`) from which anyone can recompute the verdict: ``claim, figure, profile,
test, kind, direction, low, high, run, value, mean, half, test_verdict, claim_verdict, margin,
episode1, slope, reason``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.io.atomic import atomic_write
from uavsim.io.csvcells import Writer
from uavsim.paper.claims import CLAIM, PAPER_CLAIMS
from uavsim.paper.stats import ci, f, window

AGREES, NOISE, DISAGREES = "agrees", "within noise", "disagrees"
EQUIVALENT, UNTESTABLE, DRAWN = "equivalent", "untestable", "drawn by the authors' plotting script"
OUTCOMES = (AGREES, DISAGREES, NOISE, EQUIVALENT, UNTESTABLE, DRAWN)
#: The outcomes under which the paper's claim holds.
HOLDS = (AGREES, EQUIVALENT)
COLUMNS = ("claim", "figure", "profile", "test", "kind", "direction", "low", "high", "run", "value", "mean", "half",
           "test_verdict", "claim_verdict", "margin", "episode1", "slope", "reason")
K = 3  # episodes at each end of a trend
MODES = ("0", "1", "2", "3", "4")


def _flat(v) -> bool:
    v = np.asarray(v, dtype=float)
    return bool(np.ptp(v) <= 1e-12 * max(float(np.abs(v).max()), 1e-300)) if v.size else True


@dataclass(frozen=True)
class Test:
    name: str
    kind: str  # trend, order, null, level
    values: np.ndarray  # one per run
    direction: int = 0  # +1 / -1 for trend and order
    low: float = -np.inf  # level: the paper's range
    high: float = np.inf
    margin: float | None = None  # null: the equivalence margin (absolute)
    a: np.ndarray | None = None  # the two sides of the difference, per run (values = b - a or a - b)
    b: np.ndarray | None = None
    episode1: np.ndarray | None = None  # trend: episodes 2..k+1 minus episode 1, per run
    slope: np.ndarray | None = None  # trend: least-squares slope over episodes 2..E, per run
    untestable: str = ""  # a reason known when the test is built

    def reason(self) -> str:
        """Why this test cannot be decided ("" when it can)."""
        if self.untestable:
            return self.untestable
        if self.a is not None and self.b is not None and _flat(self.a) and _flat(self.b):
            if np.allclose(self.a, self.b, rtol=1e-12, atol=0.0):
                return (f"both sides are {f(float(np.mean(self.a)))} in every run: zero variance, a saturated "
                        "metric, nothing to test")
        if self.kind in ("trend", "order") and not np.any(np.asarray(self.values, dtype=float)):
            return "the two sides are equal in every run: the data cannot order them"
        if self.kind == "null" and self.margin == 0:
            return "the margin is 0: the reference side's mean is 0"
        return ""

    def verdict(self) -> tuple[str, float, float]:
        m, h = ci(self.values)
        if self.reason():
            return UNTESTABLE, m, h
        return rule(self.values, self.kind, self.direction, self.low, self.high, self.margin)


def rule(values, kind: str, direction: int = 0, low: float = -np.inf, high: float = np.inf,
         margin: float | None = None) -> tuple[str, float, float]:
    """The verdict of one test from its per-run ``values``: ``(verdict, mean, 95% half-width)``.

    ``null`` needs ``margin`` (> 0, absolute): a claim of no effect is judged by TOST against it.
    """
    m, h = ci(values)
    lo, hi = m - h, m + h
    if kind == "level":
        if low <= lo and hi <= high:
            return AGREES, m, h
        return (DISAGREES if hi < low or lo > high else NOISE), m, h
    if kind == "null":
        if margin is None or not margin > 0:
            raise ValueError("a claim of no effect needs its equivalence margin (the claims table's margin)")
        _, h90 = ci(values, 0.90)
        if -margin < m - h90 and m + h90 < margin:
            return EQUIVALENT, m, h
        return (DISAGREES if lo > margin or hi < -margin else NOISE), m, h
    above, below = lo > 0, hi < 0
    if (above and direction > 0) or (below and direction < 0):
        return AGREES, m, h
    return (DISAGREES if above or below else NOISE), m, h


def combine(verdicts) -> str:
    verdicts = list(verdicts)
    for v in (DISAGREES, NOISE, UNTESTABLE):
        if v in verdicts:
            return v
    return EQUIVALENT if verdicts and all(v == EQUIVALENT for v in verdicts) else AGREES


# ----------------------------------------------------------------------------- the per-run samples

def _slopes(v: np.ndarray) -> np.ndarray:
    """Least-squares slope of every row of ``v`` ``(runs, n)`` against 0..n-1 (per episode)."""
    x = np.arange(v.shape[1], dtype=float)
    x -= x.mean()
    return (v - v.mean(axis=1, keepdims=True)) @ x / (x @ x)


def trend_test(what: str, v: np.ndarray, direction: int) -> Test:
    """The learning after episode 1 of ``v`` ``(runs, episodes)``: last k − episodes 2..k+1, paired by run."""
    v = np.asarray(v, dtype=float)
    E = v.shape[1]
    if E < 3:
        return Test(f"{what}, after episode 1", "trend", np.zeros(v.shape[0]), direction,
                    untestable=f"{E} episode(s): nothing after episode 1 to compare")
    after = v[:, 1:]
    k = window(E - 1, K)
    first, last = after[:, :k].mean(axis=1), after[:, -k:].mean(axis=1)
    span = "episode 2" if k == 1 else f"episodes 2–{k + 1}"
    return Test(f"{what}, last {k} − {span}", "trend", last - first, direction, a=first, b=last,
                episode1=first - v[:, 0], slope=_slopes(after))


def fall_test(what: str, v: np.ndarray, direction: int) -> Test:
    """Whether a curve moves at all: the last k episodes minus episode 1, paired by run."""
    v = np.asarray(v, dtype=float)
    k = window(v.shape[1], K)
    last = v[:, -k:].mean(axis=1)
    return Test(f"{what}, last {k} − episode 1 ({'rises' if direction > 0 else 'falls'} at all)", "trend",
                last - v[:, 0], direction, a=v[:, 0], b=last)


def trend(v: np.ndarray) -> np.ndarray:
    """The learning after episode 1 of ``v`` ``(runs, episodes)``, per run (:func:`trend_test`)."""
    return trend_test("", v, +1).values


def order_test(name: str, a: np.ndarray, b: np.ndarray, direction: int = +1) -> Test:
    """``a - b`` paired by run; the paper says it is on the side of ``direction``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return Test(name, "order", a - b, direction, a=a, b=b)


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
    return [order_test(f"{what}: mode {a} − mode {b}", per_run[a], per_run[b]) for a in high for b in low]


def _relay_vs_others(o, name: str, direction: int) -> list[Test]:
    v = o.col("0", name).mean(axis=1)  # (runs, uavs): mean over episodes
    r = relay(o)
    runs = np.arange(v.shape[0])
    out = []
    for u in range(v.shape[1]):
        others = r != u
        if others.all():
            out.append(order_test(f"{name}: relay − UAV {u}", v[runs, r], v[:, u], direction))
    return out


def _per_uav(o, name: str, direction: int) -> list[Test]:
    """The trend of every UAV: the paper's Part-1 figures draw one curve per UAV and speak of "the UAVs"."""
    v = o.col("0", name)
    return [trend_test(f"{name} of UAV {u}", v[:, :, u], direction) for u in range(v.shape[2])]


def _raw_fall(o, name: str, direction: int) -> list[Test]:
    """What a raw per-UAV curve can say under a drawn figure: does it move at all, and after episode 1."""
    v = o.col("0", name)
    out = []
    for u in range(v.shape[2]):
        out += [fall_test(f"{name} of UAV {u}", v[:, :, u], direction),
                trend_test(f"{name} of UAV {u}", v[:, :, u], direction)]
    return out


def norm_throughput(o) -> np.ndarray:
    thr = o.col("0", "throughput").sum(axis=2)
    return thr / (o.steps * o.best_array("best_rate").sum(axis=2))


def pace_tests(key: str, pace) -> list[Test]:
    """The tests of a claim measured on a :class:`uavsim.paper.pace.Pace` (one rule set's timings and fleet
    changes)."""
    from uavsim.paper.pace import COLUMNS_4X4, PACE_FLEETS

    c = CLAIM[key]
    if key == "part1_processing_pace":
        return [order_test(f"ln growth of the wall time from {PACE_FLEETS[0]} to {PACE_FLEETS[1]} UAVs: "
                           "team-q-learning − q-learning", pace.growth["team-q-learning"], pace.growth["q-learning"])]
    if key == "part1_same_time_4x4":
        (g1, m1, _), (g2, m2, _) = COLUMNS_4X4
        return [Test(f"wall time {g1}×{g1} with {m1} regions ÷ {g2}×{g2} with {m2} regions − 1 (margin "
                     f"±{100 * c.margin:g}%)", "null", pace.ratio_4x4 - 1.0, margin=c.margin,
                     a=pace.seconds[f"{g2}/{m2}"], b=pace.seconds[f"{g1}/{m1}"])]
    if key == "part1_agents_independent":
        return [Test(f"{r['event']}: the other UAVs' share of their best-cell bound after it − without it (margin "
                     f"±{100 * c.margin:g} points)", "null", r["after"] - r["baseline_after"], margin=c.margin,
                     a=r["baseline_after"], b=r["after"]) for r in pace.fleet]
    raise KeyError(key)


def tests_for(key: str, o, pace=None) -> list[Test]:
    """The tests of claim ``key`` on outcome ``o`` (modes 0-4 of one profile or setting), or, for a claim
    measured on timings and fleet changes (``on="pace"``), on ``pace`` (:class:`uavsim.paper.pace.Pace`)."""
    if CLAIM[key].on == "pace":
        if pace is None:
            raise ValueError(f"claim {key} is judged on uavsim.paper.pace's measurements: pass pace=")
        return pace_tests(key, pace)
    if key == "part1_throughput_rises":
        return [trend_test("normalised sum throughput", norm_throughput(o), +1)]
    if key == "part1_normalised_rate":
        return _raw_fall(o, "throughput", +1)
    if key in ("part1_reward_rises", "part1_reward_alike"):
        return _per_uav(o, "reward", +1)
    if key == "part1_fewer_moves":
        return _per_uav(o, "moves", -1)
    if key == "part1_moves_2000_500":
        return _raw_fall(o, "moves", -1)
    if key == "part1_lifetime_rises":
        return _per_uav(o, "lifetime", +1)
    if key == "part1_relay_longest_life":
        return _relay_vs_others(o, "lifetime", +1)
    if key == "part1_relay_least_consumption":
        return _relay_vs_others(o, "consumption_rate", -1)
    if key == "part1_converging_time":
        return []
    if key == "part2_modes01_top":
        return _orders(_tail(o, "throughput"), "01", "234", "sum throughput, last 10 episodes")
    if key == "part2_mode1_as_mode0":
        t = _tail(o, "throughput")
        margin = CLAIM[key].margin * abs(float(t["0"].mean()))
        return [Test(f"sum throughput, last 10 episodes: mode 1 − mode 0 (margin ±{100 * CLAIM[key].margin:g}% of "
                     "mode 0)", "null", t["1"] - t["0"], margin=margin, a=t["0"], b=t["1"])]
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
        return [order_test("network lifetime: mode 0 (chosen regions) − mode 3 (random)", lv["0"], lv["3"]),
                order_test("network lifetime: mode 1 (chosen regions) − mode 2 (random)", lv["1"], lv["2"])]
    if key == "part2_decisions_lifetime":
        lv, tv = _whole(o, "lifetime"), _tail(o, "throughput")
        out = []
        for m in "123":
            with np.errstate(invalid="ignore", divide="ignore"):
                life = np.abs(lv["0"] - lv[m]) / lv["0"]
                thr = np.abs(tv["0"] - tv[m]) / tv["0"]
            out.append(order_test(f"mode 0 against mode {m}: size of the lifetime change − size of the throughput "
                                  "change (shares of mode 0)", np.nan_to_num(life), np.nan_to_num(thr)))
        return out
    if key == "part2_consumption_order":
        cv = _whole(o, "consumption_rate")
        order = ("0", "3", "1", "2", "4")
        return [order_test(f"consumption rate: mode {b} − mode {a}", cv[b], cv[a]) for a, b in zip(order, order[1:])]
    if key == "beyond_greedy_at_best_cell":
        share = o.best_array("reached").mean(axis=2)
        return [Test("share of UAVs whose greedy policy reaches the best cell, last episode, = 100%", "level",
                     share[:, -1], low=1.0, high=1.0)]
    if key == "beyond_gap_shrinks":
        return [trend_test("throughput gap to the best cells (mean over UAVs)", o.best_array("gap").mean(axis=2), -1)]
    raise KeyError(key)


#: The figure each claim is about (its verdict CSV is written beside it).
FIGURE = {c.key: c.figure for c in PAPER_CLAIMS}
KEYS = tuple(FIGURE)
ORDER = {DISAGREES: 0, NOISE: 1, UNTESTABLE: 2, EQUIVALENT: 3, AGREES: 4}


@dataclass(frozen=True)
class Judgement:
    key: str
    profile: str
    tests: tuple  # ((Test, verdict, mean, half), ...)
    verdict: str
    raw: str = ""  # a drawn claim: the combined verdict of its raw tests
    reason: str = ""  # untestable: why; drawn: the transform and where it is

    def text(self, digits: int = 3) -> str:
        """The tests' means and 95% half-widths, in one line (a trend with its episode 1 and slope)."""
        parts = [self.reason] if self.reason else []
        for t, v, m, h in self.tests:
            s = f"{t.name}: {f(m, digits)} ± {_half(m, h)} ({v}{': ' + t.reason() if v == UNTESTABLE else ''})"
            if t.episode1 is not None:
                e1, he1 = ci(t.episode1)
                sl, hs = ci(t.slope)
                s += (f" [from episode 1: {f(e1, digits)} ± {_half(e1, he1)}; slope after episode 1: "
                      f"{f(sl, digits)} ± {_half(sl, hs)} per episode]")
            parts.append(s)
        return "; ".join(parts)

    def short(self) -> str:
        """The deciding test's numbers (a drawn claim: the transform, and its raw tests' verdict)."""
        if not self.tests:
            return self.reason
        t, v, m, h = min(self.tests, key=lambda x: ORDER[x[1]])
        why = f" ({t.reason()})" if v == UNTESTABLE else ""
        worst = f"{t.name}: {f(m)} ± {_half(m, h)}{why}"
        return f"{self.reason}; raw data {self.raw}: {worst}" if self.verdict == DRAWN else worst


def _half(m: float, h: float) -> str:
    # Equal values in every run give a half-width of rounding size: print it as 0.
    return "0" if h <= 1e-9 * max(abs(m), 1e-300) else f(h, 2)


def judge(key: str, o, profile: str, pace=None) -> Judgement:
    """Claim ``key`` on outcome ``o`` (and ``pace``, for a claim measured there) under ``profile``."""
    c = CLAIM[key]
    if c.untestable:
        return Judgement(key, profile, (), UNTESTABLE, reason=c.untestable)
    tests = tuple((t, *t.verdict()) for t in tests_for(key, o, pace))
    raw = combine(v for _, v, _, _ in tests)
    if c.drawn:
        from uavsim.paper.asdrawn import TRANSFORMS

        t = TRANSFORMS[c.drawn]
        return Judgement(key, profile, tests, DRAWN, raw, f"transform: {t.name} ({t.cite})")
    return Judgement(key, profile, tests, raw)


def _num(v) -> str:
    return "" if v is None else repr(float(v))


def rows(judgements) -> list[tuple]:
    out = []
    for j in judgements:
        if not j.tests:  # an untestable claim: one row that says why
            out.append((j.key, FIGURE[j.key], j.profile, "", "", 0, "", "", "", "", "", "", UNTESTABLE, j.verdict,
                        "", "", "", j.reason))
        for t, v, m, h in j.tests:
            why = t.reason() if v == UNTESTABLE else j.reason if j.verdict == DRAWN else ""
            for run, x in enumerate(np.asarray(t.values, dtype=float)):
                out.append((j.key, FIGURE[j.key], j.profile, t.name, t.kind, t.direction, repr(float(t.low)),
                            repr(float(t.high)), run, repr(float(x)), repr(float(m)), repr(float(h)), v, j.verdict,
                            _num(t.margin), _num(None if t.episode1 is None else t.episode1[run]),
                            _num(None if t.slope is None else t.slope[run]), why))
    return out


def write_csv(path, judgements) -> None:
    def write(fh):
        w = Writer(fh)
        w.writerow(COLUMNS)
        w.writerows(rows(judgements))

    atomic_write(path, write)
