"""One statistical rule for every verdict (uavsim.paper.verdicts): by hand, and recomputed from the CSVs.

The recomputation reads ``STEM_verdicts.csv`` of a real ``uavsim reproduce --scale quick`` (the session's
``quick`` fixture) with the csv module and scipy alone, applies the rule as the report states it, and
compares every test's and claim's verdict, and the report's own tables.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict

import numpy as np
import pytest
from scipy import stats

from uavsim.paper.claims import CLAIM
from uavsim.paper.verdicts import AGREES, DISAGREES, DRAWN, EQUIVALENT, NOISE, OUTCOMES, UNTESTABLE, combine, rule


def test_the_rule_by_hand():
    # [1, 2, 3]: mean 2, sd 1, t(0.975, 2) = 4.303, half = 4.303 / sqrt(3) = 2.484: [-0.48, 4.48] contains 0.
    v, m, h = rule([1.0, 2.0, 3.0], "trend", +1)
    assert v == NOISE and m == 2.0 and math.isclose(h, 2.4841, rel_tol=1e-4)
    # [1, 1.1, 0.9]: half = 4.303 * 0.1 / sqrt(3) = 0.248: [0.75, 1.25] > 0.
    assert rule([1.0, 1.1, 0.9], "trend", +1)[0] == AGREES
    assert rule([1.0, 1.1, 0.9], "order", -1)[0] == DISAGREES
    assert rule([-1.0, -1.1, -0.9], "order", -1)[0] == AGREES
    # no effect, by TOST against a margin: [0.75, 1.25] lies wholly above 0.5; [1, 2, 3] has a 90% half-width of
    # t(0.95, 2) = 2.920 / sqrt(3) = 1.686: [0.31, 3.69] lies inside ±10
    assert rule([1.0, 1.1, 0.9], "null", margin=0.5)[0] == DISAGREES
    assert rule([1.0, 2.0, 3.0], "null", margin=10.0)[0] == EQUIVALENT
    # levels: around 2000 (1500..2500), less than 500
    assert rule([2000.0, 2100.0, 1900.0], "level", low=1500, high=2500)[0] == AGREES
    assert rule([800.0, 820.0, 780.0], "level", low=1500, high=2500)[0] == DISAGREES
    assert rule([1500.0, 1000.0, 2000.0], "level", low=1500, high=2500)[0] == NOISE  # [258, 2742] straddles 1500
    assert rule([450.0, 460.0, 440.0], "level", high=500)[0] == AGREES
    assert rule([1.0, 1.0, 1.0], "level", low=1.0, high=1.0)[0] == AGREES
    assert combine([AGREES, AGREES]) == AGREES and combine([AGREES, NOISE]) == NOISE
    assert combine([NOISE, DISAGREES, AGREES]) == DISAGREES


def recompute(values, kind, direction, low, high, margin=None):
    """The report's rule, written again from its text: Student-t 95% interval of the mean over runs (TOST at 90%
    for no effect). A set of outcomes where the CSV cannot tell them apart (equal sides: constant or not)."""
    x = np.asarray(values, dtype=float)
    m = x.mean()
    sem = x.std(ddof=1) / math.sqrt(len(x)) if len(x) > 1 else 0.0
    h = stats.t.ppf(0.975, len(x) - 1) * sem if len(x) > 1 else 0.0
    lo, hi = m - h, m + h
    if kind in ("trend", "order") and not x.any():
        return {"untestable"}
    if kind == "level":
        return {"agrees" if low <= lo and hi <= high else "disagrees" if hi < low or lo > high else "within noise"}
    if kind == "null":
        if margin == 0:
            return {"untestable"}
        h90 = stats.t.ppf(0.95, len(x) - 1) * sem if len(x) > 1 else 0.0
        if -margin < m - h90 and m + h90 < margin:
            return {"equivalent", "untestable"} if not x.any() else {"equivalent"}
        return {"disagrees" if lo > margin or hi < -margin else "within noise"}
    if (lo > 0 and direction > 0) or (hi < 0 and direction < 0):
        return {"agrees"}
    return {"disagrees" if lo > 0 or hi < 0 else "within noise"}


@pytest.mark.slow
def test_every_verdict_recomputed_from_the_csvs(quick):
    out, _ = quick
    files = sorted(out.glob("*_verdicts.csv"))
    assert len(files) >= 10  # every judged figure, and the sensitivity settings
    tests: dict = defaultdict(list)
    meta: dict = {}
    claim_verdict: dict = {}
    for path in files:
        for r in csv.DictReader(path.open()):
            claim_verdict[(path.name, r["claim"], r["profile"])] = r["claim_verdict"]
            if not r["test"]:  # a claim no run can test: one row with its reason
                assert r["claim_verdict"] == UNTESTABLE and CLAIM[r["claim"]].untestable and r["reason"], r
                continue
            key = (path.name, r["claim"], r["profile"], r["test"])
            tests[key].append(float(r["value"]))
            meta[key] = (r["kind"], int(r["direction"]), float(r["low"]), float(r["high"]),
                         float(r["margin"]) if r["margin"] else None, r["test_verdict"], r["reason"])
    by_claim: dict = defaultdict(list)
    for key, values in tests.items():
        kind, direction, low, high, margin, written, reason = meta[key]
        assert written in recompute(values, kind, direction, low, high, margin), key
        assert (written == UNTESTABLE) <= bool(reason), key  # an untestable test says why
        by_claim[key[:3]].append(written)
    for key, verdicts in by_claim.items():
        if CLAIM[key[1]].drawn:
            assert claim_verdict[key] == DRAWN, key
            continue
        want = next((v for v in ("disagrees", "within noise", "untestable") if v in verdicts), None) or (
            "equivalent" if all(v == "equivalent" for v in verdicts) else "agrees")
        assert claim_verdict[key] == want, key
    # Three profiles for every claim beside the figures, and the report says what the CSVs say.
    OWN = ("sensitivity_verdicts.csv", "topologies_verdicts.csv")  # sections with columns of their own
    profiles = {p for (f, _, p) in claim_verdict if f not in OWN}
    assert profiles == {"paper text", "text + ε decay", "authors' code"}
    report = (out / "report.md").read_text()
    table = report.split("## Which rules reproduce which claim", 1)[1].split("\n## ", 1)[0]
    for (f, claim, profile), v in claim_verdict.items():
        if f in OWN:
            continue
        row = next(line for line in table.splitlines() if line.startswith(f"| `{claim}` |"))
        cells = row.split(" | ")[2:5]
        col = ["paper text", "text + ε decay", "authors' code"].index(profile)
        assert cells[col].startswith(f"**{v}**"), (claim, profile, cells[col])
    # The section across topologies says what its CSV says.
    section = report.split("## Within one topology and across topologies", 1)[1].split("\n## ", 1)[0]
    for (f, claim, profile), v in claim_verdict.items():
        if f != "topologies_verdicts.csv":
            continue
        row = next(line for line in section.splitlines() if line.startswith(f"| `{claim}` |"))
        cell = row.split(" | ")[1 if profile == "within one topology" else 2]
        assert cell.split(" ", 1)[1].startswith(v), (claim, profile, cell)


@pytest.mark.slow
def test_four_verdicts_follow_the_data(quick):
    # Four verdicts a lenient reading would call "partly": under the rule each is what its CSV says, and
    # none of them reads "partly".
    out, _ = quick
    report = (out / "report.md").read_text()
    assert "**partly" not in report.split("## Scalability", 1)[0]
    want = {("part1_moves_verdicts.csv", "part1_fewer_moves"), ("part1_lifetime_verdicts.csv", "part1_lifetime_rises"),
            ("part2_network_lifetime_verdicts.csv", "part2_modes03_live_longer"),
            ("part2_network_lifetime_verdicts.csv", "part2_regions_affect_life")}
    for f, claim in want:
        rows = [r for r in csv.DictReader((out / f).open()) if r["claim"] == claim and r["profile"] == "paper text"]
        assert rows, claim
        verdict = rows[0]["claim_verdict"]
        assert verdict in OUTCOMES and verdict != DRAWN
        if verdict != "agrees":
            # an ordering that is not significant in the paper's direction is never called agreeing
            assert any(r["test_verdict"] != "agrees" for r in rows)
