"""Nothing lost: SIGTERM to a real ``uavsim`` process, then ``--resume`` to the same bytes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import EXAMPLES, run_cli, run_main
from uavsim.io.provenance import provenance

ARGS = ["--runs", "6", "--episodes", "3", "--steps", "600", "--grid", "27", "--batch", "1", "--quiet"]
OUTPUTS = ("episodes.csv", "events.csv", "allocations.csv")


@pytest.mark.slow
def test_sigterm_leaves_complete_files_and_resume_gives_the_same_bytes(tmp_path):
    ref, out = tmp_path / "ref", tmp_path / "out"
    r = run_cli("run", *ARGS, "--out", ref)
    assert r.returncode == 0, r.stderr

    # hold_after: the command holds at the end of the third run's first episode (one run per batch, 3 episodes
    # each) until the signal, so the test waits for its 2 finished runs and never races the work's speed.
    script = Path(sys.executable).parent / "uavsim"
    env = {**os.environ, "PYTHONPATH": str(EXAMPLES), "UAVSIM_HOLD_AFTER": "6"}
    proc = subprocess.Popen([str(script), "run", *ARGS, "-p", "hold_after", "--out", str(out)], env=env,
                            stderr=subprocess.PIPE, text=True)
    partial = out / ".partial"

    def finished_runs():
        try:
            return len([r for e in json.loads((out / "manifest.json").read_text())["finished"] for r in e["runs"]])
        except (OSError, ValueError, KeyError):
            return 0

    deadline = time.monotonic() + 600  # the event, however loaded the host
    while time.monotonic() < deadline and finished_runs() < 2 and proc.poll() is None:
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "--resume" in err and "Traceback" not in err
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] is False
    finished = sorted(r for entry in man["finished"] for r in entry["runs"])
    assert finished == [0, 1]
    assert not (out / "episodes.csv").exists()
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name]

    r = run_cli("run", *ARGS, "-p", "hold_after", "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] is True and man["resumed"] is True
    assert not partial.exists()


SMALL = ["--runs", "2", "--episodes", "2", "--steps", "20", "--grid", "12", "--quiet"]


def snapshot(folder: Path) -> dict:
    """Every file of ``folder`` with its bytes and modification time."""
    return {p.relative_to(folder): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.mark.slow
@pytest.mark.parametrize("command", ["run", "compare"])
def test_resume_is_idempotent(tmp_path, command):
    """A job script that retries with --resume succeeds in every case it meets."""
    ref, missing, empty = tmp_path / "ref", tmp_path / "missing", tmp_path / "empty"
    assert run_main(command, *SMALL, "--out", ref).returncode == 0
    empty.mkdir()
    # Nothing ran yet (no folder, or an empty one): --resume runs from the start, to the same bytes.
    for out in (missing, empty):
        r = run_main(command, *SMALL, "--resume", "--out", out)
        assert r.returncode == 0, r.stderr
        for name in OUTPUTS:
            assert (out / name).read_bytes() == (ref / name).read_bytes(), name
        assert json.loads((out / "manifest.json").read_text())["resumed"] is False
    # Finished with the same scenario: exit 0, one line, nothing rewritten.
    before = snapshot(missing)
    r = run_main(command, *SMALL, "--resume", "--out", missing)
    assert (r.returncode, r.stderr) == (0, "")
    assert r.stdout == (f"uavsim: {missing}: the {command} is complete, with the same scenario: nothing to resume, "
                        "nothing rewritten\n")
    assert snapshot(missing) == before
    # Another scenario is still refused, and nothing is rewritten either.
    r = run_main(command, *SMALL, "--seed", "9", "--resume", "--out", missing)
    assert r.returncode == 2 and r.stderr == (f"uavsim: error: {missing / 'manifest.json'}: scenario: differs from "
                                              f"the finished {command}'s; resume with the same scenario, options "
                                              "and modes\n")
    assert snapshot(missing) == before


def test_resume_refuses_another_scenario_and_warns_of_other_versions(tmp_path):
    out = tmp_path / "out"
    assert run_main("run", *SMALL, "--out", out).returncode == 0
    # An interrupted run's manifest (no run finished), as another machine with another numpy left it.
    man = json.loads((out / "manifest.json").read_text())
    man["complete"], man["finished"] = False, []
    man["provenance"]["packages"]["numpy"] = "1.26.4"
    man["provenance"]["numpy_simd"]["found"] = ["X86_V3", "X86_V4"]
    (out / "manifest.json").write_text(json.dumps(man))
    r = run_main("run", *SMALL[:-1], "--seed", "9", "--quiet", "--resume", "--out", out)
    assert r.returncode == 2 and "scenario: differs from the interrupted run's" in r.stderr
    r = run_main("run", *SMALL, "--resume", "--out", out)
    assert r.returncode == 0
    now = provenance()
    assert r.stderr == (f"uavsim: warning: {out / 'manifest.json'}: the interrupted run ran with other software or "
                        f"on another machine (numpy 1.26.4 -> {now['packages']['numpy']}; numpy_simd.found "
                        f"X86_V3 X86_V4 -> {' '.join(now['numpy_simd']['found'])}); its finished runs are kept\n")
    final = json.loads((out / "manifest.json").read_text())
    assert final["complete"] is True and final["resumed"] is True and final["provenance"] == now


def test_interrupted_compare_resumes_to_the_same_outputs(tmp_path):
    """In-process: a progress callback interrupts a comparison half-way, as Ctrl-C would."""
    import uavsim
    from uavsim.io.checkpoint import Checkpoint

    s = {"runs": 3, "episodes": 3, "steps": 30, "world": {"grid": 12, "regions": 9}}
    ref = uavsim.compare(s, modes=(0, 2, 4))
    sess = uavsim.open_session(s)
    ident = {"command": "compare", "modes": [0, 2, 4], "scenario": sess.scenario.to_dict()}
    labels = [label for label, _ in uavsim.api.planned(sess, [0, 2, 4])]
    ck = Checkpoint(tmp_path, ident, {"scenario": sess.scenario.to_dict()}, resume=False, labels=labels)
    seen = []

    def stop_after_two_units(n):
        seen.append(n)
        if len(seen) == 2 * 3 + 1:  # two runs of three episodes done, the third under way
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        uavsim.compare(session=sess, modes=(0, 2, 4), batch_size=1, progress=stop_after_two_units, checkpoint=ck)
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert man["complete"] is False and [e["runs"] for e in man["finished"]] == [[0], [1]]

    again = Checkpoint(tmp_path, ident, {"scenario": sess.scenario.to_dict()}, resume=True, labels=labels)
    res = uavsim.compare(session=uavsim.open_session(s), modes=(0, 2, 4), batch_size=1, checkpoint=again)
    assert res.csv_text() == ref.csv_text()
    assert res._ordered(res.allocations) == ref._ordered(ref.allocations)
    assert res._ordered(res.events) == ref._ordered(ref.events)


@pytest.mark.slow
def test_a_manifest_that_says_complete_over_an_unfinished_folder_is_refused(tmp_path):
    """--resume takes a folder as finished only if it holds every output its manifest lists, with its SHA-256."""
    ref = tmp_path / "ref"
    assert run_main("run", *SMALL, "--out", ref).returncode == 0
    final = json.loads((ref / "manifest.json").read_text())
    assert sorted(final["sha256"]) == sorted(final["outputs"]) and "episodes.csv" in final["outputs"]
    import hashlib
    assert final["sha256"]["episodes.csv"] == hashlib.sha256((ref / "episodes.csv").read_bytes()).hexdigest()
    out = tmp_path / "out"
    r = run_cli("run", *SMALL, "--batch", "1", "-p", "stop_after", "--out", out, env_extra={"UAVSIM_STOP_AFTER": "3"})
    assert r.returncode == 130, r.stderr
    interrupted = json.loads((out / "manifest.json").read_text())
    assert interrupted["complete"] is False and [e["runs"] for e in interrupted["finished"]] == [[0]]
    src = out / "manifest.json"

    def refused(manifest: dict, reason: str) -> None:
        src.write_text(json.dumps(manifest))
        before = snapshot(out)
        r = run_main("run", *SMALL, "--resume", "--out", out)
        assert (r.returncode, r.stderr) == (2, f"uavsim: error: {src}: complete: says the run finished, but "
                                               f"{reason}; run it again without --resume\n")
        after = snapshot(out)
        for files in (before, after):  # the lock names its holder, this process now
            files.pop(Path(".uavsim.lock", "holder"), None)
        assert after == before

    refused({**interrupted, "complete": True}, "its outputs are not a list of file names (got None)")
    refused({**interrupted, "complete": True, "outputs": final["outputs"]}, "episodes.csv, which it lists, is missing")
    # A finished folder changed since: an output edited, or deleted.
    for name in final["outputs"]:
        (out / name).write_bytes((ref / name).read_bytes())
    edited = (ref / "episodes.csv").read_bytes().replace(b",relay,", b",idle,", 1)
    (out / "episodes.csv").write_bytes(edited)
    refused(final, "episodes.csv is not the file it finished (its SHA-256 differs from the manifest's)")
    (out / "episodes.csv").write_bytes((ref / "episodes.csv").read_bytes())
    (out / "allocations.csv").unlink()
    refused(final, "allocations.csv, which it lists, is missing")
    # Put back whole, the folder is finished again; and a fresh run rewrites a refused one.
    (out / "allocations.csv").write_bytes((ref / "allocations.csv").read_bytes())
    r = run_main("run", *SMALL, "--resume", "--out", out)
    assert (r.returncode, r.stderr) == (0, "") and "nothing to resume" in r.stdout
    (out / "allocations.csv").unlink()
    assert run_main("run", *SMALL, "--out", out).returncode == 0
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    # The figures (and their tables) are not checksummed: plot redraws them in place, and the folder stays finished.
    cmp = tmp_path / "cmp"
    assert run_main("compare", *SMALL, "--modes", "0,1", "--out", cmp).returncode == 0
    assert sorted(json.loads((cmp / "manifest.json").read_text())["sha256"]) == sorted(OUTPUTS)
    assert run_main("plot", cmp, "--modes", "1", "--format", "png", "--quiet").returncode == 0
    r = run_main("compare", *SMALL, "--modes", "0,1", "--resume", "--out", cmp)
    assert (r.returncode, r.stderr) == (0, "") and "nothing to resume" in r.stdout
    # plot and animate do not take the forged manifest of an interrupted run either.
    src.write_text(json.dumps({**interrupted, "complete": True}))
    r = run_main("plot", out, "--out", tmp_path / "figures")
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: {src}: modes: must be a list of 1 to 1000 objects with a "
                                           "mode each, got None\n")
    src.write_text(json.dumps({**interrupted, "complete": True, "outputs": final["outputs"], "modes": final["modes"]}))
    (out / "episodes.csv").unlink()
    r = run_main("plot", out, "--out", tmp_path / "figures")
    assert r.returncode == 2 and r.stderr.startswith(f"uavsim: error: {out / 'episodes.csv'}: missing: needed for ")
    assert not (tmp_path / "figures").exists()
