"""``uavsim sweep`` on a real Dask ``LocalCluster(n_workers=2, processes=True)``: rows, determinism, faults.

One cluster serves the module. A point's rows are compared with the
``episodes.csv`` of ``uavsim run`` at that point, value for value as the CSV
writes them; datasets of different worker counts, unit cuts, a killed worker
and an interrupted-then-resumed sweep are compared with each other row for row.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from conftest import EXAMPLES, run_cli, run_main
import uavsim
from uavsim.io.provenance import provenance
from uavsim.scenario.options import RunOptions
from uavsim.sweep.runner import run_sweep
from uavsim.sweep.spec import build

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it

EPSILON_SWEEP = ["--sweep", "learning.epsilon=0.05,0.2", "--modes", "0,4", "--runs", "2", "--episodes", "3",
             "--steps", "60"]
#: Units long enough (about half a second each) to be caught in the middle.
LONG = dict(options=["learning.epsilon=0.05,0.2"], modes=[0, 4], overrides=RunOptions(runs=2, episodes=3, steps=20000).overrides())


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster, set_as_default=False)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _long_sweep():
    return build(None, LONG["options"], None, LONG["modes"], LONG["overrides"])


@pytest.fixture(scope="module")
def long_reference(client, tmp_path_factory):
    """The long sweep, uninterrupted, one run per unit, on the module's cluster."""
    out = tmp_path_factory.mktemp("long-reference")
    run_sweep(_long_sweep(), out, client=client, batch=1)
    return uavsim.load_sweep(out)


@pytest.fixture(scope="module")
def epsilon_sweep(tmp_path_factory):
    """A sweep of two epsilons through the console script (its own LocalCluster, one worker, one run per unit)."""
    out = tmp_path_factory.mktemp("epsilon-sweep")
    r = run_cli("sweep", *EPSILON_SWEEP, "--workers", "1", "--batch", "1", "--out", out)
    assert r.returncode == 0, r.stderr
    return out, r


def test_the_epsilon_sweep_writes_120_rows_with_the_swept_column(epsilon_sweep):
    out, r = epsilon_sweep
    t = pq.read_table(out / "episodes.parquet")
    assert t.num_rows == 2 * 2 * 2 * 3 * 5
    assert "learning.epsilon" in t.column_names and "point" in t.column_names
    assert sorted(set(t.column("learning.epsilon").to_pylist())) == [0.05, 0.2]
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] is True and m["command"] == "sweep"
    assert m["cluster"] == {"scheduler": "LocalCluster", "workers": 1, "threads": 1}
    assert m["units"] == 8 and len(m["finished"]) == 8  # 2 points x 2 modes x 2 runs, one run per unit
    assert m["provenance"] == provenance() and m["provenance"]["packages"]["dask"] and m["wall_s"] > 0
    assert m["sweep"]["axes"] == [{"keys": ["learning.epsilon"], "from": "<command line>",
                                   "values": [[0.05], [0.2]]}]
    for name in ("summary.csv", "sweep-learning.epsilon.png", "sweep-learning.epsilon.pdf",
                 "sweep-learning.epsilon.csv"):
        assert (out / name).stat().st_size > 0, name
    assert "wrote episodes.parquet (120 rows, 2 points x 2 modes)" in r.stdout and r.stderr == ""


def test_the_plan_is_what_the_sweep_runs_and_starts_no_cluster(epsilon_sweep, tmp_path):
    """``--plan``: the units the real sweep above ran, every point's values, exit 0, and nothing written."""
    out, _ = epsilon_sweep
    m = json.loads((out / "manifest.json").read_text())
    r = run_main("sweep", *EPSILON_SWEEP, "--workers", "1", "--batch", "1", "--plan", "--out", tmp_path / "plan")
    assert (r.returncode, r.stderr) == (0, "")
    assert r.stdout.splitlines() == [
        f"ok: <command line>: 2 points x 2 modes (0, 4) = 8 runs, 24 episodes, in {m['units']} units of work on a "
        "LocalCluster of 1 worker",
        "point 0: learning.epsilon=0.05", "point 1: learning.epsilon=0.2"]
    assert not (tmp_path / "plan").exists()
    r = run_main("sweep", *EPSILON_SWEEP, "--plan", "--scheduler", "tcp://127.0.0.1:1", "--out", tmp_path / "plan")
    assert r.returncode == 0 and "in 4 units of work as cut for 1 worker" in r.stdout  # nothing connected to


