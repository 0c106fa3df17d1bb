"""``uavsim reproduce``: the report, every figure file, the Table's geometry; the greedy-policy follower."""

import csv
import json
import re

import numpy as np
import pytest

import uavsim
from conftest import run_cli
from uavsim.paper.bestcell import BestCellObserver, best_cell_check, follow_greedy
from uavsim.paper.reproduce import FIGURES
from uavsim.physics.topology import STAY, action_tables

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
#: The paper's Table (tab:sim): "# of States" and "Q-Table Size" per column.
PAPER_STATES = [9, 16, 81, 16, 64, 16, 64, 256, 81, 729]
PAPER_QTABLE = [45, 80, 405, 80, 320, 80, 320, 1280, 405, 3645]
#: The figures reproduce must write, by stem (the test does not trust FIGURES alone).
EXPECTED = {
    "topology_3d", "topology_2d_before", "topology_2d_after",
    "part1_sum_throughput", "part1_reward", "part1_moves", "part1_lifetime", "part1_consumption_rate",
    "part2_sum_throughput", "part2_network_lifetime", "part2_consumption_rate",
    "beyond_best_cell_share", "beyond_best_cell_gap",
    "part1_profiles_sum_throughput", "part1_profiles_reward", "part1_profiles_moves", "part1_profiles_lifetime",
}
#: The Part-1 curves under the three rule sets: their claims are judged in one table after the four figures.
PROFILE_STEMS = {s for s in EXPECTED if s.startswith("part1_profiles_")}


# The command runs once per test session: the ``quick`` fixture is in conftest.py (test_sensitivity shares it).


