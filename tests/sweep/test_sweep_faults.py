"""Hostile output folders for ``uavsim sweep``: planted links, forged journal entries (through the real CLI).

An interrupted sweep is made from a finished one, as the sweep leaves it
while it works: ``manifest.json`` with ``"complete": false`` and
``"finished": ".units.jsonl"``, and the journal holding the first unit.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from conftest import run_cli, run_main
from test_faults import LINKED, _untouched, _victim, one_line
from uavsim.io.checkpoint import file_sha256
from uavsim.io.dataset import unit_file

SWEEP = ["sweep", "--sweep", "seed=1,2", "--modes", "0", "--runs", "2", "--episodes", "1", "--steps", "5",
         "--batch", "1", "--workers", "1", "--quiet"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "out"
    r = run_cli(*SWEEP, "--out", out)
    assert r.returncode == 0, r.stderr
    return out


def _interrupted(finished: Path, tmp_path: Path, extra: list[dict] = ()) -> Path:
    out = tmp_path / "out"
    shutil.copytree(finished, out)
    m = json.loads((out / "manifest.json").read_text())
    units = m.pop("finished")
    m.update(complete=False, finished=".units.jsonl")
    (out / "manifest.json").write_text(json.dumps(m))
    (out / ".units.jsonl").write_text("".join(json.dumps(e) + "\n" for e in [units[0], *extra]))
    return out


def _forged(out: Path, point: int, mode: str, runs: list[int]) -> dict:
    """A journal entry that passes every check but the plan's: a real unit's file under the forged name."""
    first = sorted((out / "episodes.parquet").iterdir())[0]
    name = unit_file(point, mode, runs)
    shutil.copy(first, out / "episodes.parquet" / name)
    return {"point": point, "mode": mode, "runs": runs, "file": name, "rows": 5,
            "sha256": file_sha256(out / "episodes.parquet" / name)}


@pytest.mark.parametrize("point, mode, runs, reason", [
    (0, "7", [0], "mode: '7' is not a mode of point 0 of this sweep (its modes: 0)"),
    (1, "0", [7], "runs: must be distinct sorted run indices in 0 .. 1, got [7]"),
])
@pytest.mark.slow
def test_a_forged_journal_entry_is_refused(finished, tmp_path, point, mode, runs, reason):
    out = _interrupted(finished, tmp_path)
    entry = _forged(out, point, mode, runs)
    with open(out / ".units.jsonl", "a") as f:
        f.write(json.dumps(entry) + "\n")
    r = run_cli(*SWEEP, "--out", out, "--resume")
    one_line(r, 2, f"uavsim: error: {out / '.units.jsonl'}: line 2: {reason}")


@pytest.mark.slow
def test_an_untouched_interrupted_sweep_resumes(finished, tmp_path):
    out = _interrupted(finished, tmp_path)
    r = run_cli(*SWEEP, "--out", out, "--resume")
    assert (r.returncode, r.stderr) == (0, "")
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] is True and m["units_this_time"] == 3
    assert not (out / ".units.jsonl").exists()


@pytest.mark.parametrize("name, folder, what, resume", [
    (".uavsim.lock", False, "keeps its lock", False),
    ("episodes.parquet", True, "writes the dataset", False),
    ("episodes.parquet", True, "writes the dataset", True),
    (".units.jsonl", False, "keeps its journal of finished units", True),
    ("manifest.json", False, "writes an output", True),
    ("summary.csv", False, "writes an output", False),
])
@pytest.mark.slow
def test_a_planted_link_in_a_sweeps_out_is_refused_and_never_followed(finished, tmp_path, name, folder, what,
                                                                       resume):
    out = _interrupted(finished, tmp_path) if resume else tmp_path / "out"
    out.mkdir(exist_ok=True)
    victim = _victim(tmp_path, folder)
    if (out / name).is_dir():
        shutil.rmtree(out / name)
    elif (out / name).exists():
        (out / name).unlink()
    (out / name).symlink_to(victim)
    r = run_cli(*SWEEP, "--out", out, *(["--resume"] if resume else []))
    one_line(r, 2, f"uavsim: error: {out / name}: symlink: a symbolic link, where uavsim {what}; {LINKED}")
    _untouched(victim)


@pytest.mark.slow
def test_a_link_planted_inside_the_dataset_is_not_read(finished, tmp_path):
    """A recorded unit replaced by a link: refused on resume, and the link's target is never read or removed."""
    out = _interrupted(finished, tmp_path)
    first = json.loads((out / ".units.jsonl").read_text().splitlines()[0])["file"]
    victim = _victim(tmp_path, False)
    (out / "episodes.parquet" / first).unlink()
    (out / "episodes.parquet" / first).symlink_to(victim)
    r = run_cli(*SWEEP, "--out", out, "--resume")
    one_line(r, 2, f"uavsim: error: {out / 'episodes.parquet' / first}: symlink: a symbolic link, where uavsim "
                   f"keeps a file of its own; {LINKED}")
    _untouched(victim)


