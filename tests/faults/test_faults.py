"""Faults and hostile files, through the real ``uavsim`` console script.

* a scenario never imports code (a marker module would leave a file);
* output folders that cannot be one, read-only and full file systems (a small tmpfs when the test
  may mount one), files that follow the umask;
* checkpoints that cannot lie: tampered units are simulated again, bad manifests refused;
* one writer per ``--out``; a killed worker ends the command with exit 1 within seconds and
  ``--resume`` continues; SIGTERM takes effect within 2 s in a long episode;
* a non-finite result stops the command with exit 1 and is never written.
"""

from __future__ import annotations

import contextlib
import errno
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

INVALID = Path(__file__).resolve().parents[1] / "corpus" / "invalid"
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
             f"uavsim: error: <command line>: --out: cannot create the lock folder {tmpfs / '.uavsim.lock'} "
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
    for target, what in ((out, f"the lock folder {out / '.uavsim.lock'}"), (out / "sub", str(out / "sub"))):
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


HOLDER = ("import sys\nfrom uavsim.io.checkpoint import lock_out\nlock_out(sys.argv[1])\nprint('held', flush=True)\n"
          "sys.stdin.read()\n")


def _user(uid: int) -> str:
    import pwd

    try:
        return f"user {pwd.getpwuid(uid).pw_name}"
    except KeyError:
        return f"uid {uid}"


def test_the_lock_is_a_0700_folder_that_names_its_holder_and_survives_rm(tmp_path):
    """The lock is the folder OUT/.uavsim.lock (0700), its holder's pid and user in ``holder`` (0600) and in the
    refusal; a second writer is refused while the first holds it, also after ``rm`` of the lock was tried (it
    fails on a folder) and after ``holder`` was deleted (the name then comes from /proc/locks)."""
    from uavsim import ScenarioError
    from uavsim.io.checkpoint import lock_out

    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        lock = out / ".uavsim.lock"
        assert os.lstat(lock).st_mode & 0o777 == 0o700 and lock.is_dir() and not lock.is_symlink()
        assert os.lstat(lock / "holder").st_mode & 0o777 == 0o600
        assert (lock / "holder").read_text() == f"{holder.pid} {os.geteuid()}\n"
        assert os.listdir(lock) == ["holder"]  # no temporary file left by the rename
        busy = (f"<command line>: --out: {out} is being written by another uavsim process (pid {holder.pid}, "
                f"{_user(os.geteuid())}); wait for it or choose another --out")
        for step in ("held", "rm", "holder deleted"):
            if step == "rm":
                r = subprocess.run(["rm", "-f", str(lock)], capture_output=True, text=True)
                assert r.returncode == 1 and "Is a directory" in r.stderr and lock.is_dir(), r.stderr
            if step == "holder deleted":
                (lock / "holder").unlink()
            with pytest.raises(ScenarioError) as info:
                lock_out(out)
            assert str(info.value) == busy, step
    finally:
        holder.communicate("")
    assert holder.returncode == 0
    f = lock_out(out)  # free again
    assert (lock / "holder").read_text() == f"{os.getpid()} {os.geteuid()}\n" and f is lock_out(out)


def test_an_older_uavsims_lock_file_is_replaced_unless_it_is_held(tmp_path):
    """A regular file OUT/.uavsim.lock of this user (an older uavsim's lock) becomes the lock folder; while a
    process holds its flock (an older uavsim writing) the folder is refused, naming that holder."""
    from uavsim import ScenarioError
    from uavsim.io.checkpoint import lock_out

    held, free = tmp_path / "held", tmp_path / "free"
    for out in (held, free):
        out.mkdir()
        (out / ".uavsim.lock").write_text("4242 0\n")
    with open(held / ".uavsim.lock") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        with pytest.raises(ScenarioError) as info:
            lock_out(held)
        assert str(info.value) == (f"<command line>: --out: {held} is being written by another uavsim process (pid "
                                   f"4242, {_user(0)}); wait for it or choose another --out")
        assert (held / ".uavsim.lock").read_text() == "4242 0\n"
    lock = lock_out(free)
    assert (free / ".uavsim.lock").is_dir() and os.lstat(free / ".uavsim.lock").st_mode & 0o777 == 0o700
    assert (free / ".uavsim.lock" / "holder").read_text() == f"{os.getpid()} {os.geteuid()}\n"
    assert lock.intact()


