"""Episode rows kept by column (uavsim.io.episode_blocks): the same rows, order, last-wins and bytes as rows in a
dict, about 81 B per row, and checkpoints that carry columns."""

import io
import json
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import run_main
from uavsim.io import episode_blocks as eb
from uavsim.io.columns import COLUMNS, CSV_METRICS
from uavsim.io.csvcells import Writer
from uavsim.io.results import Results
from uavsim.plugin.protocol import EpisodeRecord

FLOATS = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([0.1, 1e-300, -0.0, 1e16, 2.5]))
INTS = st.integers(-2**62, 2**62)


@st.composite
def blocks(draw):
    """Blocks of rows that overlap: runs, episodes and UAVs drawn from small ranges, UAVs in any order."""
    lanes = draw(st.integers(1, 3))
    runs = draw(st.lists(st.integers(0, 3), min_size=lanes, max_size=lanes, unique=True))
    width = draw(st.integers(0, 4))
    dense = draw(st.booleans())
    uavs = None if dense else np.array(draw(st.lists(st.integers(0, 5), min_size=width, max_size=width, unique=True)),
                                      dtype=np.int64)
    shape = (lanes, width)
    role = np.array(draw(st.lists(st.integers(0, 3), min_size=lanes * width, max_size=lanes * width)),
                    dtype=np.int8).reshape(shape)
    values = []
    for m in CSV_METRICS:
        drawn = draw(st.lists(FLOATS if m.kind == "float" else INTS, min_size=lanes * width, max_size=lanes * width))
        values.append(np.array(drawn, dtype=np.float64 if m.kind == "float" else np.int64).reshape(shape))
    return eb.Block(draw(st.integers(0, 2)), np.array(runs, dtype=np.int64), uavs, role, tuple(values))


def _reference(label_blocks) -> dict:
    """The rows as a plain dict of tuples: later rows replace earlier ones."""
    rows = {}
    for li, label, b in label_blocks:
        for j, run in enumerate(b.runs.tolist()):
            for i, uav in enumerate(b.uav_ids().tolist()):
                rows[(li, run, b.episode, uav)] = (label, run, b.episode, uav, eb.ROLES[b.role[j, i]],
                                                   *(v[j, i].item() for v in b.values))
    return rows


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["0", "=1"]), blocks()), max_size=6))
def test_columns_give_the_rows_order_and_bytes_of_a_dict_of_rows(added):
    res = Results({}, labels=["0", "=1"])
    for label, b in added:
        res.add_block(res.labels.index(label), b)
    want = _reference([(res.labels.index(label), label, b) for label, b in added])
    ordered = [want[k] for k in sorted(want)]
    assert list(res.rows.items()) == [(k, want[k]) for k in sorted(want)]
    buf = io.StringIO()
    w = Writer(buf)
    w.writerow(COLUMNS)
    w.writerows(ordered)  # the writer of rows, cell by cell
    assert res.csv_text() == buf.getvalue()
    df = res.to_pandas()
    assert list(df.columns) == list(COLUMNS) and len(df) == len(ordered)
    assert [tuple(r) for r in df.itertuples(index=False)] == ordered
    for name in ("throughput", "lifetime", "role"):
        if res.blocks.get(0):
            col = res.column(name, "0")
            k = COLUMNS.index(name)
            rows0 = [r for key, r in sorted(want.items()) if key[0] == 0]
            runs, eps, uavs = (sorted({r[i] for r in rows0}) for i in (1, 2, 3))
            for r in rows0:
                assert col[runs.index(r[1]), eps.index(r[2]), uavs.index(r[3])] == (r[k] if name == "role" else float(r[k]))


@settings(max_examples=40, deadline=None)
@given(st.lists(blocks(), max_size=5))
def test_packed_blocks_come_back_the_same(bs):
    res, back = Results({}, labels=["0"]), Results({}, labels=["0"])
    for b in bs:
        res.add_block(0, b)
    packed = res.packed()
    buf = io.BytesIO()
    np.savez(buf, **packed)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as z:
        back.add_unit("0", z)
    assert back.csv_text() == res.csv_text()
    assert eb.runs_of(packed) == {int(r) for b in bs if b.width for r in b.runs}


def _packed():
    res = Results({}, labels=["0"])
    res.add_row("0", ("0", 1, 0, 2, "relay", 3, 1.5, -1.0, 2, 4, 9.0, 8.0, 7.0, 0.5, 11))
    return res.packed()


@pytest.mark.parametrize("edit, says", [
    (lambda p: p.pop("role"), "no 'role' array"),
    (lambda p: p.update(role=p["role"].astype(np.int64)), "'role' is not int8"),
    (lambda p: p.update(role=np.array([7], dtype=np.int8)), "unknown role code"),
    (lambda p: p.update(v1=np.array([np.nan])), "'v1' holds a non-finite number"),
    (lambda p: p.update(v1=np.array([1.0, 2.0])), "a column's length does not match"),
    (lambda p: p.update(v1=np.array(["x"])), "'v1' is not a flat array of int64 or float64"),
    (lambda p: p.update(lanes=np.array([2])), "lengths do not match"),
    (lambda p: p.update(width=np.array([-1])), "'width' holds a negative number"),
    (lambda p: p.update(extra=np.array([1])), "unexpected arrays"),
])
def test_packed_arrays_that_pack_did_not_write_are_refused(edit, says):
    p = _packed()
    eb.unpack(p)  # as written: fine
    edit(p)
    with pytest.raises(eb.PackError, match=says):
        eb.unpack(p)


def test_an_episode_row_takes_at_most_a_tenth_of_a_kilobyte():
    lanes, uavs, episodes = 2, 1000, 10
    rng = np.random.default_rng(0)
    fields = {m.name: (rng.random((lanes, uavs)) if m.kind == "float" else rng.integers(0, 600, (lanes, uavs)))
              for m in CSV_METRICS}
    records = [EpisodeRecord(runs=np.arange(lanes), episode=e, is_relay=rng.random((lanes, uavs)) < 0.1, **fields)
               for e in range(episodes)]
    res = Results({}, labels=["0"])
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for r in records:
            res.add("0", r)
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    per_row = held / (lanes * uavs * episodes)
    assert 81 <= per_row <= 102, per_row  # 10 numbers of 8 B and a role byte, plus the blocks' few objects


def test_an_old_checkpoint_with_finished_runs_is_refused_in_one_line(tmp_path):
    out = tmp_path / "out"
    args = ["--runs", "2", "--episodes", "2", "--steps", "20", "--grid", "12", "--quiet"]
    assert run_main("run", *args, "--out", out).returncode == 0
    before = (out / "episodes.csv").read_bytes()
    man = json.loads((out / "manifest.json").read_text())
    # An interrupted run in checkpoint format 1: a unit's rows in JSON, no checkpoint_format field.
    man["complete"] = False
    man["finished"] = [{"mode": "0", "runs": [0], "file": "mode-0-runs-0-0.json", "sha256": "0" * 64}]
    (out / "manifest.json").write_text(json.dumps(man))
    r = run_main("run", *args, "--resume", "--out", out)
    assert r.returncode == 2
    assert r.stderr == (f"uavsim: error: {out / 'manifest.json'}: checkpoint_format: the finished runs in "
                        f"{out / '.partial'} were kept by an older uavsim (format 1: rows as JSON), which this version "
                        "(format 2: rows by column) cannot read; rerun without --resume, or resume with the uavsim "
                        "that was interrupted\n")
    assert (out / "episodes.csv").read_bytes() == before
