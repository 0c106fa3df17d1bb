"""``uavsim sweep --plan`` refuses what the sweep refuses, and the sweep refuses it before a cluster or OUT exists.

Each refusal goes through :func:`uavsim.cli.main` twice, with ``--plan`` and without: the same one line, exit 2,
no output folder, and the sweep's cluster is never asked for (``connect`` is replaced by one that fails the test).
The plan's own faults (a stop, a full disk) go through the console script, in a process of their own.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import EXAMPLES, run_main

CL = "<command line>"
NO_POLICY = ("plugin.plugin-policy.name: no plugin registered a policy: load one with -p MODULE (a module whose "
             "uavsim_policies hook returns uavsim.Policy objects)")
SMALL = ["--runs", "1", "--episodes", "1", "--steps", "5"]


@pytest.fixture
def no_cluster(monkeypatch):
    """The sweep's cluster: asking for one fails the test."""
    from uavsim.sweep import cluster

    def connect(*args, **kwargs):
        raise AssertionError("a cluster was started for a sweep that is refused")

    monkeypatch.setattr(cluster, "connect", connect)


def both(tmp_path, *args):
    """``uavsim sweep ARGS --out OUT`` with and without ``--plan``: each result, and whether OUT was made."""
    out = tmp_path / "out"
    results = []
    for plan in (["--plan"], []):
        results.append(run_main("sweep", *args, *plan, "--out", out))
        assert not out.exists(), f"{out} was created by sweep {' '.join(map(str, args))} {' '.join(plan)}"
    return results


def sweep_file(tmp_path, text: str) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    return path


def refused(tmp_path, line: str, *args) -> None:
    for r in both(tmp_path, *args):
        assert (r.returncode, r.stdout, r.stderr) == (2, "", f"uavsim: error: {line}\n")


def test_mode_6_without_a_policy_is_refused_by_the_plan_and_the_sweep(tmp_path, no_cluster):
    path = sweep_file(tmp_path, 'modes = [6]\nruns = 1\n[base]\nepisodes = 1\nsteps = 5\n'
                                '[axes]\n"learning.epsilon" = [0.05, 0.2]\n')
    refused(tmp_path, f"{path}: modes: mode 6: {NO_POLICY} (at point 1 of 2: learning.epsilon=0.05)", path)
    refused(tmp_path, f"{CL}: --modes: mode 6: {NO_POLICY} (at point 1 of 1: learning.epsilon=0.1)",
            "--sweep", "learning.epsilon=0.1", "--modes", "0,6", *SMALL)


def test_the_policys_name_is_resolved_at_every_point(tmp_path, no_cluster):
    two = "several policies are registered (linear, linear-box): name one"
    refused(tmp_path, f"{CL}: --modes: mode 6: plugin.plugin-policy.name: {two} (at point 1 of 1: learning.epsilon=0.1)",
            "--sweep", "learning.epsilon=0.1", "--modes", "6", "-p", "linear_policy", *SMALL)
    nosuch = "no policy named 'nosuch' is registered (registered: linear, linear-box)"
    refused(tmp_path, f"{CL}: plugin.plugin-policy.name: mode 6: {nosuch} (at point 2 of 2: "
                      "plugin.plugin-policy.name='nosuch')",
            "--sweep", "plugin.plugin-policy.name=linear,nosuch", "--modes", "6", "-p", "linear_policy", *SMALL)
    refused(tmp_path, f"{CL}: plugin.plugin-policy.name: mode 6: {nosuch} (at point 1 of 1: learning.epsilon=0.1)",
            "--sweep", "learning.epsilon=0.1", "--set", "plugin.plugin-policy.name=nosuch", "--modes", "6",
            "-p", "linear_policy", *SMALL)


def test_a_named_policy_at_every_point_is_planned(tmp_path):
    """The control: each point names a registered policy, and the plan says ok without writing anything."""
    out = tmp_path / "out"
    r = run_main("sweep", "--sweep", "plugin.plugin-policy.name=linear,linear-box", "--modes", "6", "-p",
                 "linear_policy", *SMALL, "--plan", "--out", out)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.splitlines() == [
        f"ok: {CL}: 2 points x 1 mode (6) = 2 runs, 2 episodes, in 2 units of work on a LocalCluster of "
        f"{os.cpu_count()} worker{'s' * (os.cpu_count() != 1)}",
        "point 0: plugin.plugin-policy.name='linear'", "point 1: plugin.plugin-policy.name='linear-box'"]
    assert not out.exists()


def test_a_strategy_that_needs_a_file_is_refused_by_the_plan(tmp_path, no_cluster):
    path = sweep_file(tmp_path, 'modes = [0, 5]\n[axes]\n"learning.epsilon" = [0.1]\n')
    refused(tmp_path, f"{path}: modes: mode 5: plugin.policy.path: the policy strategy needs a policy file: set "
                      "plugin.policy.path (a .npz, see docs/howto/train-agent.md#mode-5)", path)