def test_every_figure_is_written_as_png_pdf_and_csv(quick):
    out, _ = quick
    assert set(FIGURES) == EXPECTED
    for stem in EXPECTED:
        png = (out / f"{stem}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000, stem
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-", stem
        rows = list(csv.reader((out / f"{stem}.csv").open()))
        assert len(rows) > 5 and len(rows[0]) >= 5, stem
    assert not list(out.glob(".*tmp")) and not list(out.glob(".*.png")) and not list(out.glob(".*.pdf"))


def test_report_embeds_every_figure_with_its_setting_and_the_papers_statements(quick):
    out, r = quick
    report = (out / "report.md").read_text()
    for stem in EXPECTED:
        section = report.split(f"![{FIGURES[stem]}]({stem}.png)")
        assert len(section) == 2, f"{stem}.png is not embedded exactly once"
        after = section[1].split("\n### ")[0]
        assert "*Setting:*" in after and f"({stem}.pdf)" in after and f"({stem}.csv)" in after, stem
        if stem not in PROFILE_STEMS:
            assert "| the paper says" in after, f"no statement of the paper next to {stem}"
    assert "81×81 grid, 9 regions" in report and "64×64 grid, 16 regions" in report
    assert "5 runs × 40 episodes × 6000 steps" in report
    claims = [line for line in report.splitlines() if line.startswith("| “")]
    assert len(claims) >= len(EXPECTED - PROFILE_STEMS) and all(re.search(r"\| \*\*[^*]+\*\* \|$", c) for c in claims)
    profiles = report.split("## Which rules reproduce which claim", 1)[1].split("\n## ", 1)[0]
    assert "| claim | figure | paper text | text + ε decay | authors' code | reproduced by |" in profiles
    assert "wrote report.md" in r.stdout


def test_the_table_states_and_q_table_sizes_equal_the_papers(quick):
    out, _ = quick
    report = (out / "report.md").read_text()
    table = report.split("## The Table")[1].split("\n\n")[2]
    lines = [line for line in table.splitlines() if re.match(r"\| \d+ \|", line)]
    assert len(lines) == 10
    for line, states, q in zip(lines, PAPER_STATES, PAPER_QTABLE):
        cells = [c.strip() for c in line.strip("|").split("|")]
        # col, grid, regions, region size, states ours, states paper, Q ours, Q paper, ...
        assert int(cells[4]) == int(cells[5]) == states, line
        assert int(cells[6]) == int(cells[7]) == q, line
        assert float(cells[9]) > 0 and float(cells[10]) > 0
    summary = json.loads((out / "summary.json").read_text())
    assert [c["states"] for c in summary["table"]] == PAPER_STATES
    assert [c["q_table"] for c in summary["table"]] == PAPER_QTABLE
    assert summary["table_equal"] is True


def test_wall_time_is_reported(quick):
    out, _ = quick
    report = (out / "report.md").read_text()
    m = re.search(r"\*\*wall time (\d+\.\d) s\*\*", report)
    assert m and float(m.group(1)) > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["wall_s"] > 0 and summary["scale"] == "quick"
    assert set(summary["figures"]) == EXPECTED


# --------------------------------------------------------------------------- the greedy-policy follower

def table_policy(policy):
    """``greedy(state)`` from a table ``policy[uav][state]`` (one lane)."""
    policy = np.asarray(policy)
    return lambda state: policy[np.arange(state.shape[1])[None, :], state]


def test_follow_greedy_settles_cycles_and_stays_on_a_1x3_region():
    _, nxt = action_tables((1, 3))  # states 0, 1, 2 along y; Up = y + 1
    policy = [[UP, UP, STAY],     # climbs from 0 to 2 and stays
              [UP, DOWN, STAY],   # 0 -> 1 -> 0: a cycle, stops at 1
              [UP, UP, STAY]]     # starts at the top: stays at once
    final, settled = follow_greedy(table_policy(policy), nxt, [[0, 0, 2]])
    np.testing.assert_array_equal(final, [[2, 1, 2]])
    np.testing.assert_array_equal(settled, [[True, False, True]])


def test_follow_greedy_on_a_2x2_region_and_the_best_cell_check():
    # 2x2 region, s = lx * 2 + ly: 0 (0,0), 1 (0,1), 2 (1,0), 3 (1,1).
    _, nxt = action_tables((2, 2))
    policy = [[RIGHT, RIGHT, UP, STAY],   # 0 -> 2 -> 3, stays at 3
              [UP, STAY, LEFT, LEFT],     # 0 -> 1, stays at 1
              [STAY, STAY, STAY, STAY]]   # stays at its start 2
    greedy = table_policy(policy)
    final, settled = follow_greedy(greedy, nxt, [[0, 0, 2]])
    np.testing.assert_array_equal(final, [[3, 1, 2]])
    assert settled.all()
    maps = np.array([[[1.0, 2.0, 3.0, 4.0],    # best cell 3: reached
                      [1.0, 5.0, 5.0, 0.5],    # tie between 1 and 2: 1 counts as reached
                      [9.0, 1.0, 2.0, 3.0]]])  # best cell 0, stays at 2: not reached
    out = best_cell_check(greedy, nxt, [[0, 0, 2]], maps)
    np.testing.assert_array_equal(out["reached"], [[True, True, False]])
    np.testing.assert_array_equal(out["best_rate"], [[4.0, 5.0, 9.0]])
    np.testing.assert_array_equal(out["final_rate"], [[4.0, 5.0, 2.0]])


def test_a_cycling_policy_never_reaches_the_best_cell_even_through_it():
    _, nxt = action_tables((1, 2))
    greedy = table_policy([[UP, DOWN]])  # 0 <-> 1 forever
    out = best_cell_check(greedy, nxt, [[0]], np.array([[[1.0, 2.0]]]))
    assert not out["settled"][0, 0] and not out["reached"][0, 0]


def test_observer_on_single_cell_regions_every_uav_is_at_its_best_cell():
    # 3x3 grid, 9 regions: one cell each, so the greedy policy can only stay and the gap is 0.
    sess = uavsim.open_session({"runs": 2, "episodes": 2, "steps": 20, "world": {"grid": 3, "regions": 9}})
    best = BestCellObserver()
    sess.pm.register(best, name="test-bestcell")
    res = uavsim.simulate(session=sess)
    reached = best.array("0", "reached")
    assert reached.shape == (2, 2, 5) and reached.all()
    np.testing.assert_allclose(best.array("0", "gap"), 0.0, atol=1e-12)
    bound = 20 * best.array("0", "best_rate")
    np.testing.assert_allclose(res.column("throughput"), bound, rtol=1e-12)


def test_the_report_judges_every_claim_within_one_topology_and_across_three(quick):
    out, _ = quick
    text = (out / "report.md").read_text()
    assert "## Within one topology and across topologies" in text
    section = text.split("## Within one topology and across topologies", 1)[1].split("\n## ", 1)[0]
    from uavsim.paper.claims import MODE_CLAIMS

    assert section.count("\n| `") == len(MODE_CLAIMS)  # the timings and fleet changes have no topology
    with open(out / "topologies_verdicts.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["profile"] for r in rows} == {"within one topology", "across 3 topologies"}
    # across the topologies every test has one value per seed
    across = [r for r in rows if r["profile"] == "across 3 topologies" and r["run"] != ""]
    assert {r["run"] for r in across} <= {"0", "1", "2"} and across



def test_the_timing_and_independence_claims_are_judged_under_each_profile(quick):
    out, _ = quick
    from uavsim.paper.pace import REPETITIONS, FLEET
    from uavsim.paper.profiles import PROFILES

    with open(out / "table_timing_verdicts.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for key in ("part1_processing_pace", "part1_same_time_4x4"):
        for p in PROFILES:
            mine = [r for r in rows if r["claim"] == key and r["profile"] == p.name]
            assert len(mine) == REPETITIONS["quick"], (key, p.name)  # one value per repetition
            assert len({r["claim_verdict"] for r in mine}) == 1
    with open(out / "scalability_verdicts.csv", newline="") as fh:
        fleet = [r for r in csv.DictReader(fh) if r["claim"] == "part1_agents_independent"]
    assert len(fleet) == len(PROFILES) * 2 * FLEET["quick"][0]  # failure and join, one value per run
    assert {r["kind"] for r in fleet} == {"null"} and {r["margin"] for r in fleet} == {"0.005"}
    table = (out / "report.md").read_text().split("## Which rules reproduce which claim", 1)[1]
    for key in ("part1_processing_pace", "part1_same_time_4x4", "part1_agents_independent"):
        assert f"| `{key}` |" in table