def _csv_rows(path: Path) -> list[list[str]]:
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_each_point_equals_uavsim_run_of_that_point(epsilon_sweep, tmp_path):
    out, _ = epsilon_sweep
    df = uavsim.load_sweep(out)
    calls = [(eps, mode) for eps in ("0.05", "0.2") for mode in (0, 4)]
    with ThreadPoolExecutor(4) as pool:
        runs = list(pool.map(lambda c: run_cli("run", "--mode", c[1], "--set", f"learning.epsilon={c[0]}",
                                               "--runs", 2, "--episodes", 3, "--steps", 60, "--quiet",
                                               "--out", tmp_path / f"{c[0]}-{c[1]}"), calls))
    for (eps, mode), r in zip(calls, runs):
        assert r.returncode == 0, r.stderr
        header, *rows = _csv_rows(tmp_path / f"{eps}-{mode}" / "episodes.csv")
        mine = df[(df["learning.epsilon"] == float(eps)) & (df["mode"] == str(mode))][header]
        # As episodes.csv writes them: floats by repr (round-trip exact), the rest as text.
        assert [[repr(v) if isinstance(v, float) else str(v) for v in row] for row in
                mine.itertuples(index=False)] == rows


def test_the_dataset_does_not_depend_on_workers_or_unit_cut(epsilon_sweep, client, tmp_path):
    out, _ = epsilon_sweep
    spec = build(None, EPSILON_SWEEP[1:2], None, [0, 4], RunOptions(runs=2, episodes=3, steps=60).overrides())
    manifest = run_sweep(spec, tmp_path, client=client)  # 2 workers, both runs of a point and mode in one unit
    assert manifest["cluster"]["workers"] == 2 and manifest["units"] == 4
    assert uavsim.load_sweep(tmp_path).equals(uavsim.load_sweep(out))


def test_sweep_resume_is_idempotent(epsilon_sweep, tmp_path):
    """sweep --resume succeeds where a retrying job script meets it: nothing ran yet, or all of it."""
    out, _ = epsilon_sweep
    fresh = tmp_path / "fresh"
    args = ["sweep", *EPSILON_SWEEP, "--workers", "1", "--batch", "1", "--quiet", "--resume", "--out", fresh]
    r = run_cli(*args)  # no folder: it runs from the start
    assert r.returncode == 0, r.stderr
    assert uavsim.load_sweep(fresh).equals(uavsim.load_sweep(out))
    assert json.loads((fresh / "manifest.json").read_text())["resumed"] is False
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(fresh.rglob("*")) if p.is_file()}
    r = run_main(*args)  # complete: exit 0, one line, nothing rewritten, no cluster started
    assert (r.returncode, r.stderr) == (0, "")
    assert r.stdout == (f"uavsim: {fresh}: the sweep is complete, with the same scenario: nothing to resume, "
                        "nothing rewritten\n")
    other = [a if a != "learning.epsilon=0.05,0.2" else "learning.epsilon=0.05,0.3" for a in args]
    r = run_main(*other)  # other points: refused
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: {fresh / 'manifest.json'}: values_sha256: differs from "
                                           "the finished sweep's; resume with the same sweep, scenario, options "
                                           "and modes\n")
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(fresh.rglob("*")) if p.is_file()} == before
    # The Python entry point with resume=True returns the finished dataset as it is.
    df = uavsim.run_sweep(fresh, {"learning.epsilon": [0.05, 0.2]}, modes=[0, 4], runs=2, episodes=3, steps=60,
                          batch=1, resume=True)
    assert df.equals(uavsim.load_sweep(out))