@pytest.mark.slow
def test_a_sweep_manifest_that_says_complete_over_an_unfinished_folder_is_refused(finished, tmp_path):
    """--resume and load_sweep take a sweep as finished only with every output and unit its manifest lists, each
    with its SHA-256."""
    import uavsim
    from uavsim import ScenarioError

    final = json.loads((finished / "manifest.json").read_text())
    assert sorted(final["sha256"]) == sorted(n for n in final["outputs"] if n != "episodes.parquet")
    out = _interrupted(finished, tmp_path)
    src = out / "manifest.json"
    interrupted = json.loads(src.read_text())

    def refused(manifest: dict, reason: str) -> None:
        src.write_text(json.dumps(manifest))
        r = run_main(*SWEEP, "--out", out, "--resume")
        assert (r.returncode, r.stderr) == (2, f"uavsim: error: {src}: complete: says the sweep finished, but "
                                               f"{reason}; run it again without --resume\n")

    refused({**interrupted, "complete": True}, "its finished units are not a list of unit entries (got "
            "'.units.jsonl')")
    unit = final["finished"][1]["file"]
    (out / "episodes.parquet" / unit).unlink()
    refused(final, f"episodes.parquet/{unit}, a unit it lists, is missing")
    shutil.copy(out / "episodes.parquet" / final["finished"][0]["file"], out / "episodes.parquet" / unit)
    refused(final, f"episodes.parquet/{unit} is not the unit it finished (its SHA-256 differs from the manifest's)")
    with pytest.raises(ScenarioError) as info:
        uavsim.load_sweep(out)
    assert str(info.value) == (f"{out / 'episodes.parquet' / unit}: sha256: differs from the manifest's: not the "
                               "unit file the sweep wrote")
    shutil.copy(finished / "episodes.parquet" / unit, out / "episodes.parquet" / unit)
    (out / "summary.csv").write_text("point,mode\n")
    refused(final, "summary.csv is not the file it finished (its SHA-256 differs from the manifest's)")
    shutil.copy(finished / "summary.csv", out / "summary.csv")
    r = run_main(*SWEEP, "--out", out, "--resume")
    assert (r.returncode, r.stderr) == (0, "") and "nothing to resume" in r.stdout


def test_a_worker_that_never_answers_its_check_is_one_line_within_the_deadline(tmp_path):
    """A real LocalCluster worker blocks (a plugin that sleeps on import there): the check gives up after its
    deadline (3 s here, Dask's configuration uavsim.call-timeout), exit 2, one line, nothing written."""
    r = run_cli("sweep", "--sweep", "seed=1,2", "--runs", "1", "--episodes", "1", "--steps", "5", "--workers", "1",
                "-p", "hangs_on_workers", "--quiet", "--out", tmp_path / "out",
                env_extra={"DASK_UAVSIM__CALL_TIMEOUT": "3"})
    assert (r.returncode, r.stdout) == (2, ""), r.stderr
    assert r.stderr == ("uavsim: error: LocalCluster: workers: a worker (of 1) did not answer within 3 s when asked "
                        "for its uavsim version and plugins (a plugin that blocks on import there? a worker too "
                        "loaded?); the deadline is Dask's configuration uavsim.call-timeout\n")
    assert not (tmp_path / "out").exists()


