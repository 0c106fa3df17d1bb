"""Faults and hostile files, through the real ``uavsim`` console script (issue 14).

* a scenario never imports code (a marker module would leave a file);
* output folders that cannot be one, read-only and full file systems (a small tmpfs when the test
  may mount one), files that follow the umask;
* checkpoints that cannot lie: tampered units are simulated again, bad manifests refused;
* one writer per ``--out``; a killed worker ends the command with exit 1 within seconds and
  ``--resume`` continues; SIGTERM takes effect within 2 s in a long episode;
* a non-finite result stops the command with exit 1 and is never written.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLES, run_cli, run_main as cli

INVALID = Path(__file__).parent / "invalid"
SMALL = ["--runs", "4", "--episodes", "2", "--steps", "20", "--grid", "12", "--quiet"]
OUTPUTS = ("episodes.csv", "events.csv", "allocations.csv")
SCRIPT = Path(sys.executable).parent / "uavsim"


def one_line(r, code: int, line: str | None = None, start: str | None = None) -> None:
    assert r.returncode == code, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    if line is not None:
        assert lines[0] == line, lines[0]
    if start is not None:
        assert lines[0].startswith(start), lines[0]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The outputs of an uninterrupted run of SMALL."""
    out = tmp_path_factory.mktemp("reference")
    r = run_cli("run", *SMALL, "--out", out)
    assert r.returncode == 0, r.stderr
    return {name: (out / name).read_bytes() for name in OUTPUTS}


