"""``--scheduler``: a real ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, started as a user would.

The processes run in their own sessions and are always ended (their whole
process groups), even when a test fails. The module's cluster has two
single-threaded workers whose ``PYTHONPATH`` lacks the test plugins; the
scheduler-loss test starts a cluster of its own (it kills its scheduler).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from conftest import EXAMPLES, run_cli, start_scheduler
from test_sweep import units_recorded
import uavsim

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it

BIN = Path(sys.executable).parent
EPSILON_SWEEP = ["--sweep", "learning.epsilon=0.05,0.2", "--modes", "0,4", "--runs", "2", "--episodes", "3",
             "--steps", "60"]


def _end(procs) -> None:
    for p in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=5)


@contextlib.contextmanager
def dask_cluster(workers: int, pythonpath: str = "", worker_env: dict | None = None):
    """``dask scheduler`` and ``workers`` x ``dask worker`` on 127.0.0.1; yields (address, processes).

    The scheduler says where it listens (:func:`conftest.start_scheduler`); then the wait is for the workers,
    never a race with the host's speed. ``worker_env``: more environment variables of the workers."""
    from distributed import Client

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DASK_SCHEDULER_ADDRESS")}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    procs = []
    with tempfile.TemporaryDirectory() as folder:
        where = Path(folder) / "scheduler.json"
        try:
            common = dict(env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                          cwd="/")
            scheduler, address = start_scheduler(where, "--dashboard-address", ":0", **common)
            procs.append(scheduler)
            for k in range(workers):
                procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1",
                                               "--dashboard-address", ":0", "--name", f"w{k}"],
                                              **{**common, "env": {**env, **(worker_env or {})}}))
            with Client(address, timeout="60s", set_as_default=False) as c:
                c.wait_for_workers(workers, timeout=600)  # their start, however loaded the host
            yield address, procs
        finally:
            _end(procs)


@pytest.fixture(scope="module")
def scheduler():
    with dask_cluster(2) as (address, _):
        yield address


def test_a_sweep_on_a_remote_cluster_gives_the_rows_of_a_local_one(scheduler, tmp_path):
    remote = run_cli("sweep", *EPSILON_SWEEP, "--scheduler", scheduler, "--out", tmp_path / "remote")
    local = run_cli("sweep", *EPSILON_SWEEP, "--out", tmp_path / "local")
    assert remote.returncode == 0 and remote.stderr == "", remote.stderr
    assert local.returncode == 0, local.stderr
    a, b = uavsim.load_sweep(tmp_path / "remote"), uavsim.load_sweep(tmp_path / "local")
    assert len(a) == 120 and "learning.epsilon" in a.columns
    assert a.equals(b)
    m = json.loads((tmp_path / "remote" / "manifest.json").read_text())
    assert m["cluster"] == {"scheduler": scheduler, "workers": 2, "threads": 2}


def test_the_environment_variable_names_the_scheduler(scheduler, tmp_path):
    r = run_cli("sweep", "--sweep", "learning.alpha=0.1,0.2", "--runs", 1, "--episodes", 1, "--steps", 20,
                "--quiet", "--out", tmp_path, env_extra={"DASK_SCHEDULER_ADDRESS": scheduler})
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert m["cluster"]["scheduler"] == scheduler and m["complete"] is True
    assert pq.read_table(tmp_path / "episodes.parquet").num_rows == 2 * 5


def test_run_and_compare_on_the_cluster_write_the_same_bytes(scheduler, tmp_path):
    args = ["compare", "--modes", "0,4", "--runs", "3", "--episodes", "2", "--steps", "40", "--quiet"]
    local = run_cli(*args, "--out", tmp_path / "local")
    remote = run_cli(*args, "--scheduler", scheduler, "--out", tmp_path / "remote")
    assert local.returncode == 0 and remote.returncode == 0, remote.stderr
    for name in ("episodes.csv", "events.csv", "allocations.csv", "sum_throughput.csv"):
        assert (tmp_path / "remote" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    run = run_cli("run", "--runs", "2", "--episodes", "2", "--steps", "40", "--quiet", "--scheduler", scheduler,
                  "--out", tmp_path / "run")
    assert run.returncode == 0, run.stderr
    assert uavsim.simulate(None, runs=2, episodes=2, steps=40).csv_text() == \
        (tmp_path / "run" / "episodes.csv").read_text()
    refused = run_cli("run", "--positions", "--scheduler", scheduler, "--out", tmp_path / "positions")
    assert (refused.returncode, refused.stderr) == (2, "uavsim: error: <command line>: --positions: is recorded by "
                                                       "this process's plugins: not with --scheduler\n")


def test_workers_without_the_plugins_are_refused_before_any_work(scheduler, tmp_path):
    r = run_cli("sweep", "--sweep", "learning.alpha=0.1", "-p", "energy_used", "--scheduler", scheduler,
                "--out", tmp_path / "out")
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"uavsim: error: {scheduler}: workers: worker tcp://127.0.0.1:")
    assert "cannot load the plugins (energy_used): PluginError: <command line>: -p energy_used: could not be " \
        "imported: No module named 'energy_used'" in r.stderr
    assert not (tmp_path / "out").exists()
    run = run_cli("run", "-p", "energy_used", "--scheduler", scheduler, "--out", tmp_path / "run")
    assert run.returncode == 2 and run.stderr.splitlines()[0].startswith(f"uavsim: error: {scheduler}: workers: ")
    assert not (tmp_path / "run").exists()


