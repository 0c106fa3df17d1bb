"""Forged checkpoints on ``--resume``: every read bounded, every field checked against the scenario.

Each forgery is planted in a real interrupted folder (a plugin stops ``uavsim run`` after its first
unit), with the manifest's checksums made to match. ``--resume`` through the command line then exits
0 with one warning naming the forged file, simulates that unit's runs again, and writes the same
data files, byte for byte, as an uninterrupted run. Files far larger than uavsim writes (a zip bomb,
a header declaring 40 TB, a sparse 1 GiB JSON) are refused unread: the resuming process's peak
memory stays that of a clean resume.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLES, run_cli, run_main
from uavsim.io.columns import COLUMNS

# A dynamic scenario (a dynamicity check every 20 slots): its units have a timeline and events too.
ARGS = ["--runs", "2", "--episodes", "3", "--steps", "40", "--grid", "12", "--set", "dynamics.check_every=20",
        "--quiet"]
UNIT = "mode-0-runs-0-0"
SLOTS = 3 * 40
UAVS = 5


def col(name: str) -> str:
    """The array of a ``.rows.npz`` that holds the column ``name`` of ``episodes.csv``."""
    return f"v{COLUMNS.index(name) - 5}"


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> Path:
    """ARGS stopped (as by Ctrl-C) in run 1, after the unit of run 0 was kept."""
    out = tmp_path_factory.mktemp("interrupted") / "out"
    r = run_cli("run", *ARGS, "--batch", "1", "-p", "stop_after", "--out", out, env_extra={"UAVSIM_STOP_AFTER": "4"})
    assert r.returncode == 130, r.stderr
    finished = json.loads((out / "manifest.json").read_text())["finished"]
    assert [(e["mode"], e["runs"], e.get("timeline")) for e in finished] == [("0", [0], UNIT + ".npz")]
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """The data files of ARGS run without interruption (those the final manifest checksums)."""
    out = tmp_path_factory.mktemp("reference")
    assert run_main("run", *ARGS, "--out", out).returncode == 0
    names = json.loads((out / "manifest.json").read_text())["sha256"]
    assert {"episodes.csv", "events.csv", "allocations.csv"} <= set(names)
    return {name: (out / name).read_bytes() for name in names}


def copy(interrupted: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(interrupted, out)
    return out


def match_checksum(out: Path, path: Path) -> None:
    """Make the manifest's checksum of the unit file ``path`` match what it now holds."""
    key = {".json": "sha256", ".npz": "timeline_sha256"}[path.suffix]
    key = "columns_sha256" if path.name.endswith(".rows.npz") else key
    man = json.loads((out / "manifest.json").read_text())
    for entry in man["finished"]:
        if path.name in (entry["file"], entry["columns"], entry.get("timeline")):
            entry[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    (out / "manifest.json").write_text(json.dumps(man, indent=2))


def same_outputs(out: Path, reference: dict) -> None:
    for name, data in reference.items():
        assert (out / name).read_bytes() == data, name


# -- the forgeries ---------------------------------------------------------------------------------
def rows(edit):
    """A forgery of the unit's episode rows by column: ``edit`` changes its arrays, which are saved again."""
    def forge(out: Path) -> Path:
        path = out / ".partial" / f"{UNIT}.rows.npz"
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        edit(a)
        np.savez(path, **a)
        return path
    return forge


def unit_json(edit):
    """A forgery of the unit's allocations and events: ``edit`` changes its JSON."""
    def forge(out: Path) -> Path:
        path = out / ".partial" / f"{UNIT}.json"
        data = json.loads(path.read_text())
        assert data["allocations"] and data["events"], "the unit has rows to forge"
        edit(data)
        path.write_text(json.dumps(data))
        return path
    return forge


def timeline(write):
    """A forgery of the unit's throughput timeline: ``write(path, r0)`` writes the file anew."""
    def forge(out: Path) -> Path:
        path = out / ".partial" / f"{UNIT}.npz"
        with np.load(path, allow_pickle=False) as z:
            assert z.files == ["r0"] and z["r0"].shape == (SLOTS,)
            r0 = z["r0"]
        write(path, r0)
        return path
    return forge


def widen(a: dict) -> None:
    """A sixth UAV column in every block: still a well-formed pack, for a scenario of 5 UAVs."""
    lanes, width = int(a["lanes"][0]), int(a["width"][0])
    for k in ["role", *(k for k in a if k.startswith("v"))]:
        grid = a[k].reshape(len(a["episode"]), lanes, width)
        a[k] = np.concatenate([grid, grid[:, :, -1:]], axis=2).ravel()
    a["width"] = a["width"] + 1


def uav_999(a: dict) -> None:
    """The first block names its UAVs, the last one 999."""
    a["dense"] = np.array([False, True, True])
    a["uavs"] = np.array([0, 1, 2, 3, 999], dtype=np.int64)


def set_item(key: str, at: int, value):
    def edit(a: dict) -> None:
        a[key][at] = value
    return edit


def allocation(field: int, value):
    def edit(data: dict) -> None:
        data["allocations"][0][field] = value
    return edit


def renamed(mode: str):
    """The unit kept under another mode's label (its files and entry renamed, checksums unchanged)."""
    def forge(out: Path) -> Path:
        stem = f"mode-{mode}-runs-0-0"
        for suffix in (".json", ".rows.npz", ".npz"):
            (out / ".partial" / (UNIT + suffix)).rename(out / ".partial" / (stem + suffix))
        man = json.loads((out / "manifest.json").read_text())
        entry = man["finished"][0]
        entry.update(mode=mode, file=stem + ".json", columns=stem + ".rows.npz", timeline=stem + ".npz")
        (out / "manifest.json").write_text(json.dumps(man, indent=2))
        return out / ".partial" / (stem + ".json")
    return forge


FORGERIES = {
    # episode rows by column
    "episode 7 of 3": (rows(set_item("episode", 0, 7)), "'episode' holds [7, 1, 2]"),
    "an episode twice": (rows(set_item("episode", 1, 0)), "'episode' holds [0, 0, 2]"),
    "6 UAV columns for 5 UAVs": (rows(widen), "'role' has shape (18,), where uavsim writes (15,)"),
    "UAV id 999": (rows(uav_999), "'uavs' has shape (5,), where uavsim writes (0,)"),
    "region -7": (rows(set_item(col("region"), 0, -7)), "'region' holds -7, outside -1 .. 8"),
    "region 9 of 9": (rows(set_item(col("region"), 0, 9)), "'region' holds 9, outside -1 .. 8"),
    "moves -5": (rows(set_item(col("moves"), 0, -5)), "'moves' holds -5, outside 0 .. 40"),
    "transmissions 41 of 40 slots": (rows(set_item(col("transmissions"), 0, 41)), "'transmissions' holds 41"),
    "a negative throughput": (rows(set_item(col("throughput"), 0, -1.0)), "'throughput' holds a negative number"),
    "more energy than the battery holds": (rows(set_item(col("energy_end"), 0, 5000.5)),
                                           "'energy_end' holds 5000.5 J, more than a UAV of this scenario holds "
                                           "(5000 J)"),
    "a dropped column": (rows(lambda a: a.pop(col("lifetime"))), f"no '{col('lifetime')}' array (a column is missing)"),
    "an extra column": (rows(lambda a: a.update(v10=a["v0"])), "unexpected arrays v10"),
    "throughput as integers": (rows(lambda a: a.update({col("throughput"): a[col("throughput")].astype(np.int64)})),
                               f"'{col('throughput')}' is int64, where uavsim writes float64"),
    "a role of Python objects": (rows(lambda a: a.update(role=a["role"].astype(object))), "holds Python objects"),
    "a run of another unit": (rows(lambda a: a.update(runs=a["runs"] + 1)),
                              "its rows are not those of the runs the manifest lists"),
    "an unknown role code": (rows(set_item("role", 0, 9)), "'role' holds an unknown role code"),
    "a sensing UAV without a region": (rows(lambda a: (a[col("region")].__setitem__(a["role"] == 1, -1))),
                                       "a role does not go with its region"),
    # allocations and events
    "allocation of UAV 999": (unit_json(allocation(3, 999)), "allocation row 0: UAV 999 is not one of"),
    "allocation to region 10^18": (unit_json(allocation(5, 10 ** 18)),
                                   "allocation row 0: region 1000000000000000000 is outside -1 .. 8"),
    "hops -5": (unit_json(allocation(7, -5)), "allocation row 0: hops -5 is outside 0 .. 22"),
    "an allocation with 10^18 J": (unit_json(allocation(6, 1e18)), "allocation row 0: energy 1e+18 J is more than"),
    "time -1": (unit_json(allocation(1, -1)), "allocation row 0: time -1 is outside the schedule (0 .. 120"),
    "time after the schedule": (unit_json(allocation(1, 121)), "allocation row 0: time 121 is outside the schedule"),
    "a duplicate allocation row": (unit_json(lambda d: d["allocations"].insert(1, list(d["allocations"][0]))),
                                   "allocation rows 0 .. 0: UAVs [0], where an allocation lists UAVs 0 .. 4"),
    "no allocation rows": (unit_json(lambda d: d.update(allocations=[])), "allocations: run 0 has none"),
    "events [5, 6]": (unit_json(lambda d: d.update(events=[5, 6])), "event row 0: must be a list of 7 values"),
    "an event uavsim never logs": (unit_json(lambda d: d["events"][0].__setitem__(3, "meteor")),
                                   "event row 0: kind 'meteor' is not an event uavsim logs"),
    "an event of another run": (unit_json(lambda d: d["events"][0].__setitem__(2, 1)),
                                "event row 0: run 1 is not one of the unit's runs [0]"),
    "a unit file with a third list": (unit_json(lambda d: d.update(extra=[])),
                                      "not a unit file (an object of two lists"),
    # the throughput timeline
    "a timeline member named rX": (timeline(lambda p, r0: np.savez(p, rX=r0)), "arrays rX, where uavsim writes r0"),
    "a pickled timeline": (timeline(lambda p, r0: p.write_bytes(pickle.dumps({"r0": r0}))), "not a .npz archive"),
    "a timeline of Python objects": (timeline(lambda p, r0: np.savez(p, r0=r0.astype(object))),
                                     "holds Python objects"),
    # 10^6 slots of zeros deflate to 7.8 KiB at best: more than twice a 120-slot timeline, refused unread.
    "a timeline of 10^6 slots for 120": (timeline(lambda p, r0: np.savez_compressed(p, r0=np.zeros(10 ** 6))),
                                         "larger than uavsim writes for this unit"),
    "a timeline of 121 slots for 120": (timeline(lambda p, r0: np.savez(p, r0=np.append(r0, 0.0))),
                                        "'r0' is float64 of shape (121,), where uavsim writes float64 of shape (120,)"),
    "a negative throughput in the timeline": (timeline(lambda p, r0: np.savez(p, r0=r0 - 1e9)),
                                              "'r0' holds a negative or non-finite throughput"),
    # the unit's mode
    "a unit of mode custom": (renamed("custom"), "mode 'custom' is not a mode of this command (0)"),
    "a unit of mode 3": (renamed("3"), "mode '3' is not a mode of this command (0)"),
}


@pytest.mark.parametrize("forgery", list(FORGERIES))
def test_a_forged_unit_is_simulated_again_to_the_same_bytes(interrupted, reference, tmp_path, forgery):
    forge, says = FORGERIES[forgery]
    out = copy(interrupted, tmp_path)
    path = forge(out)
    if forgery.startswith("a unit of mode"):
        assert not (out / ".partial" / f"{UNIT}.json").exists()
    else:
        match_checksum(out, path)
    r = run_main("run", *ARGS, "--batch", "1", "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    line = r.stderr.splitlines()
    assert len(line) == 1 and line[0].startswith(f"uavsim: warning: {path}: "), r.stderr
    assert says in line[0] and line[0].endswith("; its runs are simulated again"), line[0]
    same_outputs(out, reference)
    assert json.loads((out / "manifest.json").read_text())["complete"] is True


def test_an_untouched_unit_is_kept(interrupted, reference, tmp_path):
    """The checks pass what uavsim wrote: no warning, run 0 is not simulated again (its rows are the unit's)."""
    out = copy(interrupted, tmp_path)
    r = run_main("run", *ARGS, "--batch", "1", "--out", out, "--resume")
    assert (r.returncode, r.stderr) == (0, "")
    same_outputs(out, reference)


# -- reads bounded: what the resuming process holds at its peak -----------------------------------
def npz_member(zf: zipfile.ZipFile, name: str, shape: tuple, data: bytes, repeat: int = 1,
               method: int = zipfile.ZIP_STORED) -> None:
    """A member ``name.npy`` of ``zf``: a float64 ``.npy`` header declaring ``shape``, then ``data``, ``repeat``
    times."""
    import io

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    info = zipfile.ZipInfo(name + ".npy", (2020, 1, 1, 0, 0, 0))
    info.compress_type = method
    with zf.open(info, "w", force_zip64=True) as f:
        f.write(header.getvalue())
        for _ in range(repeat):
            f.write(data)


def bomb(inflated: int):
    """The unit's rows with the throughput column replaced by ``inflated`` bytes of deflated zeros."""
    def forge(out: Path) -> Path:
        path = out / ".partial" / f"{UNIT}.rows.npz"
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        chunk = 1 << 20 if inflated >= 1 << 20 else inflated
        with zipfile.ZipFile(path, "w") as zf:
            for k, v in a.items():
                if k == col("throughput"):
                    npz_member(zf, k, (inflated // 8,), bytes(chunk), inflated // chunk, zipfile.ZIP_DEFLATED)
                else:
                    with zf.open(k + ".npy", "w") as f:
                        np.lib.format.write_array(f, v, allow_pickle=False)
        return path
    return forge


def terabytes(out: Path) -> Path:
    """The unit's rows whose throughput header declares 40 TB (5 * 10^12 float64) over 8 bytes of data."""
    path = out / ".partial" / f"{UNIT}.rows.npz"
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    with zipfile.ZipFile(path, "w") as zf:
        for k, v in a.items():
            if k == col("throughput"):
                npz_member(zf, k, (5 * 10 ** 12,), bytes(8))
            else:
                with zf.open(k + ".npy", "w") as f:
                    np.lib.format.write_array(f, v, allow_pickle=False)
    return path


def sparse_gigabyte(name: str):
    """The file ``name`` of the folder grown to 1 GiB of holes after its own bytes (nothing written to disk)."""
    def forge(out: Path) -> Path:
        path = out / name
        os.truncate(path, 1 << 30)
        return path
    return forge


def peak_kib(args) -> tuple[int, str, int]:
    """``uavsim ARGS`` in a child process: its exit code, its stderr and its peak resident memory in KiB (from the
    kernel's accounting of that child alone, ``wait4``)."""
    script = Path(sys.executable).parent / "uavsim"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.Popen([str(script), *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    err = p.stderr.read().decode()
    p.stderr.close()
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode, err, usage.ru_maxrss


BOUNDED = {
    # (forgery, checksum made to match, what the warning or the refusal says)
    "a 256 MiB zip bomb": (bomb(256 << 20), True, "larger than uavsim writes for this unit"),
    "a zip bomb small enough on disk": (bomb(8 << 20), True, "once inflated, more than"),
    "a header declaring 40 TB": (terabytes, True, "declares shape (5000000000000,) of float64"),
    "a sparse 1 GiB unit JSON": (sparse_gigabyte(f".partial/{UNIT}.json"), False,
                                 "1.0 GiB: larger than uavsim writes for this unit"),
    "a sparse 1 GiB timeline": (sparse_gigabyte(f".partial/{UNIT}.npz"), False,
                                "1.0 GiB: larger than uavsim writes for this unit"),
    "a sparse 1 GiB manifest": (sparse_gigabyte("manifest.json"), False, "unreadable manifest ('1.0 GiB, more than"),
}


@pytest.fixture(scope="module")
def clean_peak(interrupted, tmp_path_factory) -> int:
    """The peak memory (KiB) of resuming the untouched interrupted folder in a child process."""
    out = copy(interrupted, tmp_path_factory.mktemp("clean"))
    code, err, kib = peak_kib(["run", *ARGS, "--batch", "1", "--out", out, "--resume"])
    assert (code, err) == (0, ""), err
    return kib


@pytest.mark.slow
@pytest.mark.parametrize("case", list(BOUNDED))
def test_a_file_far_larger_than_uavsim_writes_is_refused_unread(interrupted, reference, clean_peak, tmp_path, case):
    forge, matched, says = BOUNDED[case]
    out = copy(interrupted, tmp_path)
    path = forge(out)
    if matched:
        match_checksum(out, path)
    size = path.stat().st_size
    code, err, kib = peak_kib(["run", *ARGS, "--batch", "1", "--out", out, "--resume"])
    lines = err.splitlines()
    assert len(lines) == 1 and says in lines[0], err
    if path.name == "manifest.json":  # not a manifest uavsim wrote: refused, nothing rewritten
        assert code == 2 and lines[0].startswith(f"uavsim: error: {path}: "), err
        assert path.stat().st_size == size and not (out / "episodes.csv").exists()
    else:
        assert code == 0 and lines[0].startswith(f"uavsim: warning: {path}: "), err
        same_outputs(out, reference)
    # Nothing of the file was inflated or read into memory: the peak is a clean resume's, give or take 64 MiB
    # (read, the small bomb would add 8 MiB, the others 256 MiB to 40 TB).
    assert kib < clean_peak + (64 << 10), (kib, clean_peak)