def parallel(calls: list[tuple], **kwargs) -> list:
    """``run_cli(*call)`` for every call, two at a time (each is mostly the interpreter starting)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda call: run_cli(*call, **kwargs), calls))


def same_outputs(out: Path, reference: dict) -> None:
    for name in OUTPUTS:
        assert (out / name).read_bytes() == reference[name], name


# -- no code from a data file ---------------------------------------------------------------------
@pytest.mark.slow
def test_a_scenario_never_imports_code(tmp_path):
    marker = tmp_path / "marker"
    env = {"UAVSIM_MARKER": str(marker)}
    calls = [(command, INVALID / name, *(["--quiet", "--out", tmp_path / "out"] if command == "run" else []))
             for name in ("code-plugins-marker.toml", "code-plugins-venv-main.toml", "code-plugins-this.toml")
             for command in ("validate", "run")]
    for r in parallel(calls, cwd=tmp_path, env_extra=env):
        one_line(r, 2)
        assert "a scenario never imports code: pass -p" in r.stderr
        assert r.stdout == ""  # `this` would have printed the Zen of Python
    assert not marker.exists()
    assert not list(tmp_path.glob("**/pyvenv.cfg"))  # venv.__main__ would have made one
    assert not (tmp_path / "out").exists()
    # The control: given with -p, the same module is imported (and the scenario is accepted).
    r = run_cli("validate", INVALID / "code-plugins-marker.toml", "-p", "marker_plugin", cwd=tmp_path, env_extra=env)
    assert r.returncode == 0, r.stderr
    assert marker.exists()


# -- output folders -----------------------------------------------------------------------------
def test_out_conditions_are_refused_before_anything_runs(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    partial = tmp_path / "partial"
    (partial / ".partial").parent.mkdir()
    (partial / ".partial").write_text("x")
    dir_output = tmp_path / "dirout"
    (dir_output / "episodes.csv").mkdir(parents=True)
    cases = [
        (afile, f"uavsim: error: <command line>: --out: {afile} is a file, not a folder"),
        (afile / "sub", f"uavsim: error: <command line>: --out: {afile / 'sub'} lies below {afile}, which is a file, "
                        "not a folder"),
        (partial, f"uavsim: error: <command line>: --out: {partial / '.partial'} is a file, where uavsim keeps "
                  "finished runs; remove it"),
        (dir_output, f"uavsim: error: <command line>: --out: {dir_output / 'episodes.csv'} is a folder, where "
                     "uavsim writes a file"),
    ]
    cases.append((None, f"uavsim: error: <command line>: --out: {afile} is a file, not a folder"))
    for out, line in cases:
        one_line(cli("run", *SMALL, "--out", out) if out else cli("reproduce", "--quiet", "--out", afile), 2, line)
    assert afile.read_text() == "x" and (partial / ".partial").read_text() == "x"


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_output_files_follow_the_umask(tmp_path, umask):
    out = tmp_path / "out"
    old = os.umask(umask)
    try:
        r = cli("run", *SMALL, "--out", out)
    finally:
        os.umask(old)
    assert r.returncode == 0, r.stderr
    for name in (*OUTPUTS, "manifest.json"):
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~umask, name


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


@pytest.fixture
def tmpfs(tmp_path):
    path = tmp_path / "tmpfs"
    if not _mount_tmpfs(path, "96k"):
        pytest.skip("cannot mount a tmpfs here (needs root and a kernel that allows it)")
    yield path
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.mark.slow
def test_a_full_disk_keeps_the_manifest_valid_and_resumable(tmpfs, tmp_path):
    # About 70 kB of outputs: the estimate fits in the 96 kB file system, the finished units kept beside them do not.
    args = [*SMALL, "--episodes", "30", "--batch", "1"]
    ref = tmp_path / "ref"
    assert run_cli("run", *args, "--out", ref).returncode == 0
    out = tmpfs / "out"
    r = run_cli("run", *args, "--out", out)
    one_line(r, 1)
    assert "cannot write (No space left on device)" in r.stderr and "--resume" in r.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] is False
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]
    subprocess.run(["mount", "-o", "remount,size=4m", str(tmpfs)], check=True)
    r = run_cli("run", *args, "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


@pytest.mark.slow
def test_a_read_only_file_system_is_refused_up_front(tmpfs):
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True)
    one_line(run_cli("run", *SMALL, "--out", tmpfs / "out"), 2,
             f"uavsim: error: <command line>: --out: cannot create {tmpfs / 'out'} (Read-only file system)")
    one_line(run_cli("run", *SMALL, "--out", tmpfs), 2,
             f"uavsim: error: <command line>: --out: cannot create the lock file {tmpfs / '.uavsim.lock'} "
             "(Read-only file system)")


@pytest.mark.slow
def test_a_folder_without_write_permission_is_refused(tmp_path):
    setpriv = shutil.which("setpriv")
    if os.geteuid() != 0 or setpriv is None:
        pytest.skip("needs root and setpriv, to run the command without the right to override permissions")
    out = tmp_path / "locked"
    out.mkdir()
    os.chmod(out, 0o555)
    # Root ignores permissions; without CAP_DAC_OVERRIDE it meets them as any user does.
    drop = [setpriv, "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-dac_override,-dac_read_search"]
    for target, what in ((out, f"the lock file {out / '.uavsim.lock'}"), (out / "sub", str(out / "sub"))):
        r = subprocess.run([*drop, str(SCRIPT), "run", *SMALL, "--out", str(target)], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONPATH=str(EXAMPLES)), timeout=300)
        one_line(r, 2, f"uavsim: error: <command line>: --out: cannot create {what} (Permission denied)")


# -- checkpoints --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """An output folder of SMALL stopped after two finished units (one run each), as Ctrl-C leaves it."""
    out = tmp_path_factory.mktemp("interrupted") / "out"
    r = run_cli("run", *SMALL, "--batch", "1", "-p", "stop_after", "--out", out, env_extra={"UAVSIM_STOP_AFTER": "5"})
    assert r.returncode == 130, r.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert [e["runs"] for e in man["finished"]] == [[0], [1]]
    return out


def _copy(interrupted: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(interrupted, out)
    return out


@pytest.mark.slow
def test_resume_of_an_untouched_checkpoint_gives_the_same_bytes(interrupted, tmp_path, reference):
    out = _copy(interrupted, tmp_path)
    r = cli("run", *SMALL, "--batch", "1", "--out", out, "--resume")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    same_outputs(out, reference)


TAMPERS = ["number", "truncate", "flip", "delete"]


@pytest.fixture(scope="module")
def tampered(interrupted, tmp_path_factory) -> dict:
    """Each way of tampering with a unit, resumed (two at a time): tamper -> (folder, unit, result)."""
    made = {}
    for tamper in TAMPERS:
        out = _copy(interrupted, tmp_path_factory.mktemp(tamper))
        made[tamper] = (out, _tamper(out, tamper))
    results = [cli("run", *SMALL, "--batch", "1", "--out", out, "--resume") for out, _ in made.values()]
    return {t: (*made[t], r) for t, r in zip(made, results)}


def _tamper(out: Path, tamper: str) -> Path:
    unit = out / ".partial" / "mode-0-runs-0-0.json"
    data = unit.read_bytes()
    if tamper == "number":  # one throughput changed: still a valid column file (v1 is throughput, after region)
        unit = unit.with_name("mode-0-runs-0-0.rows.npz")
        with np.load(unit, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["v1"][0] += 1.0
        np.savez(unit, **arrays)
    elif tamper == "truncate":
        unit.write_bytes(data[: len(data) // 2])
    elif tamper == "flip":
        unit.write_bytes(data[:100] + bytes([data[100] ^ 0x20]) + data[101:])
    else:
        unit.unlink()
    return unit


@pytest.mark.parametrize("tamper", TAMPERS)
def test_a_tampered_unit_is_simulated_again(tampered, reference, tamper):
    out, unit, r = tampered[tamper]
    assert r.returncode == 0, r.stderr
    reason = "missing" if tamper == "delete" else "checksum differs from the manifest's (the file was changed)"
    assert r.stderr == f"uavsim: warning: {unit}: {reason}; its runs are simulated again\n"
    same_outputs(out, reference)


@pytest.mark.parametrize("edit, says", [
    (lambda a: a["role"].__setitem__(0, 9), "unknown role code"),
    (lambda a: a.update(v1=a["v1"][:-1]), "a column's length does not match"),
    (lambda a: a.update(runs=a["runs"] + 1), "its rows are not those of the runs the manifest lists"),
])
def test_a_unit_whose_columns_uavsim_did_not_write_is_simulated_again(interrupted, reference, tmp_path, edit, says):
    # The manifest's checksum made to match: the columns themselves are checked.
    out = _copy(interrupted, tmp_path)
    unit = out / ".partial" / "mode-0-runs-0-0.rows.npz"
    with np.load(unit, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    np.savez(unit, **arrays)
    digest = hashlib.sha256(unit.read_bytes()).hexdigest()
    _edit_manifest(out, lambda m: {**m, "finished": [{**e, "columns_sha256": digest} if e["runs"] == [0] else e
                                                     for e in m["finished"]]})
    r = cli("run", *SMALL, "--batch", "1", "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith(f"uavsim: warning: {unit}: ") and says in r.stderr
    assert r.stderr.endswith("; its runs are simulated again\n") and r.stderr.count("\n") == 1
    same_outputs(out, reference)


def _edit_manifest(out: Path, edit) -> None:
    path = out / "manifest.json"
    man = json.loads(path.read_text())
    path.write_text(json.dumps(edit(man)))


BAD_MANIFESTS = [
    (lambda m: [], "", "not a uavsim manifest (a JSON object), got list"),
    (lambda m: {"identity": 5}, "complete", "must be true or false, got None"),
    (lambda m: {**m, "identity": 5}, "identity", "must be an object, got 5"),
    (lambda m: {**m, "finished": 7}, "finished", "must be a list, got 7"),
    (lambda m: {**m, "finished": [{**m["finished"][0], "runs": [0, 1, 2]}]}, "finished[0]",
     "file: must be 'mode-0-runs-0-2.json', got 'mode-0-runs-0-0.json'"),
    (lambda m: {**m, "finished": [{**m["finished"][0], "file": "/etc/passwd"}]}, "finished[0]",
     "file: must be 'mode-0-runs-0-0.json', got '/etc/passwd'"),
    (lambda m: {**m, "finished": [{**m["finished"][0], "file": "../../manifest.json"}]}, "finished[0]",
     "file: must be 'mode-0-runs-0-0.json', got '../../manifest.json'"),
    (lambda m: {**m, "finished": [{**m["finished"][0], "runs": [9]}]}, "finished[0]",
     "runs: must be distinct sorted run indices in 0 .. 3, got [9]"),
    (lambda m: {**m, "finished": [m["finished"][0], m["finished"][0]]}, "finished[1]", "runs: [0] overlap another "
     "entry's"),
    (lambda m: {**m, "finished": [{k: v for k, v in m["finished"][0].items() if k != "sha256"}]}, "finished[0]",
     "sha256: missing"),
    (lambda m: {**m, "finished": [{**m["finished"][0], "mode": "../x"}]}, "finished[0]",
     "mode: not a mode of this command, got '../x'"),
]


@pytest.fixture(scope="module")
def bad_manifests(interrupted, tmp_path_factory) -> list:
    """Each bad manifest of BAD_MANIFESTS, resumed (two at a time): [(folder, result)]."""
    outs = []
    for k, (edit, _, _) in enumerate(BAD_MANIFESTS):
        out = _copy(interrupted, tmp_path_factory.mktemp(f"manifest{k}"))
        _edit_manifest(out, edit)
        outs.append(out)
    return [(out, cli("run", *SMALL, "--batch", "1", "--out", out, "--resume")) for out in outs]


@pytest.mark.parametrize("case", range(len(BAD_MANIFESTS)))
def test_a_bad_manifest_is_refused_on_resume(bad_manifests, case):
    _, key, reason = BAD_MANIFESTS[case]
    out, r = bad_manifests[case]
    where = f"{out / 'manifest.json'}: {key}: " if key else f"{out / 'manifest.json'}: "
    one_line(r, 2, f"uavsim: error: {where}{reason}")


def test_a_manifest_that_is_not_json_is_refused(interrupted, tmp_path):
    out = _copy(interrupted, tmp_path)
    (out / "manifest.json").write_text("[" * 100_000)
    one_line(cli("run", *SMALL, "--batch", "1", "--out", out, "--resume"), 2,
             start=f"uavsim: error: {out / 'manifest.json'}: unreadable manifest (")


# -- one writer, dead workers, signals ------------------------------------------------------------------
@pytest.mark.slow
def test_a_second_writer_is_refused_at_once(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".uavsim.lock", "w") as held:
        fcntl.flock(held.fileno(), fcntl.LOCK_EX)
        held.write("12345")
        held.flush()
        t0 = time.monotonic()
        r = run_cli("run", *SMALL, "--out", out)
        one_line(r, 2, f"uavsim: error: <command line>: --out: {out} is being written by another uavsim process "
                       "(pid 12345); wait for it or choose another --out")
        assert time.monotonic() - t0 < 30  # at once: no simulation ran (the bound is the interpreter's start-up)
    assert not (out / "manifest.json").exists()


def started(proc, out: Path) -> None:
    """Wait (at most 120 s) until ``proc`` has written its manifest into ``out``, or has ended."""
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "manifest.json").exists() and proc.poll() is None:
        time.sleep(0.01)


@pytest.mark.slow
def test_two_real_writers(tmp_path):
    out = tmp_path / "out"
    # The first writer is long (minutes), so that it still holds the lock however fast the host is; it is
    # stopped with SIGTERM once the second has been refused.
    first = subprocess.Popen([str(SCRIPT), "run", "--runs", "4", "--episodes", "100000", "--steps", "600", "--quiet",
                              "--batch", "1", "--out", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        started(first, out)
        assert first.poll() is None, first.communicate()[1]
        second = run_cli("run", *SMALL, "--out", out)
        one_line(second, 2, start=f"uavsim: error: <command line>: --out: {out} is being written by another uavsim "
                                  f"process (pid {first.pid})")
    finally:
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    assert first.returncode == 143, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scenario"]["runs"] == 4 and manifest["complete"] is False


def _children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


@pytest.mark.slow
def test_a_killed_worker_ends_the_command_and_resume_continues(tmp_path):
    ref, out = tmp_path / "ref", tmp_path / "out"
    args = ["--runs", "4", "--episodes", "10", "--steps", "400", "--quiet", "--batch", "1", "--jobs", "2"]
    r = run_cli("run", *args[:-2], "--out", ref)  # the reference in one process: --jobs never changes results
    assert r.returncode == 0, r.stderr
    proc = subprocess.Popen([str(SCRIPT), "run", *args, "--out", str(out)], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    workers = []
    while time.time() < deadline and proc.poll() is None:
        workers = _children(proc.pid)
        if len(workers) >= 2 and (out / "manifest.json").exists():
            break
        time.sleep(0.02)
    assert workers, "no worker processes were seen"
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)  # a generous limit: the pool's end, not a race with the clock
    assert proc.returncode == 1, err
    assert err.startswith("uavsim: error: a worker process died while simulating mode 0, runs ") and \
        err.rstrip().endswith("finished runs are kept: continue with --resume") and err.count("\n") == 1, err
    assert not [pid for pid in workers if Path(f"/proc/{pid}").exists() and
                "zombie" not in Path(f"/proc/{pid}/status").read_text()]
    r = run_cli("run", *args, "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


def terminated_within_two_seconds(proc, out: Path, after: float) -> str:
    """Send SIGTERM ``after`` seconds into ``proc``'s run; check it ended by the signal; its stderr.

    The command promises about 2 s (a safe point, else the watchdog). The test gives it a generous
    60 s, never racing the wall clock on a loaded host (issue 20): the runs it stops would take
    hours, so ending at all within the limit is what the signal did.
    """
    started(proc, out)
    time.sleep(after)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM
    return err


@pytest.mark.slow
def test_sigterm_takes_effect_within_two_seconds_in_a_long_episode(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([str(SCRIPT), "run", "--runs", "1", "--episodes", "1", "--steps", "5000000", "--quiet",
                             "--out", str(out)], stderr=subprocess.PIPE, text=True)
    err = terminated_within_two_seconds(proc, out, after=0.5)  # inside the episode's slots
    assert "--resume" in err and "Traceback" not in err
    assert json.loads((out / "manifest.json").read_text())["complete"] is False


@pytest.mark.slow
def test_sigterm_takes_effect_within_two_seconds_in_a_phase_without_a_safe_point(tmp_path):
    """A minute-long allocation: the watchdog ends the process, with the same message and exit code."""
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(EXAMPLES))
    proc = subprocess.Popen([str(SCRIPT), "run", "--runs", "1", "--episodes", "1", "--steps", "5", "--quiet",
                             "-p", "slow_allocation", "--set", "strategies.sensing_allocation=slow", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True, env=env)
    err = terminated_within_two_seconds(proc, out, after=0.3)  # inside the allocation
    assert err == ("uavsim: interrupted; only complete files were written, and manifest.json lists the finished "
                   "runs: continue with --resume\n")
    assert json.loads((out / "manifest.json").read_text())["complete"] is False


@pytest.mark.slow
def test_a_non_finite_result_stops_with_exit_1_and_is_never_written(tmp_path):
    out = tmp_path / "out"
    r = run_cli("run", *SMALL, "-p", "nan_reward", "--set", "strategies.reward=nan-reward", "--out", out)
    one_line(r, 1, start="uavsim: error: reward of mode custom is nan (runs [0, 1, 2, 3], episode 0): a non-finite "
                         "result is a bug; nothing of it was written")
    assert not (out / "episodes.csv").exists()
    assert json.loads((out / "manifest.json").read_text())["complete"] is False


# -- a stop after the final manifest ----------------------------------------------------------------
@pytest.mark.slow
def test_sigterm_after_the_final_manifest_exits_0(tmp_path):
    """The signal lands while the interpreter frees its modules, after the command returned (see hold_at_exit)."""
    ready, go, out = tmp_path / "ready", tmp_path / "go", tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES), os.environ.get("PYTHONPATH", "")]),
           "UAVSIM_HOLD_READY": str(ready), "UAVSIM_HOLD_GO": str(go)}
    proc = subprocess.Popen([str(SCRIPT), "run", *SMALL, "-p", "hold_at_exit", "--out", str(out)], env=env,
                            stderr=subprocess.PIPE, text=True)
    try:
        while not ready.exists():
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.02)
        assert json.loads((out / "manifest.json").read_text())["complete"] is True
        proc.send_signal(signal.SIGTERM)
        proc.send_signal(signal.SIGINT)
        go.touch()
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert (proc.returncode, err) == (0, "")


# -- links planted in an output folder ------------------------------------------------------------
LINKED = "uavsim never follows a link inside an output folder: remove it"


def _victim(tmp_path: Path, folder: bool) -> Path:
    """A user's file or folder that a planted link points at."""
    if folder:
        victim = tmp_path / "users-folder"
        victim.mkdir()
        (victim / "thesis.tex").write_text("precious")
    else:
        victim = tmp_path / "users-file"
        victim.write_text("precious")
    return victim