def test_a_lost_scheduler_is_one_line_and_resume_continues(tmp_path):
    # hold_after: the worker holds at its fourth episode (the first of its second unit) until it is killed, so
    # the sweep cannot finish before the scheduler is lost, however fast or busy the host.
    args = ["sweep", "--sweep", "learning.epsilon=0.05,0.2", "--modes", "0,4", "--runs", "2", "--episodes", "3",
            "--steps", "20000", "--batch", "1", "-p", "energy_used", "-p", "hold_after", "--quiet", "--out",
            str(tmp_path)]
    env = {**os.environ, "PYTHONPATH": str(EXAMPLES)}
    with dask_cluster(1, pythonpath=str(EXAMPLES), worker_env={"UAVSIM_HOLD_AFTER": "3"}) as (address, procs):
        proc = subprocess.Popen([str(BIN / "uavsim"), *args, "--scheduler", address], env=env,
                                stderr=subprocess.PIPE, text=True)
        try:
            manifest = tmp_path / "manifest.json"
            deadline = time.monotonic() + 600
            while time.monotonic() < deadline and proc.poll() is None:
                if units_recorded(tmp_path):
                    break
                time.sleep(0.05)
            os.killpg(procs[0].pid, signal.SIGKILL)  # the scheduler
            _, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 1, err
    assert err.startswith(f"uavsim: error: lost the Dask scheduler {address} (") and len(err.splitlines()) == 1, err
    assert err.rstrip().endswith("finished runs are kept: continue with --resume")
    m = json.loads(manifest.read_text())
    kept = units_recorded(tmp_path)
    assert m["complete"] is False and m["finished"] == ".units.jsonl" and 1 <= kept < 8
    r = run_cli(*args, "--resume")  # on a LocalCluster this time: the units do not depend on where they ran
    assert r.returncode == 0, r.stderr
    df = uavsim.load_sweep(tmp_path)
    assert len(df) == 2 * 2 * 2 * 3 * 5
    assert (df["energy_used"] == df["energy_start"] - df["energy_end"]).all()
    assert sorted(df.groupby(["point", "mode", "run"]).size().tolist()) == [15] * 8


def test_a_worker_with_another_uavsim_version_is_refused(tmp_path):
    import shutil

    import uavsim.version

    # Another install of uavsim, found first on the workers' PYTHONPATH: a copy whose version differs.
    shutil.copytree(Path(uavsim.__file__).parent, tmp_path / "uavsim", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "uavsim" / "version.py").write_text('__version__ = "0.0.1-other"\n')
    with dask_cluster(1, pythonpath=str(tmp_path)) as (address, _):
        r = run_cli("sweep", "--sweep", "learning.alpha=0.1", "--scheduler", address, "--out", tmp_path / "out")
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"uavsim: error: {address}: workers: worker tcp://127.0.0.1:")
    assert r.stderr.endswith(f" runs uavsim 0.0.1-other, this process {uavsim.version.__version__}: install the "
                             "same version on every worker\n")
    assert not (tmp_path / "out").exists()


def test_a_worker_on_another_kind_of_cpu_gets_one_warning_line_and_the_same_rows(tmp_path):
    # A worker whose numpy dispatches no AVX2 code, as on an older CPU: warned about, not refused, and
    # its rows are those of this process (the results do not depend on the CPU).
    from uavsim.io.provenance import provenance

    found = provenance()["numpy_simd"]["found"]
    if "X86_V3" not in found:
        pytest.skip("this CPU has no X86_V3 (AVX2) dispatch to switch off on a worker")
    with dask_cluster(1, worker_env={"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"}) \
            as (address, _):
        r = run_cli("sweep", *EPSILON_SWEEP, "--scheduler", address, "--quiet", "--out", tmp_path / "other")
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavsim: warning: worker tcp://127.0.0.1:")
    assert f" differs from this process: numpy_simd.found none -> {' '.join(found)}; numpy_simd.not_found " in lines[0]
    assert lines[0].endswith(f" -> {' '.join(provenance()['numpy_simd']['not_found']) or 'none'} "
                             "(worker -> this process)")
    here = run_cli("sweep", *EPSILON_SWEEP, "--workers", "1", "--quiet", "--out", tmp_path / "here")
    assert here.returncode == 0 and here.stderr == ""
    assert uavsim.load_sweep(tmp_path / "other").equals(uavsim.load_sweep(tmp_path / "here"))

