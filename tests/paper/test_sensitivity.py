"""``uavsim reproduce``'s section on the paper's open choices: sensitivity.csv and its rules.

The whole command runs once per session (the ``quick`` fixture of conftest.py, shared with
test_reproduce); the other tests run the settings on a small world.
"""

from __future__ import annotations

import csv
import re

import pytest

import uavsim
from uavsim.paper.bestcell import BestCellObserver
from uavsim.paper.sensitivity import CLAIMS, MODES, SETTINGS, Outcome, run_sensitivity, run_setting
from uavsim.paper.verdicts import HOLDS, OUTCOMES

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it

SMALL = {"runs": 2, "episodes": 4, "steps": 80, "world": {"grid": 12, "regions": 9}, "uav": {"count": 5}}
CLAIM_ROW = re.compile(r"^\| “(.+?)” \| .* \| \*\*(.+?)\*\* \|$")


def report_verdicts(report: str) -> list[tuple[str, str]]:
    """``(quote, verdict)`` of every claim of the Part-1, Part-2 and beyond-the-paper sections."""
    body = report.split("\n## Part-1\n", 1)[1].split("\n## What the paper's open choices", 1)[0]
    return [m.groups() for m in map(CLAIM_ROW.match, body.splitlines()) if m]


def default_outcome(base):
    sess = uavsim.open_session(base)
    best = BestCellObserver()
    sess.pm.register(best, name="test-sensitivity-bestcell")
    res = uavsim.compare(session=sess)
    return res, best


def test_csv_columns_claims_settings_and_the_link(quick):
    out, _ = quick
    rows = list(csv.reader((out / "sensitivity.csv").open()))
    assert rows[0] == ["claim", "setting", "value", "holds", "verdict"]
    body = rows[1:]
    assert {r[3] for r in body} <= {"true", "false"}
    assert {r[4] for r in body} <= set(OUTCOMES)
    assert all((r[3] == "true") == (r[4] in HOLDS) for r in body)
    claims = {r[0] for r in body}
    settings = {(r[1], r[2]) for r in body}
    assert len(claims) >= 5 and len(settings) >= 5  # the defaults and at least 4 alternatives
    assert len(body) == len(claims) * len(settings)
    for key in ("primary_region", "learning.epsilon_decay", "learning.beta2", "energy.move_j", "radio.fading",
                "profile"):
        assert any(s == key for s, _ in settings), key
    report = (out / "report.md").read_text()
    assert "## What the paper's open choices do to its claims" in report
    assert "[sensitivity.csv](sensitivity.csv)" in report


def test_the_claims_are_those_the_report_marks_as_not_agreeing(quick):
    out, _ = quick
    verdicts = report_verdicts((out / "report.md").read_text())
    assert len(verdicts) >= 15
    holds = {r[0]: r[3] == "true" for r in csv.reader((out / "sensitivity.csv").open()) if r[1] == "defaults"}
    by_key = {c.key: c for c in CLAIMS}
    for quote, verdict in verdicts:
        mine = [c for c in CLAIMS if quote.startswith(c.quote)]
        if verdict.startswith(("disagrees", "partly", "within noise")):
            # every statement the report does not agree with is in the table ...
            assert len(mine) == 1 and mine[0].key in holds, quote
        for c in mine:  # ... and the table's rule gives the report's verdict under the defaults
            if c.key in holds:
                assert holds[c.key] == verdict.startswith(HOLDS), (c.key, verdict)
    assert all(k in by_key for k in holds)


def test_settings_on_a_small_world():
    base = dict(SMALL)
    res, best = default_outcome(base)
    sens = run_sensitivity(base, res, best)
    assert len(sens.settings) == len(SETTINGS) >= 5
    for c in sens.claims:
        assert len(sens.verdict[c.key]) == len(SETTINGS)
    rows = sens.rows()
    assert len(rows) == len(sens.claims) * len(SETTINGS)
    text = sens.section()
    assert text.count("\n| `") == len(sens.claims)


def test_nearest_receiver_changes_modes_0_1_4_only_and_matches_a_direct_run():
    base = dict(SMALL)
    res, best = default_outcome(base)
    default = Outcome(SETTINGS[0], {m: (res, m) for m in MODES}, best, SMALL["steps"])
    nearest = next(s for s in SETTINGS if s.value == "nearest-receiver")
    o = run_setting(nearest, base, default)
    for m in ("2", "3"):
        assert o.runs[m] == default.runs[m]
    for m in ("0", "1", "4"):
        r, label = o.runs[m]
        assert label == "custom" and r.strategies[label]["primary_region"]["name"] == "nearest-receiver"
        direct = uavsim.simulate(base, mode=int(m), sets={"strategies.primary_region": "nearest-receiver"})
        assert r.csv_text() == direct.csv_text()
    decay = run_setting(next(s for s in SETTINGS if s.name == "learning.epsilon_decay"), base, default)
    assert all(decay.runs[m][0].scenario.learning.epsilon_decay == 0.9 for m in MODES)


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.key)
def test_every_rule_gives_a_verdict_and_a_number(claim):
    res, best = _small_default()
    ok, text = claim.rule(Outcome(SETTINGS[0], {m: (res, m) for m in MODES}, best, SMALL["steps"]))
    assert isinstance(ok, bool) and re.search(r"\d", text)


_CACHE: dict = {}


def _small_default():
    if "x" not in _CACHE:
        _CACHE["x"] = default_outcome(dict(SMALL))
    return _CACHE["x"]