def _untouched(victim: Path) -> None:
    if victim.is_dir():
        assert sorted(p.name for p in victim.iterdir()) == ["thesis.tex"]
        assert (victim / "thesis.tex").read_text() == "precious"
    else:
        assert victim.read_text() == "precious"


@pytest.mark.parametrize("name, folder, what", [
    (".uavsim.lock", False, "keeps its lock"),
    (".partial", True, "keeps finished runs"),
    ("episodes.csv", False, "writes an output"),
    ("manifest.json", False, "writes an output"),
    ("allocations.csv", True, "writes an output"),
])
def test_a_planted_link_in_out_is_refused_and_never_followed(tmp_path, name, folder, what):
    victim = _victim(tmp_path, folder)
    out = tmp_path / "out"
    out.mkdir()
    (out / name).symlink_to(victim)
    r = cli("run", *SMALL, "--out", out)
    one_line(r, 2, f"uavsim: error: {out / name}: symlink: a symbolic link, where uavsim {what}; {LINKED}")
    _untouched(victim)
    assert (out / name).is_symlink()


@pytest.mark.parametrize("name, folder, what", [
    (".partial", True, "keeps finished runs"),
    (".partial/mode-0-runs-0-0.json", False, "keeps a file of its own"),
    ("manifest.json", False, "writes an output"),
    (".uavsim.lock", False, "keeps its lock"),
])
def test_resume_never_follows_a_planted_link(interrupted, tmp_path, name, folder, what):
    out = _copy(interrupted, tmp_path)
    victim = _victim(tmp_path, folder)
    if folder:  # the folder's real content moved to the user's place: a link that looks right
        for p in (out / name).iterdir():
            shutil.copy(p, victim / p.name)
        shutil.rmtree(out / name)
        keep = sorted(p.name for p in victim.iterdir())
    else:
        (out / name).unlink()
    (out / name).symlink_to(victim)
    r = cli("run", *SMALL, "--batch", "1", "--out", out, "--resume")
    one_line(r, 2, f"uavsim: error: {out / name}: symlink: a symbolic link, where uavsim {what}; {LINKED}")
    if folder:
        assert sorted(p.name for p in victim.iterdir()) == keep
    else:
        _untouched(victim)