def test_the_python_entry_point_gives_the_same_dataset(epsilon_sweep, client, tmp_path):
    out, _ = epsilon_sweep
    df = uavsim.run_sweep(tmp_path, {"learning.epsilon": [0.05, 0.2]}, modes=[0, 4], runs=2, episodes=3, steps=60,
                          client=client)
    assert df.equals(uavsim.load_sweep(out))


def test_summary_holds_mean_and_ci_per_point_and_mode(epsilon_sweep):
    import numpy as np
    from scipy import stats

    out, _ = epsilon_sweep
    rows = list(csv.DictReader(open(out / "summary.csv", newline="")))
    assert [(r["point"], r["learning.epsilon"], r["mode"]) for r in rows] == [
        ("0", "0.05", "0"), ("0", "0.05", "4"), ("1", "0.2", "0"), ("1", "0.2", "4")]
    df = uavsim.load_sweep(out)
    one = df[(df["point"] == 1) & (df["mode"] == "0")]
    per_run = one.groupby(["run", "episode"])["throughput"].sum().groupby("run").mean().to_numpy()
    half = stats.t.ppf(0.975, 1) * per_run.std(ddof=1) / np.sqrt(2)
    row = rows[2]
    assert float(row["sum_throughput_mean"]) == pytest.approx(per_run.mean(), rel=1e-12)
    assert float(row["sum_throughput_ci95"]) == pytest.approx(half, rel=1e-12)
    relay = one[one["role"] == "relay"].groupby("run")["lifetime"].mean().to_numpy()
    assert float(row["network_lifetime_mean"]) == pytest.approx(relay.mean(), rel=1e-12)
    assert row["runs"] == "2"
    # The axis figure's table: with one axis, its value's samples are that point's runs.
    drawn = [r for r in csv.DictReader(open(out / "sweep-learning.epsilon.csv", newline=""))
             if (r["value"], r["mode"], r["metric"]) == ("0.2", "0", "sum_throughput")]
    assert len(drawn) == 1 and float(drawn[0]["mean"]) == float(row["sum_throughput_mean"])
    assert float(drawn[0]["ci95_high"]) == pytest.approx(per_run.mean() + half, rel=1e-12)


def test_a_progress_bar_counts_the_units_on_a_terminal(tmp_path):
    from conftest import run_on_terminal

    code, seen = run_on_terminal("sweep", "--sweep", "learning.epsilon=0.05,0.2", "--runs", 1, "--episodes", 1,
                                 "--steps", 20, "--workers", 1, "--out", tmp_path)
    assert code == 0
    # tqdm redraws at most every 0.1 s: the first finished unit is drawn, the second may not be.
    assert b"0/2 [" in seen and (b"1/2 [" in seen or b"2/2 [" in seen) and b"unit/s" in seen


