"""Allocation rows kept by column (uavsim.io.allocation_blocks): the rows and order of rows in a dict, through
every path a unit's rows take (the command's own sink, a worker's payload, a checkpoint), in about 50 B a row."""

import io
import json
import tracemalloc
from pathlib import Path

import numpy as np
from hypothesis import given, settings, strategies as st

from conftest import examples, run_main
from uavsim.io import allocation_blocks as ab
from uavsim.io.csvcells import Writer
from uavsim.io.results import Results

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

@st.composite
def allocations(draw):
    """Allocations as the engine makes them: modes, runs and times from small ranges (so they tie and come out of
    order), each with some UAVs, a relay among them or not, failed and idle UAVs."""
    out = []
    for _ in range(draw(st.integers(0, 12))):
        k = draw(st.integers(0, 5))
        uav = np.array(sorted(draw(st.lists(st.integers(0, 30), min_size=k, max_size=k, unique=True))), dtype=np.int64)
        relay = draw(st.integers(-1, max(k - 1, -1)))
        region = np.array(draw(st.lists(st.integers(-1, 8), min_size=k, max_size=k)), dtype=np.int64)
        failed = np.array(draw(st.lists(st.booleans(), min_size=k, max_size=k)))
        energy = np.array(draw(st.lists(st.floats(0, 5000), min_size=k, max_size=k)))
        hops = np.array(draw(st.lists(st.integers(0, 60), min_size=k, max_size=k)), dtype=np.int64)
        time = draw(st.sampled_from([0, 75, 150, 150.5]))
        out.append((draw(st.sampled_from(["0", "4", "a,b"])), time, draw(st.integers(0, 3)),
                    dict(uav=uav, is_relay=np.arange(k) == relay, region=region, failed=failed, energy=energy,
                         hops=hops)))
    return out


def rows_as_before(given_allocations) -> list[tuple]:
    """Rows as uavsim kept them before they went by column: in a dict keyed (label index, run, seq), sorted by
    (label index, run, time, seq); a role by relay, then region, then failure."""
    labels, table = [], {}
    for label, time, run, a in given_allocations:
        if label not in labels:
            labels.append(label)
        for j, u in enumerate(a["uav"]):
            role = ("relay" if a["is_relay"][j] else "sensing" if a["region"][j] >= 0
                    else "failed" if a["failed"][j] else "idle")
            t = int(time) if float(time).is_integer() else time
            table[(labels.index(label), run, len(table))] = (label, t, run, int(u), role, int(a["region"][j]),
                                                              float(a["energy"][j]), int(a["hops"][j]))
    return [table[k] for k in sorted(table, key=lambda k: (k[0], k[1], table[k][1], k[2]))]


def filled(given_allocations) -> Results:
    res = Results({})
    for label, time, run, a in given_allocations:
        res.add_allocations(label, time, run, **a)
    return res


@settings(max_examples=examples(300), deadline=None)
@given(allocations())
def test_the_rows_and_their_order_are_those_of_rows_in_a_dict(given_allocations):
    want = rows_as_before(given_allocations)
    res = filled(given_allocations)
    assert res.allocation_rows() == want
    assert list(res.iter_allocation_rows()) == want
    assert res._ordered(res.allocations) == want  # the read-only mapping the tests and plugins read
    # The file, written in pieces of ROWS_AT_A_TIME, is the same.
    buf, old = io.StringIO(), io.StringIO()
    res.write_table(buf, "allocations")
    Writer(old).writerows(want)
    assert buf.getvalue().split("\n", 1)[1] == old.getvalue()


@settings(max_examples=examples(200), deadline=None)
@given(allocations(), st.integers(1, 4))
def test_units_from_workers_and_checkpoints_give_the_same_rows(given_allocations, units):
    """Split into units by run (a unit's sink holds one mode): its payload (packed columns) and its checkpoint
    (rows through JSON) rebuild the same table."""
    want = filled(given_allocations).allocation_rows()
    from_workers, from_checkpoints = Results({}), Results({})
    for label in dict.fromkeys(lab for lab, *_ in given_allocations):
        for part in range(units):
            mine = [a for a in given_allocations if a[0] == label and a[2] % units == part]
            sink = filled(mine)
            sink.index(label)
            for res in (from_workers, from_checkpoints):
                res.index(label)
            from_workers.add_unit(label, sink.packed(label), sink.packed_allocations())
            rows = json.loads(json.dumps(ab.ordered_rows([label], [(0, ab.unpack(sink.packed_allocations()))])))
            from_checkpoints.add_unit(label, sink.packed(label), [tuple(r) for r in rows])
    assert from_workers.allocation_rows() == want
    assert from_checkpoints.allocation_rows() == want


def test_an_allocation_row_takes_about_fifty_bytes():
    rng = np.random.default_rng(0)
    k, allocations_made = 1000, 100
    res = Results({}, labels=["0"])
    parts = [dict(uav=np.arange(k), is_relay=np.arange(k) == 3, region=rng.integers(-1, 1024, k),
                  failed=rng.random(k) < 0.01, energy=rng.uniform(0, 5000, k), hops=rng.integers(0, 60, k))
             for _ in range(allocations_made)]
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for t, a in enumerate(parts):
            res.add_allocations("0", 10 * t, t % 4, **a)
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    per_row = held / (k * allocations_made)
    assert 49 <= per_row <= 55, per_row  # 6 numbers of 8 B and a role byte, plus each block's few objects


def test_a_dynamic_run_writes_the_same_allocations_through_worker_processes(tmp_path):
    """``--jobs 2`` (the units' allocations come back packed, through a pipe) gives the serial run's bytes."""
    args = [str(SCENARIOS / "dynamic-wildfire.toml"), "--runs", "4", "--episodes", "2", "--quiet"]
    serial, jobs = tmp_path / "serial", tmp_path / "jobs"
    assert run_main("run", *args, "--out", serial).returncode == 0
    assert run_main("run", *args, "--jobs", "2", "--out", jobs).returncode == 0
    text = (serial / "allocations.csv").read_text()
    assert len(text.splitlines()) > 4 * 5  # re-allocations happened: more than one allocation per run
    assert (jobs / "allocations.csv").read_text() == text