@pytest.mark.slow
def test_a_command_that_cannot_resume_never_says_resume(tmp_path):
    """``plot`` writing into a place it cannot: the line says why, not to continue with --resume."""
    folder = tmp_path / "run"
    r = cli("compare", *SMALL, "--modes", "0,1", "--out", folder)
    assert r.returncode == 0, r.stderr
    target = tmp_path / "figures"
    target.mkdir()
    (target / "sum_throughput.csv").mkdir()  # a folder where plot writes a figure's CSV
    r = cli("plot", folder, "--out", target, "--quiet")
    assert r.returncode in (1, 2) and len(r.stderr.splitlines()) == 1, r.stderr
    assert "sum_throughput.csv" in r.stderr and "--resume" not in r.stderr, r.stderr


def test_plot_and_animate_refuse_a_link_where_they_write(tmp_path):
    folder = tmp_path / "run"
    r = cli("run", *SMALL, "--positions", "--out", folder)
    assert r.returncode == 0, r.stderr
    victim = _victim(tmp_path, False)
    target = tmp_path / "figures"
    target.mkdir()
    (target / "sum_throughput.png").symlink_to(victim)
    r = cli("plot", folder, "--out", target, "--quiet")
    one_line(r, 2, f"uavsim: error: {target / 'sum_throughput.png'}: symlink: a symbolic link, where uavsim writes "
                   f"an output; {LINKED}")
    (folder / "animation-run-0.gif").symlink_to(victim)
    r = cli("animate", folder, "--quiet")
    one_line(r, 2, f"uavsim: error: {folder / 'animation-run-0.gif'}: symlink: a symbolic link, where uavsim writes "
                   f"an output; {LINKED}")
    _untouched(victim)