def test_results_to_pandas_and_run_format_parquet(tmp_path):
    res = uavsim.simulate(None, runs=2, episodes=2, steps=30)
    df = res.to_pandas()
    assert list(df.columns) == list(res.columns) and len(df) == 2 * 2 * 5
    assert df["throughput"].tolist() == [row[res.columns.index("throughput")] for row in res.sorted_rows()]
    r = run_cli("run", "--runs", 2, "--episodes", 2, "--steps", 30, "--format", "parquet", "--quiet",
                "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "episodes.csv").exists()
    assert pq.read_table(tmp_path / "episodes.parquet").to_pandas().equals(df)


def units_recorded(out: Path) -> int:
    """How many finished units the journal of a sweep in progress records (whole lines only)."""
    try:
        return (out / ".units.jsonl").read_text().count("\n")
    except FileNotFoundError:
        return 0


def _processing_worker(client, timeout: float = 600) -> str:
    """The address of a worker in the middle of a unit (waits for one)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for addr, keys in client.processing().items():
            if any(str(k).startswith("uavsim-unit-") for k in keys):
                return addr
        time.sleep(0.02)
    raise AssertionError("no unit started")


def test_a_worker_killed_mid_unit_is_replaced_and_the_dataset_is_unchanged(client, long_reference, tmp_path):
    pids = client.run(os.getpid)
    outcome = {}

    def sweep():
        try:
            outcome["manifest"] = run_sweep(_long_sweep(), tmp_path, client=client, batch=1)
        except BaseException as exc:  # reported by the assertion below
            outcome["error"] = exc

    thread = threading.Thread(target=sweep)
    thread.start()
    victim = _processing_worker(client)
    time.sleep(0.2)  # well inside the unit (about half a second)
    assert client.processing()[victim], "the unit finished before the kill"
    os.kill(pids[victim], signal.SIGKILL)
    thread.join(120)
    assert "error" not in outcome, outcome.get("error")
    assert victim not in client.run(os.getpid)  # the worker really died (its nanny started a new one)
    assert outcome["manifest"]["complete"] is True
    assert uavsim.load_sweep(tmp_path).equals(long_reference)


def test_sigterm_then_resume_gives_the_same_dataset(long_reference, tmp_path):
    # hold_after: each worker holds at its fourth episode (the first of its second unit) until it is killed, so the
    # sweep cannot finish before the signal, however fast or busy the host; the resume runs without the variable.
    args = ["sweep", "--sweep", "learning.epsilon=0.05,0.2", "--modes", "0,4", "--runs", "2", "--episodes", "3",
            "--steps", "20000", "--batch", "1", "--workers", "2", "-p", "hold_after", "--quiet", "--out", str(tmp_path)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES), os.environ.get("PYTHONPATH", "")]),
           "UAVSIM_HOLD_AFTER": "3"}
    proc = subprocess.Popen([str(Path(sys.executable).parent / "uavsim"), *args], env=env, stderr=subprocess.PIPE,
                            text=True)
    try:
        manifest = tmp_path / "manifest.json"
        # Wait for the event (a first unit in the journal), however loaded the host.
        deadline = time.monotonic() + 600
        while not units_recorded(tmp_path) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None and units_recorded(tmp_path), "the sweep ended, or recorded no unit in 600 s"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)  # a generous limit: the stop itself is not timed here
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    first, *rest = err.strip().splitlines()
    assert first == ("uavsim: interrupted; only complete files were written, and manifest.json lists the finished "
                     "runs: continue with --resume")
    # On a loaded host the cluster's shutdown can outlast the watchdog's grace (uavsim.engine.interrupt.GRACE_S); after
    # its forced exit Python's multiprocessing resource tracker frees the cluster's semaphores and says so.
    assert all("resource_tracker" in line for line in rest), err
    m = json.loads(manifest.read_text())
    kept = units_recorded(tmp_path)
    assert m["complete"] is False and m["finished"] == ".units.jsonl" and 1 <= kept < 8
    changed = run_cli(*[a if a != "learning.epsilon=0.05,0.2" else "learning.epsilon=0.05,0.3" for a in args],
                      "--resume")
    assert (changed.returncode, changed.stderr) == (2, f"uavsim: error: {manifest}: values_sha256: differs from the "
                                                       "interrupted sweep's; resume with the same sweep, scenario, "
                                                       "options and modes\n")
    # A recorded unit changed since: one warning, its runs simulated again; a unit file nobody recorded: removed.
    first = json.loads((tmp_path / ".units.jsonl").read_text().splitlines()[0])["file"]
    unit = tmp_path / "episodes.parquet" / first
    unit.write_bytes(unit.read_bytes()[:-1] + b"\0")
    (tmp_path / "episodes.parquet" / "point-00001-mode-9-runs-0-0.parquet").write_bytes(unit.read_bytes())
    r = run_cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    assert r.stderr == (f"uavsim: warning: {unit}: missing or changed since it was recorded; its runs are "
                        "simulated again\n")
    kept -= 1
    m2 = json.loads(manifest.read_text())
    assert m2["complete"] is True and m2["resumed"] is True and m2["units_this_time"] == 8 - kept
    assert uavsim.load_sweep(tmp_path).equals(long_reference)


def test_bench_sweep_reports_overhead_and_speedup():
    r = run_cli("bench", "--sweep", "--quick", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["overhead"]["units"] == 20 and d["overhead"]["workers"] == 1
    assert (d["one_worker"]["units"], d["two_workers"]["units"], d["two_workers"]["workers"]) == (10, 10, 2)
    assert 0 < d["overhead"]["compute_s"] < d["overhead"]["units_wall_s"]
    assert d["overhead"]["overhead_ms_per_unit"] > 0
    assert d["speedup"] == d["one_worker"]["units_wall_s"] / d["two_workers"]["units_wall_s"]
    assert 0 < d["host_reference_s"] < 10 and len(d["load_average_before"]) == 3


def test_a_swept_strategy_labels_rows_as_compare_and_draws_one_line_per_mode(client, tmp_path):
    spec = build(None, ["strategies.relay=random,max-residual-energy"], None, [0, 4], RunOptions(runs=2, episodes=2, steps=40).overrides())
    run_sweep(spec, tmp_path, client=client)
    df = uavsim.load_sweep(tmp_path)
    assert sorted(set(zip(df["strategies.relay"], df["mode"]))) == [
        ("max-residual-energy", "0+relay=max-residual-energy"), ("max-residual-energy", "4+relay=max-residual-energy"),
        ("random", "0+relay=random"), ("random", "4+relay=random")]
    one = df[df["mode"] == "0+relay=random"].drop(columns=["point", "strategies.relay"]).reset_index(drop=True)
    expected = uavsim.compare(None, modes=(0,), runs=2, episodes=2, steps=40, sets={"strategies.relay": "random"})
    assert one.equals(expected.to_pandas())
    drawn = list(csv.DictReader(open(tmp_path / "sweep-strategies.relay.csv", newline="")))
    assert {r["mode"] for r in drawn} == {"0", "4"} and len(drawn) == 2 * 2 * 4  # values x modes x metrics


def test_a_sweep_file_with_zipped_axes_and_a_base(client, tmp_path):
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "base.toml").write_text("runs = 3\nepisodes = 2\nsteps = 30\n[world]\ngrid = 36\n")
    path = tmp_path / "sweeps" / "sweep.toml"
    path.write_text('scenario = "../base.toml"\nmodes = [0, 4]\nruns = 1\n[base]\nseed = 7\n'
                    '[axes]\nlearning = {epsilon = [0.05, 0.2]}\n'
                    '[[zip]]\n"uav.count" = [5, 10]\n"world.regions" = [9, 16]\n')
    spec = build(str(path), ["learning.alpha=0.1,0.3"], None, None, RunOptions(episodes=1).overrides())
    assert [(p.values["learning.epsilon"], p.values["uav.count"], p.values["world.regions"],
             p.values["learning.alpha"]) for p in spec.points][:3] == [
        (0.05, 5, [3, 3], 0.1), (0.05, 5, [3, 3], 0.3), (0.05, 10, [4, 4], 0.1)]
    assert len(spec.points) == 8 and spec.modes == [0, 4]
    s = spec.points[2].session.scenario
    assert (s.runs, s.episodes, s.steps, s.seed, s.world.grid) == (1, 1, 30, 7, (36, 36))
    manifest = run_sweep(spec, tmp_path / "out", client=client)
    assert manifest["sweep"]["axes"][1] == {"keys": ["uav.count", "world.regions"], "from": str(path),
                                            "values": [[5, [3, 3]], [10, [4, 4]]]}
    df = uavsim.load_sweep(tmp_path / "out")
    assert len(df) == 2 * 2 * (5 + 10) * 2 * 1  # epsilon x alpha x UAVs of the zipped points x modes x episodes
    assert df[df["uav.count"] == 10]["world.regions"].map(list).tolist()[0] == [4, 4]
    for stem in ("sweep-learning.epsilon", "sweep-uav.count+world.regions", "sweep-learning.alpha"):
        assert (tmp_path / "out" / f"{stem}.png").is_file() and (tmp_path / "out" / f"{stem}.pdf").is_file()
