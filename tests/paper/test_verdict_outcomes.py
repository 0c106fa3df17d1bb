"""The six outcomes of the verdict rule (uavsim.paper.verdicts), by hand, and the authors' plotting transforms.

TOST is checked against SciPy's one-sided t-tests; every other value is worked out in the comments.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
from scipy import stats

from uavsim.paper import asdrawn, verdicts
from uavsim.paper.claims import CLAIM, PAPER_CLAIMS
from uavsim.paper.verdicts import (AGREES, DISAGREES, DRAWN, EQUIVALENT, NOISE, UNTESTABLE, combine, judge,
                                   order_test, rule, trend_test)
from uavsim.paper.verdicts import Test as Sample  # not a pytest class


def tost_by_scipy(x, margin) -> bool:
    """Equivalence at 5%: both one-sided tests reject (H0: mean <= -margin, and H0: mean >= +margin)."""
    lower = stats.ttest_1samp(x, -margin, alternative="greater").pvalue
    upper = stats.ttest_1samp(x, margin, alternative="less").pvalue
    return lower < 0.05 and upper < 0.05


def test_tost_equivalent_against_scipy():
    # mean 0.06, sd 0.1: 90% half = t(0.95, 4) * 0.1 / sqrt(5) = 2.1318 * 0.04472 = 0.0953: [-0.035, 0.155] inside ±1.
    x = [0.16, -0.04, 0.16, -0.04, 0.06]
    assert np.isclose(np.std(x, ddof=1), 0.1)
    assert tost_by_scipy(x, 1.0)
    assert rule(x, "null", margin=1.0)[0] == EQUIVALENT
    # the same sample against a margin of 0.1 is neither equivalent (0.155 > 0.1) nor beyond it: within noise
    assert not tost_by_scipy(x, 0.1)
    assert rule(x, "null", margin=0.1)[0] == NOISE


def test_tost_boundary_follows_scipy_on_random_samples():
    rng = np.random.default_rng(7)
    for _ in range(200):
        x = rng.normal(rng.uniform(-1.5, 1.5), rng.uniform(0.1, 1.0), size=rng.integers(3, 12))
        margin = rng.uniform(0.2, 2.0)
        v = rule(x, "null", margin=margin)[0]
        assert (v == EQUIVALENT) == tost_by_scipy(x, margin), (x, margin)


def test_null_disagrees_only_beyond_the_margin():
    # [1, 1.1, 0.9]: 95% interval [0.75, 1.25] (half 4.303 * 0.1 / sqrt 3 = 0.248)
    assert rule([1.0, 1.1, 0.9], "null", margin=0.5)[0] == DISAGREES  # wholly above +0.5
    assert rule([1.0, 1.1, 0.9], "null", margin=1.0)[0] == NOISE  # straddles +1
    assert rule([1.0, 1.1, 0.9], "null", margin=2.0)[0] == EQUIVALENT  # 90% half 0.169: [0.83, 1.17] inside ±2
    with pytest.raises(ValueError, match="margin"):
        rule([1.0, 2.0], "null")


def test_zero_variance_on_both_sides_is_untestable_never_within_noise():
    six = np.full(5, 6000.0)
    t = order_test("network lifetime: mode 0 − mode 1", six, six.copy())
    v, m, h = t.verdict()
    assert v == UNTESTABLE and m == 0 and h == 0
    assert "zero variance" in t.reason() and "6,000" in t.reason()
    # a constant, non-zero difference of two constant sides is a fact, not noise
    assert order_test("a − b", six + 5, six).verdict()[0] == AGREES
    assert order_test("a − b", six + 5, six, -1).verdict()[0] == DISAGREES
    # two varying sides equal in every run cannot be ordered
    a = np.array([1.0, 2.0, 3.0])
    t = order_test("a − b", a, a.copy())
    assert t.verdict()[0] == UNTESTABLE and "equal in every run" in t.reason()
    # ... but equal sides are exactly equivalent for a claim of no effect
    assert Sample("b − a", "null", a - a, margin=0.1, a=a, b=a.copy()).verdict()[0] == EQUIVALENT
    # a margin of 0 (the reference mean is 0) cannot be tested against
    assert Sample("b − a", "null", np.array([0.1, -0.1]), margin=0.0).verdict()[0] == UNTESTABLE


def test_the_trend_reports_episode_1_apart():
    # Two runs, 6 episodes: all the change is in episode 1 (10 -> 4), then flat with noise.
    v = np.array([[10.0, 4.0, 4.0, 5.0, 4.0, 4.0],
                  [10.0, 4.0, 5.0, 4.0, 4.0, 5.0]])
    t = trend_test("moves of UAV 0", v, -1)
    # after episode 1: k = window(5, 3) = 2; last 2 (4.0, 4.5) minus episodes 2-3 (4.0, 4.5) = (0, 0)
    assert t.name == "moves of UAV 0, last 2 − episodes 2–3"
    np.testing.assert_allclose(t.values, [0.0, 0.0])
    assert t.verdict()[0] == UNTESTABLE  # the curve after episode 1 is the same at both ends in every run
    np.testing.assert_allclose(t.episode1, [-6.0, -5.5])  # episodes 2-3 minus episode 1
    # slope over episodes 2..6 against 0..4 (centred -2..2, sum of squares 10):
    # run 0: (4, 4, 5, 4, 4) · (-2, -1, 0, 1, 2) / 10 = (-8 - 4 + 0 + 4 + 8) / 10 = 0
    np.testing.assert_allclose(t.slope, [0.0, 0.1])  # run 1: (4, 5, 4, 4, 5) · (-2, -1, 0, 1, 2) / 10 = 0.1
    fall = verdicts.fall_test("moves of UAV 0", v, -1)
    np.testing.assert_allclose(fall.values, [-17 / 3, -17 / 3])  # last 3 (13/3 in both runs) minus episode 1
    assert fall.verdict()[0] == AGREES  # it falls at all (in episode 1)
    # fewer than 3 episodes: nothing after episode 1 to test
    assert trend_test("x", v[:, :2], -1).verdict()[0] == UNTESTABLE


def test_combine_with_the_new_outcomes():
    assert combine([AGREES, UNTESTABLE]) == UNTESTABLE
    assert combine([NOISE, UNTESTABLE]) == NOISE
    assert combine([UNTESTABLE, DISAGREES]) == DISAGREES
    assert combine([EQUIVALENT]) == EQUIVALENT and combine([EQUIVALENT, AGREES]) == AGREES


# ----------------------------------------------------------------------------- the claims table and judge()

def fake_outcome(runs=4, episodes=6, uavs=5, seed=3):
    """An outcome of modes 0-4 with hand-made columns: moves fall only in episode 1, lifetimes saturated."""
    rng = np.random.default_rng(seed)
    cols = {}
    moves = np.full((runs, episodes, uavs), 800.0) + rng.normal(0, 5, (runs, episodes, uavs))
    moves[:, 0] += 1000.0
    role = np.full((runs, episodes, uavs), "sensing", dtype=object)
    role[:, :, 4] = "relay"
    for name, v in {"moves": moves, "role": role, "reward": rng.normal(0, 1, (runs, episodes, uavs)),
                    "throughput": rng.normal(100, 1, (runs, episodes, uavs)),
                    "lifetime": np.full((runs, episodes, uavs), 6000.0),
                    "consumption_rate": rng.normal(0.5, 0.01, (runs, episodes, uavs))}.items():
        cols[name] = v
    net = {"throughput": {m: rng.normal(1000 - 10 * int(m), 1, (runs, episodes)) for m in "01234"},
           "lifetime": {m: np.full((runs, episodes), 6000.0) for m in "01234"},
           "consumption_rate": {m: rng.normal(0.5, 0.01, (runs, episodes)) for m in "01234"}}
    best = {"best_rate": np.full((runs, episodes, uavs), 1.0), "reached": np.ones((runs, episodes, uavs)),
            "gap": rng.uniform(0, 0.1, (runs, episodes, uavs))}
    return types.SimpleNamespace(col=lambda m, name: cols[name], net=lambda m, metric: net[metric][m],
                                 best_array=lambda name: best[name], steps=100)


def fake_pace(reps=5, runs=4, seed=4):
    """Timings and fleet changes of one rule set (uavsim.paper.pace.Pace) by hand: the team's time grows by
    e^0.45 from 2 to 4 UAVs and the independent learners' by e^0.02; the two 4x4 columns take the same time
    within 1%; a failure leaves the others exactly as they were, a join shifts them by 2 points."""
    from uavsim.paper.pace import Pace

    rng = np.random.default_rng(seed)
    t64 = rng.normal(0.2, 0.002, reps)
    base = rng.uniform(0.9, 1.0, runs)
    fleet = [{"event": "uav_failure", "after": base.copy(), "baseline_after": base},
             {"event": "uav_join", "after": base - 0.02 + rng.normal(0, 1e-4, runs), "baseline_after": base}]
    return Pace("hand", growth={"q-learning": rng.normal(0.02, 0.01, reps),
                                "team-q-learning": rng.normal(0.45, 0.01, reps)},
                seconds={"32/64": t64 * (1 + rng.normal(0, 0.005, reps)), "64/256": t64},
                ratio_4x4=1 + rng.normal(0, 0.005, reps), fleet=fleet)


def test_every_claim_has_a_figure_and_no_effect_claims_a_margin():
    keys = [c.key for c in PAPER_CLAIMS]
    assert len(keys) == len(set(keys)) == len(verdicts.KEYS)
    assert {"part1_converging_time", "part2_decisions_lifetime"} <= set(keys)
    assert CLAIM["part2_mode1_as_mode0"].margin == 0.01
    for c in PAPER_CLAIMS:
        assert c.why and c.quote and c.figure
        assert c.drawn is None or c.drawn in asdrawn.TRANSFORMS
    o, pace = fake_outcome(), fake_pace()
    for c in PAPER_CLAIMS:
        kinds = {t.kind for t in verdicts.tests_for(c.key, o, pace)}
        assert ("null" in kinds) == (c.margin is not None), c.key


def test_judge_gives_the_six_outcomes_on_a_hand_made_outcome():
    o = fake_outcome()
    j = {k: judge(k, o, "hand", fake_pace()) for k in verdicts.KEYS}
    # moves drop by 1000 in episode 1 and not after: drawn; the raw data falls at all, not after episode 1
    moves = j["part1_moves_2000_500"]
    assert moves.verdict == DRAWN and "sensorsimulation.py:454-462" in moves.reason
    by_name = {t.name: v for t, v, _, _ in moves.tests}
    assert by_name["moves of UAV 0, last 3 − episode 1 (falls at all)"] == AGREES
    assert by_name["moves of UAV 0, last 2 − episodes 2–3"] == NOISE
    assert j["part2_modes23_lower"].verdict == DRAWN and "628, 630" in j["part2_modes23_lower"].reason
    # lifetimes of 6000 in every run and mode: untestable, with the reason
    life = j["part2_mode0_longest_life"]
    assert life.verdict == UNTESTABLE and all(v == UNTESTABLE for _, v, _, _ in life.tests)
    assert "zero variance" in life.short()
    assert j["part1_converging_time"].verdict == UNTESTABLE and not j["part1_converging_time"].tests
    # mode 1 - mode 0 = -10 on 1000 with sd 1.4 over 4 runs: beyond the 1% margin (10) is not certain -> not
    # equivalent; mode 4 is the lowest by 10 per mode: agrees
    assert j["part2_mode4_worst"].verdict == AGREES
    assert j["part2_mode1_as_mode0"].verdict in (NOISE, DISAGREES)
    # the timings: the team's time grows faster (agrees), the 4x4 columns are equivalent within 10%; a failure
    # that changes nothing is equivalent, a join that moves the others by 2 points is beyond the 0.5-point margin
    assert j["part1_processing_pace"].verdict == AGREES
    assert j["part1_same_time_4x4"].verdict == EQUIVALENT
    fleet = {t.name.split(":")[0]: v for t, v, _, _ in j["part1_agents_independent"].tests}
    assert fleet == {"uav_failure": EQUIVALENT, "uav_join": DISAGREES}
    assert j["part1_agents_independent"].verdict == DISAGREES
    rows = verdicts.rows(j.values())
    assert all(len(r) == len(verdicts.COLUMNS) for r in rows)
    assert any(r[0] == "part1_converging_time" and r[-1] for r in rows)  # its row says why
    assert {r[13] for r in rows} <= set(verdicts.OUTCOMES)


def test_a_claim_measured_on_timings_needs_them():
    with pytest.raises(ValueError, match="pass pace="):
        verdicts.tests_for("part1_same_time_4x4", fake_outcome())
    # the 4x4 columns 30% apart: beyond the margin
    slow = fake_pace()
    slow.ratio_4x4 = slow.ratio_4x4 + 0.3
    assert judge("part1_same_time_4x4", fake_outcome(), "hand", slow).verdict == DISAGREES


# ----------------------------------------------------------------------------- the authors' plotting transforms

def test_moves_rescaled_as_in_their_script():
    # UAV 3: offset 100, span 2450 (sensorsimulation.py:460); a falling curve 900, 700, 500 -> 2550, 1325, 100
    moves = np.tile(np.array([[900.0], [700.0], [500.0]]), (1, 5))
    drawn = asdrawn.moves_rescaled(moves)
    np.testing.assert_allclose(drawn[:, 3], [2550.0, 1325.0, 100.0])
    np.testing.assert_allclose(drawn[:, 1], [2050.0, 1050.0, 50.0])  # offset 50, span 2000
    # a curve that barely moves is stretched over the same span
    tiny = np.tile(np.array([[800.0], [799.0], [798.0]]), (1, 5))
    np.testing.assert_allclose(asdrawn.moves_rescaled(tiny)[:, 0], [2250.0, 1175.0, 100.0])
    with pytest.raises(ValueError, match="5 UAVs"):
        asdrawn.moves_rescaled(np.ones((3, 4)))


def test_overwrites_divisions_and_normalize():
    r = asdrawn.reward_overwritten(np.zeros((4, 5)))
    assert r[0, 3] == 9150 and r.sum() == 9150
    life = asdrawn.lifetime_overwritten(np.full((4, 5), 7000.0))
    assert life[0, 3] == 6250 and (np.delete(life.ravel(), 3) == 7000).all()
    d = asdrawn.modes_throughput_divided({"0": [670.0], "2": [670.0], "3": [700.0]})
    assert d["0"][0] == 670 and d["2"][0] == 10 and d["3"][0] == 10
    n = asdrawn.normalize(np.array([[2.0, 5.0], [4.0, 5.0], [3.0, 5.0]]))
    np.testing.assert_allclose(n[:, 0], [0.0, 1.0, 0.5])
    assert np.isnan(n[:, 1]).all()  # a flat curve: 0 / 0, drawn as nothing
    assert math.isclose(asdrawn.consumption_per_lifetime(np.array([3000.0]), np.array([6000.0]))[0], 0.5)


def test_every_part1_and_part2_figure_has_its_transform_cited():
    for stem in ("part1_sum_throughput", "part1_reward", "part1_moves", "part1_lifetime", "part1_consumption_rate",
                 "part2_sum_throughput", "part2_network_lifetime", "part2_consumption_rate"):
        t = asdrawn.TRANSFORMS[stem]
        assert t.cite.startswith("sensorsimulation.py:") and t.name and t.what
        assert stem in asdrawn.section_text(stem) or t.function is None


def test_the_tables_row_on_the_4x4_columns_gives_the_claims_verdict():
    """One statement, one verdict: where the report timed the two columns in alternating pairs, its Table section
    quotes the claims table's verdict under the paper's text, not the ratio of its own short timings."""
    from uavsim.paper.profiles import TEXT
    from uavsim.paper.report import same_time_verdict

    judged = judge("part1_same_time_4x4", fake_outcome(), TEXT, fake_pace())
    rep = types.SimpleNamespace(judged={("part1_same_time_4x4", TEXT): judged})
    assert same_time_verdict(rep, 1.38) == f"{EQUIVALENT} ({judged.text()})"
    assert same_time_verdict(types.SimpleNamespace(judged=None), 1.38) == "disagrees (more than 25% apart)"
    assert same_time_verdict(types.SimpleNamespace(), 1.1) == "agrees (within 25%)"