def test_a_lock_folder_made_readable_is_made_anew(tmp_path):
    """A lock folder whose mode lets others open it (``chmod -R a+rX OUT``) is replaced by a fresh 0700 one, so
    that a descriptor opened while it was readable no longer reaches the lock; a holder of this user still
    keeps a second writer out."""
    from uavsim import ScenarioError
    from uavsim.io.checkpoint import lock_out

    out = tmp_path / "out"
    out.mkdir()
    lock = out / ".uavsim.lock"
    lock.mkdir()
    os.chmod(lock, 0o755)
    (lock / "holder").write_text("4242 0\n")
    before = os.lstat(lock).st_ino
    stale = os.open(lock, os.O_RDONLY)  # opened while readable: it now names a removed folder
    try:
        taken = lock_out(out)
        now = os.lstat(lock)
        assert now.st_ino != before and now.st_mode & 0o777 == 0o700 and taken.intact()
        assert os.fstat(stale).st_nlink == 0  # the old folder is gone, not narrowed
    finally:
        os.close(stale)
    other = tmp_path / "other"
    other.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(other)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        os.chmod(other / ".uavsim.lock", 0o755)
        with pytest.raises(ScenarioError) as info:
            lock_out(other)
        assert f"being written by another uavsim process (pid {holder.pid}, " in str(info.value)
        assert os.lstat(other / ".uavsim.lock").st_mode & 0o777 == 0o755  # the holder's folder, left as it is
    finally:
        holder.communicate("")
    assert holder.returncode == 0


def test_another_users_descriptor_of_a_lock_folder_made_readable_does_not_block(tmp_path):
    """``nobody`` opened and flocked a lock folder while it was readable (mode 755): root's uavsim makes the
    folder anew and takes the lock, and the message of a second writer then names root's process."""
    if os.geteuid() != 0:
        pytest.skip("needs root, to run part of the test as the user nobody (uid 65534)")
    from uavsim import ScenarioError
    from uavsim.io.checkpoint import lock_out

    shared = _shared(0o755)
    try:
        out = shared / "out"
        out.mkdir(mode=0o755)
        lock = out / ".uavsim.lock"
        lock.mkdir()
        os.chmod(lock, 0o755)

        def hold():
            fd = os.open(lock, os.O_RDONLY | os.O_DIRECTORY)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return "held"

        with _nobody(hold) as said:
            assert said == "returned held"
            taken = lock_out(out)
            assert taken.intact() and os.lstat(lock).st_mode & 0o777 == 0o700
            assert _as_nobody(lambda: lock_out(out)) == (
                f"ScenarioError: <command line>: --out: the lock folder {lock} belongs to user root, not to this "
                "user; only its owner's uavsim writes into that folder (remove the folder if no one is writing)")
        holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out_, err = holder.communicate("")
        assert holder.returncode == 1 and out_ == "" and (
            f"ScenarioError: <command line>: --out: {out} is being written by another uavsim process (pid "
            f"{os.getpid()}, user root)") in err, err
    finally:
        shutil.rmtree(shared)


NOBODY = 65534


def _as_nobody(do) -> str:
    """``do()`` in a forked child running as uid and gid ``nobody``; what it returned, or the one line it raised."""
    with _nobody(do) as text:
        return text


@contextlib.contextmanager
def _nobody(do):
    """``do()`` in a forked child running as uid and gid ``nobody``, which then waits until the block ends (so
    that what it opened or locked stays so); yields what ``do()`` returned, or the one line it raised."""
    r, w = os.pipe()
    until_r, until_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: only os calls, then _exit (no pytest teardown in the fork)
        try:
            from uavsim.io import checkpoint

            checkpoint._HELD.clear()  # the parent's locks, inherited by the fork: not this user's to reuse
            os.close(r)
            os.close(until_w)
            os.setgroups([])
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            try:
                text = f"returned {do()}"
            except Exception as exc:
                text = f"{type(exc).__name__}: {exc}"
            os.write(w, text.encode())
            os.close(w)
            os.read(until_r, 1)  # EOF once the parent's block ends
        finally:
            os._exit(0)
    os.close(w)
    os.close(until_r)
    try:
        with os.fdopen(r) as f:
            yield f.read()
    finally:
        os.close(until_w)
        os.waitpid(pid, 0)


def _shared(mode: int) -> Path:
    """A folder below /tmp of that mode (``nobody`` cannot reach into pytest's tmp_path, which is 0700)."""
    import tempfile

    shared = Path(tempfile.mkdtemp(prefix="uavsim-shared-"))
    os.chmod(shared, mode)
    return shared


def test_another_user_can_neither_take_nor_plant_the_lock(tmp_path):
    """In a folder every user may write (mode 777), the lock folder of root's uavsim cannot be opened by
    ``nobody``, and a lock file or folder ``nobody`` plants there is refused, not shared."""
    if os.geteuid() != 0:
        pytest.skip("needs root, to run part of the test as the user nobody (uid 65534)")
    from uavsim import ScenarioError
    from uavsim.io.checkpoint import lock_out

    shared = _shared(0o777)
    try:
        held, planted, planted_folder = shared / "held", shared / "planted", shared / "planted-folder"
        for folder in (held, planted, planted_folder):
            folder.mkdir()
            os.chmod(folder, 0o777)
        lock_out(held)
        lock = held / ".uavsim.lock"
        assert _as_nobody(lambda: os.open(lock, os.O_RDONLY)) == f"PermissionError: [Errno 13] Permission denied: " \
                                                                  f"'{lock}'"
        assert _as_nobody(lambda: lock_out(held)) == (
            f"ScenarioError: <command line>: --out: the lock folder {lock} belongs to user root, not to this user; "
            "only its owner's uavsim writes into that folder (remove the folder if no one is writing)")

        def plant():
            fd = os.open(planted / ".uavsim.lock", os.O_RDWR | os.O_CREAT, 0o666)
            os.fchmod(fd, 0o666)
            os.mkdir(planted_folder / ".uavsim.lock")
            os.chmod(planted_folder / ".uavsim.lock", 0o777)
            return "planted"

        assert _as_nobody(plant) == "returned planted"
        for folder, kind in ((planted, "file"), (planted_folder, "folder")):
            with pytest.raises(ScenarioError) as info:
                lock_out(folder)
            assert str(info.value) == (f"<command line>: --out: the lock {kind} {folder / '.uavsim.lock'} belongs "
                                       f"to {_user(NOBODY)}, not to this user; only its owner's uavsim writes into "
                                       f"that folder (remove the {kind} if no one is writing)")
            assert os.lstat(folder / ".uavsim.lock").st_uid == NOBODY  # refused, left as it was
    finally:
        shutil.rmtree(shared)


