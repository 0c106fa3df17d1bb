"""uavsim.paper.pace: the timings and fleet changes the claims table judges under each rule set."""

from __future__ import annotations

import numpy as np

from uavsim.paper import pace, verdicts
from uavsim.paper.profiles import AUTHORS, PROFILES, TEXT
from uavsim.paper.scalability import Schedule


def test_profile_sets_nest_the_rule_set_and_mode_0s_strategies():
    authors = next(p for p in PROFILES if p.name == AUTHORS)
    sets = pace.profile_sets(authors)
    assert sets["radio"]["sensing_link"] == "two-hop" and sets["metrics"]["lifetime"] == "energy-minimum"
    assert sets["strategies"] == {"reward": "best-so-far", "primary_region": "nearest-receiver",
                                  "sensing_allocation": "serial-dictatorship"}
    assert pace.profile_sets(next(p for p in PROFILES if p.name == TEXT)) == {}


def test_time_alternating_reverses_the_order_every_other_repetition(monkeypatch):
    calls = []
    monkeypatch.setattr(pace, "BEST_OF", 1)
    seconds = pace.time_alternating({"a": {"name": "a"}, "b": {"name": "b"}}, 3, run=lambda s: calls.append(s["name"]))
    assert calls == ["a", "b", "a", "b", "b", "a", "a", "b"]  # once untimed each, then a b / b a / a b
    assert {k: len(v) for k, v in seconds.items()} == {"a": 3, "b": 3}


def test_measure_on_a_small_schedule_gives_every_sample(monkeypatch):
    # the section's own simulations, smaller: 2 repetitions, 2 runs of the fleet changes
    monkeypatch.setattr(pace, "REPETITIONS", {"quick": 2})
    monkeypatch.setattr(pace, "FLEET", {"quick": (2, 4, 30)})
    monkeypatch.setattr(pace, "PACE", Schedule(1, 2, 40))
    monkeypatch.setattr(pace, "COLUMN_RUNS", (1, 1))
    monkeypatch.setattr(pace, "BEST_OF", 1)
    got = pace.measure(next(p for p in PROFILES if p.name == TEXT), "quick")
    assert set(got.seconds) == {"q-learning/2", "q-learning/4", "team-q-learning/2", "team-q-learning/4",
                                "32/64", "64/256"}
    assert all(len(v) == 2 and (v > 0).all() for v in got.seconds.values())
    np.testing.assert_allclose(got.ratio_4x4, got.seconds["32/64"] / got.seconds["64/256"])
    assert [r["event"] for r in got.fleet] == ["uav_failure", "uav_join"]
    assert all(r["learner"] == "q-learning" and len(r["after"]) == 2 for r in got.fleet)
    for key in ("part1_processing_pace", "part1_same_time_4x4", "part1_agents_independent"):
        j = verdicts.judge(key, None, TEXT, got)
        assert j.verdict in verdicts.OUTCOMES and j.tests
