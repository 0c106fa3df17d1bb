"""``reproduce --topologies K``: every claim judged across K topologies, one run each (uavsim.paper.topologies)."""

import numpy as np
import pytest

import uavsim
from conftest import run_cli
from uavsim.paper import topologies, verdicts
from uavsim.paper.bestcell import BestCellObserver
from uavsim.paper.claims import MODE_CLAIMS
from uavsim.paper.sensitivity import MODES, SETTINGS, Outcome

SMALL = {"runs": 2, "episodes": 4, "steps": 60, "world": {"grid": 12, "regions": 9}, "uav": {"count": 5}}


def _within(base):
    sess = uavsim.open_session(base)
    best = BestCellObserver()
    sess.pm.register(best, name="test-topologies-bestcell")
    res = uavsim.compare(session=sess, modes=tuple(int(m) for m in MODES), jobs=1)
    return Outcome(SETTINGS[0], {m: (res, m) for m in MODES}, best, base["steps"])


@pytest.fixture(scope="module")
def pooled():
    return topologies.run(SMALL, 3)


@pytest.mark.slow  # the pool runs modes 0-4 three times
def test_each_run_is_one_seed_with_a_topology_of_its_own(pooled):
    assert pooled.seeds == [1, 2, 3]
    for seed, part in zip(pooled.seeds, pooled.parts):
        direct = uavsim.compare(SMALL, modes=(0, 1, 2, 3, 4), runs=1, sets={"seed": seed})
        for m in MODES:
            assert np.array_equal(part.col(m, "throughput"), direct.column("throughput", m))
    # the start energies differ between the seeds: each run has another topology
    starts = pooled.col("0", "energy_start")[:, 0, :]
    assert len({tuple(row) for row in starts}) == 3


@pytest.mark.slow  # the pool runs modes 0-4 three times
def test_the_pool_stacks_the_seeds_along_the_runs(pooled):
    for name in ("throughput", "lifetime", "role"):
        stacked = pooled.col("2", name)
        assert stacked.shape[0] == 3
        for i, part in enumerate(pooled.parts):
            assert np.array_equal(stacked[i], part.col("2", name)[0])
    assert np.array_equal(pooled.net("4", "throughput")[1], pooled.parts[1].net("4", "throughput")[0])


@pytest.mark.slow  # the pool runs modes 0-4 three times
def test_a_claim_across_topologies_is_the_rule_on_one_value_per_seed(pooled):
    j = verdicts.judge("part2_mode4_worst", pooled, "across 3 topologies")
    test = next(t for t, *_ in j.tests if t.name.endswith("mode 0 − mode 4"))
    w = min(10, SMALL["episodes"])
    by_hand = [p.net("0", "throughput")[0, -w:].mean() - p.net("4", "throughput")[0, -w:].mean() for p in pooled.parts]
    assert np.allclose(test.values, by_hand, rtol=1e-12, atol=0)


@pytest.mark.slow  # the pool runs modes 0-4 three times
def test_every_claim_is_judged_both_ways_and_the_section_shows_both(pooled):
    across = topologies.judge(_within(SMALL), pooled, SMALL["runs"])
    keys = [c.key for c in MODE_CLAIMS]
    assert list(across.within) == keys and list(across.across) == keys
    assert all(j.verdict in verdicts.OUTCOMES for j in across.judgements())
    text = across.section()
    assert "within one topology (seed 1, 2 runs)" in text and "across 3 topologies (seeds 1–3, one run each)" in text
    assert text.count("\n| `") == len(keys)


def test_one_topology_is_refused():
    with pytest.raises(ValueError, match="at least 2"):
        topologies.run(SMALL, 1)


@pytest.mark.parametrize("k", ["1", "0", "x", "1001", "٣"])
def test_the_option_takes_an_integer_from_2_to_1000(tmp_path, k):
    r = run_cli("reproduce", "--topologies", k, "--out", tmp_path / "r")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--topologies" in r.stderr, r.stderr
    assert not (tmp_path / "r").exists()
