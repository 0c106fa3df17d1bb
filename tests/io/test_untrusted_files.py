"""``plot`` and ``animate`` trust no file of the folder they read.

Each case damages one file of a real ``run --positions`` folder the way a hostile editor could (a deleted row, a
forged index, NaN, a zip bomb, a manifest of 100,000 brackets, ...) and runs the real command line
(:func:`uavsim.cli.main`, in-process): exit 2, exactly the one line given here, and nothing written.
"""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli, run_main

ROOT = Path(__file__).resolve().parents[2]
FIRE = [str(ROOT / "scenarios" / "dynamic-wildfire.toml"), "--runs", "2", "--episodes", "2", "--steps", "40",
        "--grid", "12", "--regions", "9", "--set", "plugin.wildfire.ignitions=[[1, 10]]",
        "--set", "dynamics.check_every=20", "--set", "disaster.every=4", "--quiet"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A dynamic run with its positions every 4 slots: 2 runs x 2 episodes x 5 UAVs = 20 rows, 20 frames a run."""
    out = tmp_path_factory.mktemp("recorded") / "rec"
    r = run_cli("run", *FIRE, "--positions", "--every", "4", "--out", out)
    assert r.returncode == 0, r.stderr
    return out


def cli(*args) -> tuple[int, str]:
    r = run_main(*args)
    return r.returncode, r.stderr


def listing(folder: Path) -> dict:
    return {p.relative_to(folder): p.stat().st_mtime_ns for p in folder.rglob("*")}


def edit_line(path: Path, n: int, change) -> None:
    lines = path.read_text().splitlines()
    lines[n - 1] = change(lines[n - 1])
    path.write_text("\n".join(lines) + "\n")


def cell(n: int, column: int, value: str):
    def change(path: Path):
        edit_line(path, n, lambda line: ",".join(value if i == column else c for i, c in enumerate(line.split(","))))
    return change


def drop_line(n: int):
    def change(path: Path):
        lines = path.read_text().splitlines()
        del lines[n - 1]
        path.write_text("\n".join(lines) + "\n")
    return change


def manifest_key(key: str, value):
    def change(path: Path):
        m = json.loads(path.read_text())
        m[key] = value
        path.write_text(json.dumps(m))
    return change


def repack(change_arrays):
    """Rewrite positions.npz after ``change_arrays(arrays, meta)`` (both edited in place; ``meta`` written back
    unless the change replaced ``arrays["meta"]`` itself)."""
    def change(path: Path):
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        original = arrays["meta"]
        meta = json.loads(str(original))
        change_arrays(arrays, meta)
        if arrays.get("meta") is original:
            arrays["meta"] = np.array(json.dumps(meta))
        np.savez_compressed(path, **arrays)
    return change


def _meta(key, value):
    def f(arrays, meta):
        meta[key] = value
    return f


def _role_99(arrays, meta):
    arrays["run0_role"][3, 1] = 99


def _bomb(path: Path) -> None:
    # 64 MiB of zeros in 64 KiB: refused from the zip's directory, before anything is inflated.
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as z:
        with z.open("run0_extra.npy", "w") as f:
            np.lib.format.write_array(f, np.zeros(64 << 20, dtype=np.uint8))


def _sparse(size: int):
    def change(path: Path):
        with open(path, "r+b") as f:
            f.truncate(size)
    return change


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


# (file, change, command arguments after the folder, the message after "uavsim: error: ")
EP, TL, MF, POS = "episodes.csv", "throughput_over_time.csv", "manifest.json", "positions.npz"
CASES = {
    # episodes.csv: completeness, indices, finite numbers, size
    "row-deleted": (EP, drop_line(5), [], "{f}/episodes.csv: rows: no row for mode 0, run 0, episode 0, UAV 3: 19 of "
                    "the 20 rows manifest.json announces (every mode x run x episode x UAV once)"),
    "cut-at-a-row": (EP, lambda p: p.write_text("\n".join(p.read_text().splitlines()[:12]) + "\n"), [],
                     "{f}/episodes.csv: rows: no row for mode 0, run 1, episode 0, UAV 1: 11 of the 20 rows "
                     "manifest.json announces (every mode x run x episode x UAV once)"),
    "cut-in-a-row": (EP, lambda p: p.write_bytes(p.read_bytes()[:700]), [],
                     "{f}/episodes.csv: line 6: 13 cells where the header has 15"),
    "run-negative": (EP, cell(2, 1, "-5"), [], "{f}/episodes.csv: line 2: run -5 is outside 0..1, the manifest's runs"),
    "run-huge": (EP, cell(2, 1, str(10**18)), [],
                 "{f}/episodes.csv: line 2: run: '1000000000000000000' is not an integer of at most 2^53 in size"),
    "row-too-many": (EP, lambda p: p.write_text(p.read_text() + p.read_text().splitlines()[1] + "\n"), [],
                     "{f}/episodes.csv: line 22: more rows than the 20 manifest.json announces"),
    "row-repeated": (EP, lambda p: edit_line(p, 3, lambda _: p.read_text().splitlines()[1]), [],
                     "{f}/episodes.csv: line 3: a second row for mode 0, run 0, episode 0, UAV 0"),
    "nan": (EP, cell(2, 6, "nan"), [],
            "{f}/episodes.csv: line 2: throughput: 'nan' is not a finite number of at most 1e100 in size"),
    "inf": (EP, cell(2, 13, "inf"), [],
            "{f}/episodes.csv: line 2: consumption_rate: 'inf' is not a finite number of at most 1e100 in size"),
    "1e308": (EP, cell(2, 6, "1e308"), [],
              "{f}/episodes.csv: line 2: throughput: '1e308' is not a finite number of at most 1e100 in size"),
    "role-unknown": (EP, cell(2, 4, "pilot"), [], "{f}/episodes.csv: line 2: role 'pilot' is none of relay, sensing, "
                     "idle, failed"),
    "150-MB": (EP, _sparse(150 << 20), [], "{f}/episodes.csv: size: 150.0 MiB is more than the 20 rows manifest.json "
               "announces can take (187.7 KiB): not the file uavsim wrote"),
    # throughput_over_time.csv
    "timeline-inf": (TL, cell(5, 3, "inf"), ["--metrics", "timeline"],
                     "{f}/throughput_over_time.csv: line 5: not a row of throughput_over_time.csv"),
    "timeline-nan-band": (TL, cell(5, 4, "nan"), ["--metrics", "timeline"],
                          "{f}/throughput_over_time.csv: line 5: not a row of throughput_over_time.csv"),
    "timeline-row-deleted": (TL, drop_line(5), ["--metrics", "timeline"],
                             "{f}/throughput_over_time.csv: rows: no row for mode 0, slots 3..4 (every mode's 80 "
                             "windows once)"),
    "timeline-window-forged": (TL, cell(5, 2, "9"), ["--metrics", "timeline"],
                               "{f}/throughput_over_time.csv: line 5: slots 3..9 are not a window of 1 slots of the "
                               "mission"),
    "allocations-run-forged": ("allocations.csv", cell(2, 2, "7"), ["--metrics", "timeline"],
                               "{f}/allocations.csv: line 2: run 7 is outside 0..1"),
    # manifest.json
    "manifest-brackets": (MF, lambda p: p.write_text("[" * 100_000), [],
                          "{f}/manifest.json: unreadable manifest (nested 100000 deep, more than the 32 such a file "
                          "can have)"),
    "manifest-1GB": (MF, _sparse(1 << 30), [],
                     "{f}/manifest.json: unreadable manifest (1.0 GiB, more than the 64.0 MiB such a file can have)"),
    "manifest-modes-5": (MF, manifest_key("modes", 5), [],
                         "{f}/manifest.json: modes: must be a list of 1 to 1000 objects with a mode each, got 5"),
    "manifest-modes-empty-object": (MF, manifest_key("modes", [{}]), [],
                                    "{f}/manifest.json: modes: must be a list of 1 to 1000 objects with a mode each, "
                                    "got [{{}}]"),
    "manifest-outputs-5": (MF, manifest_key("outputs", 5), [],
                           "{f}/manifest.json: outputs: must be a list of file names, got 5"),
    "manifest-runs-string": (MF, lambda p: p.write_text(p.read_text().replace('"runs": 2', '"runs": "2"', 1)), [],
                             "{f}/manifest.json: scenario.runs: must be an integer, got '2'"),
    "manifest-nan": (MF, lambda p: p.write_text(p.read_text().replace('"runs": 2', '"runs": NaN', 1)), [],
                     "{f}/manifest.json: unreadable manifest (not JSON (NaN is not a JSON number))"),
}

ANIMATE = {
    "truncated": (POS, _truncate, [],
                  "{f}/positions.npz: unreadable positions record (not a .npz archive (File is not a zip file))"),
    "meta-a-list": (POS, repack(lambda a, m: a.update(meta=np.array(json.dumps([1, 2])))), [],
                    "{f}/positions.npz: meta: must be a JSON object, got list"),
    "no-flights": (POS, repack(lambda a, m: a.pop("run0_flights")), [], "{f}/positions.npz: run0_flights: missing"),
    "no-time": (POS, repack(lambda a, m: a.pop("run0_time")), [], "{f}/positions.npz: run0_time: missing"),
    "regions-0-0": (POS, repack(_meta("regions", [0, 0])), [],
                    "{f}/positions.npz: meta.regions: is [0, 0], where manifest.json says [3, 3]"),
    "role-99": (POS, repack(_role_99), [], "{f}/positions.npz: run0_role: holds role code 99; the codes are 0..4 "
                "(absent, idle, sensing, relay, failed)"),
    "cells-off-grid": (POS, repack(lambda a, m: a["run0_cells"].__setitem__((2, 1), (50, 1))), [],
                       "{f}/positions.npz: run0_cells: holds a cell outside the 12x12 grid"),
    "nan-priority": (POS, repack(lambda a, m: a["run0_priority"].__setitem__((2, 1), np.nan)), [],
                     "{f}/positions.npz: run0_priority: holds a value that is not finite or outside [0, 1e+06]"),
    "flight-of-no-uav": (POS, repack(lambda a, m: a.update(run0_flights=np.array([[4, 9, 0, 0, 1, 1, 3]]))), [],
                         "{f}/positions.npz: run0_flights: holds a flight of a UAV outside 0..4"),
    "wrong-shape": (POS, repack(lambda a, m: a.update(run0_cells=np.zeros((20, 6, 2), dtype=np.int16))), [],
                    "{f}/positions.npz: run0_cells: has shape (20, 6, 2) of int16; a record of this folder's scenario "
                    "has (20, 5, 2) of integers"),
    "extra-array": (POS, repack(lambda a, m: a.update(notes=np.zeros(3))), [],
                    "{f}/positions.npz: notes: is no array of a positions record"),
    "zip-bomb": (POS, _bomb, [], "{f}/positions.npz: unreadable positions record (its arrays hold 64.0 MiB once "
                 "inflated, more than the 1.2 MiB such a file can have (sizes read from the zip's directory))"),
    "frame-budget": (None, None, ["--max-frames", "5"], "<command line>: --max-frames: 20 frames chosen, more than 5: "
                     "choose fewer with --episodes A:B or --every K, or raise --max-frames"),
    "out-a-folder": (None, lambda f: (f / "x.gif").mkdir(), ["--out", "{f}/x.gif"],
                     "<command line>: --out: '{f}/x.gif' is a folder; give a file name"),
    "out-not-writable": (None, None, ["--out", "/sys/x.gif"],
                         "<command line>: --out: cannot write in '/sys' (Permission denied)"),
}


def _check(recorded, tmp_path, command, case):
    name, change, args, message = case
    folder = tmp_path / "f"
    shutil.copytree(recorded, folder)
    if change is not None:
        change(folder / name if name else folder)
    before = listing(folder)
    code, err = cli(command, folder, *[a.format(f=folder) for a in args])
    assert (code, err) == (2, f"uavsim: error: {message.format(f=folder)}\n")
    assert listing(folder) == before  # nothing written, nothing left behind


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_plot_refuses_a_damaged_file_in_one_line_and_writes_nothing(recorded, tmp_path, case):
    _check(recorded, tmp_path, "plot", CASES[case])


@pytest.mark.parametrize("case", list(ANIMATE))
def test_animate_refuses_a_damaged_record_in_one_line_and_writes_nothing(recorded, tmp_path, case):
    _check(recorded, tmp_path, "animate", ANIMATE[case])


def test_plot_out_an_existing_file_is_refused_before_anything_is_read(recorded, tmp_path):
    target = tmp_path / "taken"
    target.write_text("mine")
    code, err = cli("plot", recorded, "--out", target)
    assert (code, err) == (2, f"uavsim: error: <command line>: --out: '{target}' exists and is not a folder\n")
    assert target.read_text() == "mine"


def test_a_parquet_folder_is_held_to_the_same_rules(recorded, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from uavsim.io.outfolder import read_manifest
    from uavsim.viz.redraw import load_results

    folder = tmp_path / "pq"
    shutil.copytree(recorded, folder)
    load_results(folder, read_manifest(folder)).save_parquet(folder / "episodes.parquet")
    (folder / "episodes.csv").unlink()
    code, err = cli("plot", folder, "--metrics", "throughput", "--out", tmp_path / "ok", "--format", "png")
    assert code == 0, err
    table = pq.read_table(folder / "episodes.parquet")
    throughput = table.column("throughput").to_pylist()
    throughput[0] = float("nan")
    pq.write_table(table.set_column(table.column_names.index("throughput"), "throughput", pa.array(throughput)),
                   folder / "episodes.parquet")
    code, err = cli("plot", folder, "--metrics", "throughput", "--out", tmp_path / "no")
    assert (code, err) == (2, f"uavsim: error: {folder}/episodes.parquet: line 2: throughput: nan is not a finite "
                              "number of at most 1e100 in size\n")
    pq.write_table(table.slice(1), folder / "episodes.parquet")  # a row deleted
    code, err = cli("plot", folder, "--metrics", "throughput", "--out", tmp_path / "no")
    assert (code, err) == (2, f"uavsim: error: {folder}/episodes.parquet: rows: 19 rows, where manifest.json "
                              "announces 20 (every mode x run x episode x UAV once)\n")
    assert not (tmp_path / "no").exists()


def test_every_figure_csv_of_plot_is_finite_and_a_non_finite_table_is_never_written(recorded, tmp_path):
    from uavsim.io.results import ResultError
    from uavsim.viz.figures import curve_table, write_table

    code, err = cli("plot", recorded, "--out", tmp_path / "p", "--format", "png")
    assert code == 0, err
    tables = sorted((tmp_path / "p").glob("*.csv"))
    assert [t.name for t in tables] == ["energy_consumption_rate.csv", "network_lifetime.csv", "sum_throughput.csv",
                                        "throughput_over_time.csv"]
    for t in tables:
        numbers = [float(c) for line in t.read_text().splitlines()[1:] for c in line.split(",")[1:]]
        assert numbers and np.isfinite(numbers).all(), t.name
    with pytest.raises(ResultError, match=r"x.csv would hold nan: a non-finite figure value is a bug"):
        write_table(tmp_path, "x", ["a"], [["mode 0", float("nan")]])
    with pytest.raises(ResultError, match=r"a figure table would hold inf: a non-finite figure value is a bug"):
        curve_table([("mode 0", np.array([[1.0, np.inf]]))])
    assert not (tmp_path / "x.csv").exists()
    write_table(tmp_path, "y", ["a"], [["nan", 1.0]])  # a text that reads "nan" is text
    assert (tmp_path / "y.csv").read_text() == "a\nnan,1.0\n"


def test_the_gif_is_streamed_frame_by_frame(recorded, tmp_path):
    """Memory stays flat: each frame is in the file as soon as it is grabbed, none is kept for the end."""
    from PIL import Image

    from uavsim.viz import style
    from uavsim.viz.animate import streaming_gif

    fig = style.plt().figure(figsize=(2, 2), dpi=50)
    fig.canvas.draw()
    writer = streaming_gif(fps=10)
    path = tmp_path / "s.gif"
    writer.setup(fig, path, dpi=50)
    sizes = []
    for k in range(3):
        fig.set_facecolor(f"{0.2 + 0.3 * k}")
        fig.canvas.draw()
        writer.grab_frame()
        writer.file.flush()
        sizes.append(path.stat().st_size)
    writer.finish()
    style.plt().close(fig)
    assert 0 < sizes[0] < sizes[1] < sizes[2] < path.stat().st_size
    with Image.open(path) as im:
        assert im.n_frames == 3 and im.info["duration"] == 100 and im.info["loop"] == 0


@pytest.fixture
def read_only(tmp_path):
    """A read-only file system (a tmpfs remounted ro), or a skip where none can be mounted."""
    import subprocess

    path = tmp_path / "ro"
    path.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(path)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root and a kernel that allows it)")
    (path / "sub").mkdir()
    subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True)
    yield path
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_an_out_on_a_read_only_file_system_is_one_line_before_drawing(recorded, read_only):
    code, err = cli("animate", recorded, "--out", read_only / "x.gif")
    assert (code, err) == (2, f"uavsim: error: <command line>: --out: cannot write in '{read_only}' (Read-only file "
                              "system)\n")
    code, err = cli("plot", recorded, "--out", read_only / "sub" / "figures")
    assert (code, err) == (2, f"uavsim: error: <command line>: --out: cannot write in '{read_only / 'sub'}' "
                              "(Read-only file system)\n")
    assert sorted(p.name for p in read_only.rglob("*")) == ["sub"]


@pytest.mark.slow
def test_an_out_without_permission_is_one_line_not_an_internal_error(recorded, tmp_path):
    """A folder on the way without search permission (``chmod 666``) is refused as unreachable, a folder without
    write permission as unwritable: exit 2, one line, for plot's --out, animate's --out and the folder plot reads."""
    import os
    import subprocess
    import sys

    setpriv = shutil.which("setpriv")
    if os.geteuid() != 0 or setpriv is None:
        pytest.skip("needs root and setpriv, to run the command without the right to override permissions")
    no_search, no_write = tmp_path / "no-search", tmp_path / "no-write"
    shutil.copytree(recorded, no_search / "rec")
    no_write.mkdir()
    os.chmod(no_search, 0o666)
    os.chmod(no_write, 0o555)
    # Root ignores permissions; without CAP_DAC_OVERRIDE it meets them as any user does.
    drop = [setpriv, "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-dac_override,-dac_read_search",
            str(Path(sys.executable).parent / "uavsim")]
    cases = [
        (["plot", recorded, "--out", no_search / "figures"], f"<command line>: --out: cannot reach "
         f"'{no_search / 'figures'}' (Permission denied)"),
        (["plot", recorded, "--out", no_write], f"<command line>: --out: cannot write in '{no_write}' "
         "(Permission denied)"),
        (["animate", recorded, "--out", no_search / "x.gif"], f"<command line>: --out: cannot reach "
         f"'{no_search / 'x.gif'}' (Permission denied)"),
        (["plot", no_search / "rec", "--out", tmp_path / "figures"], f"{no_search / 'rec'}: unreadable "
         "(Permission denied)"),
    ]
    try:
        for args, message in cases:
            r = subprocess.run([*drop, *map(str, args), "--quiet"] if args[0] == "plot" else [*drop, *map(str, args)],
                               capture_output=True, text=True, timeout=300)
            assert (r.returncode, r.stderr) == (2, f"uavsim: error: {message}\n")
        assert sorted(p.name for p in no_write.iterdir()) == [] and not (tmp_path / "figures").exists()
    finally:
        os.chmod(no_search, 0o755)


def test_read_npz_bounds_only_the_arrays_it_reads(tmp_path):
    from uavsim.io.untrusted import UntrustedFile, npz_headers, read_npz

    path = tmp_path / "a.npz"
    np.savez_compressed(path, big=np.zeros(2 << 20, dtype=np.uint8), small=np.arange(3))
    assert read_npz(path, ["small"], 1 << 20)["small"].tolist() == [0, 1, 2]
    with pytest.raises(UntrustedFile, match=r"its arrays hold 2\.0 MiB once inflated, more than the 1\.0 MiB"):
        read_npz(path, ["big"], 1 << 20)
    with pytest.raises(UntrustedFile, match=r"its arrays hold 2\.0 MiB once inflated"):
        npz_headers(path, 1 << 20)
    assert npz_headers(path, 4 << 20) == {"big": ((2 << 20,), np.dtype(np.uint8)), "small": ((3,), np.dtype(int))}