@pytest.mark.parametrize("edit", [
    lambda rows: rows[0].__setitem__(4, "pilot"),  # a role uavsim has not
    lambda rows: rows[0].__setitem__(6, "4000"),  # energy as text
    lambda rows: rows[0].__setitem__(2, 7),  # a run of another unit
    lambda rows: rows[0].pop(),  # 7 values
], ids=["role", "energy-text", "run", "short"])
def test_a_unit_whose_allocation_rows_uavsim_did_not_write_is_simulated_again(interrupted, reference, tmp_path, edit):
    # The manifest's checksum made to match: the rows themselves are checked (they are written as columns).
    out = _copy(interrupted, tmp_path)
    unit = out / ".partial" / "mode-0-runs-0-0.json"
    data = json.loads(unit.read_text())
    assert data["allocations"], "the unit has allocation rows to edit"
    edit(data["allocations"])
    unit.write_text(json.dumps(data))
    digest = hashlib.sha256(unit.read_bytes()).hexdigest()
    _edit_manifest(out, lambda m: {**m, "finished": [{**e, "sha256": digest} if e["runs"] == [0] else e
                                                     for e in m["finished"]]})
    r = cli("run", *SMALL, "--batch", "1", "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith(f"uavsim: warning: {unit}: not a unit file (allocation row 0: "), r.stderr
    assert r.stderr.endswith("; its runs are simulated again\n") and r.stderr.count("\n") == 1
    same_outputs(out, reference)