def test_the_call_deadline_takes_dasks_durations_and_2_min():
    """Every form Dask's configuration takes for a duration (its parse_timedelta), and "2 min" as the docs write it;
    anything else is None (refused by call_timeout)."""
    import datetime

    import dask
    import yaml

    from uavsim import ScenarioError
    from uavsim.sweep.cluster import call_timeout, parse_duration

    taken = {"2 min": 120, "2min": 120, "2 mins": 120, "2 minutes": 120, "2m": 120, "90s": 90, "90": 90, "1.5 h": 5400,
             "1 hr": 3600, "30 sec": 30, "500ms": 0.5, "1 ms": 0.001, " 3 S ": 3, 90: 90, 1.5: 1.5,
             datetime.timedelta(minutes=2): 120}
    for value, seconds in taken.items():
        assert parse_duration(value) == pytest.approx(seconds), value
    for value in ("soon", "1h30m", "2 lightyears", "", True, None, [1], {"s": 1}):
        assert parse_duration(value) is None, value
    from_yaml = yaml.safe_load("uavsim: {call-timeout: 2 min}")  # as a Dask YAML file gives it
    with dask.config.set(from_yaml):
        assert call_timeout() == 120
    for value in (0, -1, 10**6, float("nan"), float("inf")):
        with dask.config.set({"uavsim.call-timeout": value}):
            with pytest.raises(ScenarioError, match=r"^<environment>: uavsim.call-timeout: must be a duration in "
                                                    r"seconds, more than 0 and less than 1,000,000 \(a number, or "
                                                    r"with a unit: 90s, 2 min, 1.5 h\)"):
                call_timeout()


@pytest.mark.slow
def test_a_1_ms_call_deadline_and_a_malformed_dask_yaml_are_one_line(tmp_path):
    args = ["sweep", "--sweep", "seed=1,2", "--runs", "1", "--episodes", "1", "--steps", "5", "--workers", "1",
            "--quiet", "--out", tmp_path / "out"]
    r = run_cli(*args, env_extra={"DASK_UAVSIM__CALL_TIMEOUT": "1 ms"})
    # Which call misses 1 ms first depends on the host; each says so in the same words.
    assert r.returncode == 2 and re.fullmatch(r"uavsim: error: LocalCluster: workers: [^\n]* within 0\.001 s [^\n]*; "
                                              r"the deadline is Dask's configuration uavsim\.call-timeout\n",
                                              r.stderr), r.stderr
    config = tmp_path / "dask"
    config.mkdir()
    (config / "uavsim.yaml").write_text("uavsim:\n  call-timeout: [1\n  x: : :\n")
    r = run_cli(*args, env_extra={"DASK_CONFIG": str(config)})
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: {config / 'uavsim.yaml'}: not a valid Dask configuration "
                                           "file (YAML): line 3, column 4: expected ',' or ']', but got ':'\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "-1", "'soon'", "[1]", "'2 weeks'"])
def test_a_bad_call_deadline_is_one_line(tmp_path, value):
    r = run_cli("sweep", "--sweep", "seed=1,2", "--runs", "1", "--episodes", "1", "--steps", "5", "--workers", "1",
                "--quiet", "--out", tmp_path / "out", env_extra={"DASK_UAVSIM__CALL_TIMEOUT": value})
    assert r.returncode == 2 and r.stderr.startswith("uavsim: error: <environment>: uavsim.call-timeout: must be a "
                                                     "duration in seconds, more than 0"), r.stderr
    assert len(r.stderr.splitlines()) == 1 and not (tmp_path / "out").exists()