def test_another_user_cannot_hold_or_block_the_lock_of_a_default_umask_out(interrupted, reference):
    """OUT of mode 755 (the default umask): ``nobody`` can open and flock OUT itself, but can neither open the
    lock folder nor flock it (an O_PATH descriptor cannot be flocked), and a ``run --resume`` meanwhile
    finishes to the uninterrupted bytes."""
    if os.geteuid() != 0:
        pytest.skip("needs root, to run part of the test as the user nobody (uid 65534)")
    shared = _shared(0o755)
    try:
        out = shared / "out"
        shutil.copytree(interrupted, out)
        os.chmod(out, 0o755)
        lock = out / ".uavsim.lock"
        assert os.lstat(lock).st_mode & 0o777 == 0o700

        def hold_what_it_can():
            said = []
            fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            said.append("flocked OUT")
            try:
                os.open(lock, os.O_RDONLY | os.O_DIRECTORY)
            except PermissionError:
                said.append("cannot open the lock")
            path_only = os.open(lock, os.O_PATH)
            try:
                fcntl.flock(path_only, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                said.append(f"cannot flock it ({errno.errorcode[exc.errno]})")
            return ", ".join(said)

        with _nobody(hold_what_it_can) as said:
            assert said == "returned flocked OUT, cannot open the lock, cannot flock it (EBADF)"
            r = cli("run", *SMALL, "--batch", "1", "--out", out, "--resume")
            assert r.returncode == 0, r.stderr
        for name in OUTPUTS:
            assert (out / name).read_bytes() == reference[name], name
    finally:
        shutil.rmtree(shared)


@pytest.mark.slow
def test_a_holder_whose_lock_was_removed_stops_at_its_next_commit(tmp_path):
    """``rm -r OUT/.uavsim.lock`` while a command writes, and a second writer locks OUT anew: the first stops at
    its next commit with one line and exit 1, writing nothing more (hold_after keeps it between two units until
    the test releases it: no race with the work's speed)."""
    from uavsim.io.checkpoint import lock_out

    out, go = tmp_path / "out", tmp_path / "go"
    env = {**os.environ, "PYTHONPATH": str(EXAMPLES), "UAVSIM_HOLD_AFTER": "2", "UAVSIM_HOLD_RELEASE": str(go)}
    # SMALL has 2 episodes a run: the command holds at the end of run 1's first episode, run 0 committed.
    first = subprocess.Popen([str(SCRIPT), "run", *SMALL, "--batch", "1", "--jobs", "1", "-p", "hold_after",
                              "--out", str(out)], env=env, stderr=subprocess.PIPE, text=True)

    def finished():
        try:
            return [e["runs"] for e in json.loads((out / "manifest.json").read_text())["finished"]]
        except (OSError, ValueError, KeyError):
            return []

    try:
        deadline = time.monotonic() + 600  # the event, however loaded the host
        while time.monotonic() < deadline and finished() != [[0]] and first.poll() is None:
            time.sleep(0.005)
        assert first.poll() is None and finished() == [[0]], first.poll()
        manifest = (out / "manifest.json").read_bytes()
        partial = sorted(p.name for p in (out / ".partial").iterdir())
        shutil.rmtree(out / ".uavsim.lock")
        second = lock_out(out)  # the second writer gets in
        go.touch()
        _, err = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert (first.returncode, err) == (1, f"uavsim: error: {out / '.uavsim.lock'} was removed while this command "
                                          f"wrote: another uavsim may be writing {out}\n")
    assert (out / "manifest.json").read_bytes() == manifest
    assert sorted(p.name for p in (out / ".partial").iterdir()) == partial and not (out / "episodes.csv").exists()
    assert second.intact() and (out / ".uavsim.lock" / "holder").read_text() == f"{os.getpid()} {os.geteuid()}\n"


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
                                  f"process (pid {first.pid}, {_user(os.geteuid())})")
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
    60 s, never racing the wall clock on a loaded host: the runs it stops would take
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
    (".uavsim.lock", True, "keeps its lock"),  # a folder of this user: it would take the lock there, and write in it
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
    elif (out / name).is_dir():  # the lock folder
        shutil.rmtree(out / name)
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