def test_a_billion_points_are_refused_on_their_memory_before_one_is_built(tmp_path, no_cluster):
    """10^9 points under --max-points 10^20: the point list's estimate, not 4 GB of points, refuses them."""
    values = ",".join(str(k / 1000) for k in range(1, 1001))
    args = ["--sweep", "seed=" + ",".join(map(str, range(1, 1001))), "--sweep", f"learning.alpha={values}",
            "--sweep", f"learning.gamma={values}", "--max-points", str(10**20), "--max-memory", "1G"]
    for r in both(tmp_path, *args):
        assert r.returncode == 2 and r.stdout == "" and len(r.stderr.splitlines()) == 1, r.stderr
        assert r.stderr.startswith(f"uavsim: error: {CL}: points: 1000 x 1000 x 1000 = 1000000000 points need "
                                   "about "), r.stderr
        assert r.stderr.endswith(" each, held while the sweep runs), more than --max-memory 1.0 GiB; give fewer "
                                 "values\n"), r.stderr


def test_the_point_lists_estimate_is_each_points_cost_times_the_points(tmp_path):
    """The figure in the refusal is the points' count times one point's measured size."""
    import re

    from uavsim.sweep.spec import point_bytes

    units = {"B": 1, "KiB": 1024, "MiB": 1024**2, "GiB": 1024**3, "TiB": 1024**4}

    def size(text: str) -> float:
        number, unit = text.split()
        return float(number) * units[unit]

    r = run_main("sweep", "--sweep", "seed=" + ",".join(map(str, range(1, 201))), "--runs", "1",
                 "--max-memory", "1M", "--plan", "--out", tmp_path / "out")
    assert r.returncode == 2, r.stderr
    need, each = re.search(r"need about (.+) of memory in this process \((.+) each,", r.stderr).groups()
    per = point_bytes(None, {"runs": 1}, [], [0])
    assert abs(size(each) - per) < 0.1 * per  # measured again: allocations differ by a few hundred bytes
    assert abs(size(need) - 200 * size(each)) <= 0.01 * size(need)


@pytest.mark.parametrize("make, line", [
    (lambda d: (d / "f").write_text("x") and d / "f", "{out} is a file, not a folder"),
    (lambda d: (d / "f").write_text("x") and d / "f" / "sub", "{out} lies below {d}/f, which is a file, not a folder"),
    (lambda d: (d / "o" / "summary.csv").mkdir(parents=True) or d / "o",
     "{out}/summary.csv is a folder, where uavsim writes a file"),
    (lambda d: (d / "o").mkdir() or (d / "o" / "episodes.parquet").write_text("x") and d / "o",
     "{out}/episodes.parquet is a file, where uavsim writes the dataset; remove it"),
], ids=["a file", "below a file", "a folder at summary.csv", "a file at the dataset"])
def test_an_output_folder_the_sweep_refuses_is_refused_by_the_plan(tmp_path, no_cluster, make, line):
    d = tmp_path / "where"
    d.mkdir()
    out = make(d)
    before = sorted(p.relative_to(d) for p in d.rglob("*"))
    for plan in (["--plan"], []):
        r = run_main("sweep", "--sweep", "learning.epsilon=0.1", *SMALL, *plan, "--out", out)
        assert (r.returncode, r.stdout, r.stderr) == (2, "", f"uavsim: error: {CL}: --out: "
                                                             f"{line.format(out=out, d=d)}\n")
        assert sorted(p.relative_to(d) for p in d.rglob("*")) == before


def console(*args, path=(), **popen) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([*map(str, path), str(EXAMPLES),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([str(Path(sys.executable).parent / "uavsim"), *map(str, args)], env=env,
                          stderr=subprocess.PIPE, text=True, timeout=600, **popen)


def test_a_plan_written_to_a_full_disk_is_one_line_and_exit_1(tmp_path):
    """/dev/full answers every write with ENOSPC, as a full disk does."""
    with open("/dev/full", "w") as full:
        r = console("sweep", "--sweep", "learning.epsilon=0.1,0.2", *SMALL, "--plan", "--out", tmp_path / "out",
                    stdout=full)
    assert (r.returncode, r.stderr) == (1, "uavsim: error: <stdout>: cannot write the plan (No space left on device)\n")
    assert not (tmp_path / "out").exists()


def test_a_stop_during_the_plan_says_nothing_was_started(tmp_path):
    """SIGTERM while the points are checked (sent by a plugin's check of the first point, so that it comes in
    the plan for certain): the message has no --resume, since no folder was written."""
    (tmp_path / "stops_itself.py").write_text(
        "import os, signal\nfrom uavsim import hookimpl\n\n\n@hookimpl\ndef uavsim_configure(scenario, source):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n", encoding="utf-8")
    r = console("sweep", "--sweep", "learning.epsilon=0.1,0.2", *SMALL, "-p", "stops_itself", "--plan",
                "--out", tmp_path / "out", stdout=subprocess.PIPE, path=[tmp_path])
    assert (r.returncode, r.stdout, r.stderr) == (128 + signal.SIGTERM, "",
                                                  "uavsim: interrupted; no half-written file was left\n")
    assert "--resume" not in r.stderr and not (tmp_path / "out").exists()
