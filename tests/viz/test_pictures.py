"""Pictures: ``run --positions``, ``uavsim animate`` and ``uavsim plot``, through the real command line."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import run_cli, run_on_terminal

ROOT = Path(__file__).resolve().parents[2]
FIRE = [str(ROOT / "scenarios" / "dynamic-wildfire.toml"), "--runs", "3", "--episodes", "3", "--steps", "40",
        "--grid", "12", "--regions", "9", "--set", "plugin.wildfire.ignitions=[[1, 10]]",
        "--set", "dynamics.check_every=20", "--set", "disaster.every=4", "--quiet"]
RESULTS = ("episodes.csv", "events.csv", "allocations.csv", "throughput_over_time.csv")


def listing(folder: Path) -> dict:
    return {p.relative_to(folder): p.stat().st_mtime_ns for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def fire(tmp_path_factory):
    """The same small wildfire without and with --positions (every 4 slots: 30 frames per run)."""
    base = tmp_path_factory.mktemp("fire")
    plain, rec = base / "plain", base / "positions"
    r = run_cli("run", *FIRE, "--out", plain)
    assert r.returncode == 0, r.stderr
    r = run_cli("run", *FIRE, "--positions", "--every", "4", "--out", rec)
    assert r.returncode == 0, r.stderr
    return plain, rec


@pytest.mark.slow
def test_positions_change_no_result_and_record_every_k_slots(fire):
    plain, rec = fire
    for name in RESULTS:
        assert (plain / name).read_bytes() == (rec / name).read_bytes(), name
    manifest = json.loads((rec / "manifest.json").read_text())
    assert "positions.npz" in manifest["outputs"] and manifest["identity"]["positions"] == 4
    assert "positions.npz" not in json.loads((plain / "manifest.json").read_text())["outputs"]
    with np.load(rec / "positions.npz") as z:
        meta = json.loads(str(z["meta"]))
        assert meta["runs"] == [0, 1, 2] and meta["every"] == 4
        for run in range(3):
            time = z[f"run{run}_time"]
            assert time.tolist() == list(range(4, 121, 4))
            cells = z[f"run{run}_cells"]
            assert cells.shape == (30, 5, 2) and cells.min() >= 0 and cells.max() < 12
            role = z[f"run{run}_role"]
            assert ((role == meta["roles"].index("relay")).sum(axis=1) == 1).all()  # one relay at every frame
            hazard = z[f"run{run}_hazard"]
            assert hazard.shape == (30, 12, 12) and (hazard == 1).any() and (hazard[-1] != hazard[0]).any()
            # The priorities are the fire's: base 0.01 plus the share of each region's 4x4 cells burning.
            share = (hazard == 1).reshape(30, 3, 4, 3, 4).mean(axis=(2, 4)).reshape(30, 9)
            assert np.allclose(z[f"run{run}_priority"], 0.01 + share, atol=1e-6)
            # Every re-allocation flight starts where the UAV stood and ends at its new region's centre.
            for t, u, fx, fy, tx, ty, slots in z[f"run{run}_flights"]:
                assert (tx % 4, ty % 4) == (2, 2) and slots >= 0
    # The sum throughput per slot (mean over each window of 4 slots) adds up to episodes.csv's.
    episodes = np.loadtxt(rec / "episodes.csv", delimiter=",", skiprows=1, usecols=(1, 2, 6))
    with np.load(rec / "positions.npz") as z:
        for run in range(3):
            per_episode = z[f"run{run}_sum_rate"].reshape(3, 10).sum(axis=1) * 4
            expected = [episodes[(episodes[:, 0] == run) & (episodes[:, 1] == e), 2].sum() for e in range(3)]
            assert np.allclose(per_episode, expected)


@pytest.mark.slow
def test_positions_do_not_depend_on_batching_or_workers(fire, tmp_path):
    _, rec = fire
    r = run_cli("run", *FIRE, "--positions", "--every", "4", "--batch", "1", "--jobs", "2", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    with np.load(rec / "positions.npz") as a, np.load(tmp_path / "positions.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            assert np.array_equal(a[key], b[key]), key


@pytest.mark.slow
def test_positions_survive_an_interruption_and_resume(fire, tmp_path):
    _, rec = fire
    args = [*FIRE, "--positions", "--every", "4", "--batch", "1", "--out", tmp_path]
    r = run_cli("run", *args, "-p", "stop_after_run0")
    assert r.returncode == 130 and not (tmp_path / "positions.npz").exists()
    assert run_cli("run", *args, "--resume").returncode == 0
    with np.load(rec / "positions.npz") as a, np.load(tmp_path / "positions.npz") as b:
        for key in a.files:
            assert np.array_equal(a[key], b[key]), key
    assert not (tmp_path / ".partial").exists()


@pytest.mark.slow
def test_animate_writes_a_gif_of_the_chosen_frames(fire, tmp_path):
    _, rec = fire
    out = tmp_path / "fire.gif"
    r = run_cli("animate", rec, "--run", "1", "--out", out)
    assert r.returncode == 0, r.stderr
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 30 and im.size == (560, 440)
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(29)
        last = np.asarray(im.convert("RGB"), dtype=int)
    assert (np.abs(first - last).sum(axis=2) > 60).mean() > 0.01  # the fire and the UAVs have moved
    out = tmp_path / "part.gif"
    r = run_cli("animate", rec, "--episodes", "1:3", "--every", "2", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    with Image.open(out) as im:
        assert im.n_frames == 10 and im.size == (560, 440)


@pytest.mark.slow
def test_animate_shows_a_progress_bar_on_a_terminal(fire, tmp_path):
    _, rec = fire
    returncode, seen = run_on_terminal("animate", rec, "--every", "3", "--out", tmp_path / "a.gif")
    assert returncode == 0
    assert b"0/10 [" in seen and b"frame/s" in seen


@pytest.mark.slow
def test_animate_mp4_needs_ffmpeg(fire, tmp_path):
    _, rec = fire
    out = tmp_path / "fire.mp4"
    r = run_cli("animate", rec, "--episodes", "0", "--out", out)
    if shutil.which("ffmpeg") is None:
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "ffmpeg" in r.stderr
        assert not out.exists() and list(tmp_path.iterdir()) == []
    else:
        assert r.returncode == 0, r.stderr
        assert out.read_bytes()[4:8] == b"ftyp"


@pytest.mark.parametrize("args, needle", [
    (["animate", "{empty}"], "{empty}: manifest.json: missing: not an output folder"),
    (["animate", "{plain}"], "{plain}: positions.npz: missing: make it with"),
    (["animate", "{rec}", "--run", "3"], "<command line>: --run: run 3 is not in"),
    (["animate", "{rec}", "--episodes", "2:4"], "<command line>: --episodes: '2:4' is outside the folder's episodes 0:3"),
    (["animate", "{rec}", "--out", "{tmp}/x.avi"], "<command line>: --out: unknown format '.avi'"),
    (["plot", "{empty}"], "{empty}: manifest.json: missing: not an output folder"),
    (["plot", "{rec}", "--format", "png,bmp", "--out", "{tmp}/p"], "<command line>: --format: unknown format 'bmp'"),
    (["plot", "{rec}", "--modes", "3", "--out", "{tmp}/p"], "<command line>: --modes: unknown mode '3' (available: 0)"),
    (["plot", "{rec}", "--metrics", "speed", "--out", "{tmp}/p"], "<command line>: --metrics: unknown metric 'speed'"),
])
@pytest.mark.slow
def test_bad_input_is_one_line_exit_2_and_writes_nothing(fire, tmp_path, args, needle):
    plain, rec = fire
    empty = tmp_path / "empty"
    empty.mkdir()
    names = {"empty": empty, "plain": plain, "rec": rec, "tmp": tmp_path}
    before = {f: listing(f) for f in (plain, rec, tmp_path)}
    r = run_cli(*[a.format(**names) for a in args])
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("uavsim: error: " + needle.format(**names)), r.stderr
    assert {f: listing(f) for f in (plain, rec, tmp_path)} == before


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    r = run_cli("compare", *FIRE, "--runs", "2", "--modes", "0,4", "--out", out)
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.slow
def test_compare_writes_pdf_and_plot_redraws_the_same_data(compared, tmp_path):
    figures = ("sum_throughput", "network_lifetime", "energy_consumption_rate", "throughput_over_time")
    for stem in figures:
        assert (compared / f"{stem}.pdf").read_bytes().startswith(b"%PDF-")
    r = run_cli("plot", compared, "--format", "pdf,svg", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    for stem in figures:
        assert (tmp_path / f"{stem}.csv").read_bytes() == (compared / f"{stem}.csv").read_bytes(), stem
        assert (tmp_path / f"{stem}.pdf").read_bytes().startswith(b"%PDF-")
        assert b"<svg" in (tmp_path / f"{stem}.svg").read_bytes()[:500]
        assert not (tmp_path / f"{stem}.png").exists()
    # The CSV is what the figure draws: the mean over runs of the sum over UAVs, per mode and episode.
    rows = np.loadtxt(compared / "episodes.csv", delimiter=",", skiprows=1, usecols=(0, 1, 2, 6))
    table = [line.split(",") for line in (compared / "sum_throughput.csv").read_text().splitlines()[1:]]
    for series, episode, mean, *_ in table:
        mode = int(series.split()[0])  # "0 proposed", "4 random-walk mobility"
        mine = rows[(rows[:, 0] == mode) & (rows[:, 2] == int(episode) - 1)]
        assert float(mean) == pytest.approx(mine[:, 3].sum() / 2)


@pytest.mark.slow
def test_plot_redraws_a_parquet_folder_as_its_csv_twin(compared, tmp_path):
    # `compare --format parquet` writes episodes.parquet instead of episodes.csv; plot reads either.
    pq_out = tmp_path / "pq"
    r = run_cli("compare", *FIRE, "--runs", "2", "--modes", "0,4", "--format", "parquet", "--out", pq_out)
    assert r.returncode == 0, r.stderr
    assert not (pq_out / "episodes.csv").exists()
    r = run_cli("plot", pq_out, "--metrics", "throughput,lifetime,consumption_rate", "--format", "png",
                "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr
    for stem in ("sum_throughput", "network_lifetime", "energy_consumption_rate"):
        assert (tmp_path / "p" / f"{stem}.csv").read_bytes() == (compared / f"{stem}.csv").read_bytes(), stem
    (pq_out / "episodes.parquet").write_bytes(b"PAR1 not really")
    r = run_cli("plot", pq_out, "--metrics", "throughput", "--out", tmp_path / "q")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"uavsim: error: {pq_out / 'episodes.parquet'}: unreadable")
    assert not (tmp_path / "q").exists()


@pytest.mark.slow
def test_plot_one_mode_one_metric(compared, tmp_path):
    r = run_cli("plot", compared, "--modes", "4", "--metrics", "throughput", "--format", "png", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sum_throughput.csv", "sum_throughput.png"]
    assert {line.split(",")[0] for line in (tmp_path / "sum_throughput.csv").read_text().splitlines()[1:]} \
        == {"4 random-walk mobility"}
    with Image.open(tmp_path / "sum_throughput.png") as im:
        assert 3.0 * 200 < im.size[0] <= 3.5 * 200  # one column (3.5 in, cropped tight) at 200 dpi


@pytest.mark.slow
def test_plot_incomplete_folder_says_what_is_missing_and_draws_the_rest_when_asked(compared, tmp_path):
    folder = tmp_path / "cut"
    shutil.copytree(compared, folder)
    (folder / "episodes.csv").unlink()
    before = listing(folder)
    r = run_cli("plot", folder)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith(f"uavsim: error: {folder}/episodes.csv: missing: needed for the throughput figure; "
                               "draw the rest with --metrics timeline"), r.stderr
    assert listing(folder) == before
    r = run_cli("plot", folder, "--metrics", "timeline", "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "p" / "throughput_over_time.csv").read_bytes() == \
        (compared / "throughput_over_time.csv").read_bytes()
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["complete"] = False
    (folder / "manifest.json").write_text(json.dumps(manifest))
    r = run_cli("plot", folder, "--metrics", "timeline")
    assert r.returncode == 2 and "manifest.json: complete: the command did not finish" in r.stderr


@pytest.mark.slow
def test_damaged_files_are_refused_naming_them(fire, tmp_path):
    _, rec = fire
    folder = tmp_path / "damaged"
    shutil.copytree(rec, folder)
    (folder / "positions.npz").write_bytes(b"not a zip file")
    lines = (folder / "episodes.csv").read_text().splitlines()
    lines[1] = lines[1].replace(",relay,", ",relay,x").replace(",sensing,", ",sensing,x")
    (folder / "episodes.csv").write_text("\n".join(lines) + "\n")
    before = listing(folder)
    r = run_cli("animate", folder)
    assert r.returncode == 2 and r.stderr.startswith(f"uavsim: error: {folder}/positions.npz: unreadable positions")
    r = run_cli("plot", folder, "--metrics", "throughput")
    region = lines[1].split(",")[5]  # "x" and the region: no integer
    assert r.returncode == 2 and r.stderr == f"uavsim: error: {folder}/episodes.csv: line 2: region: {region!r} is " \
        "not an integer of at most 2^53 in size\n"
    assert listing(folder) == before


def test_curve_table_holds_the_mean_its_student_t_band_and_every_run():
    from uavsim.viz.figures import curve_table

    header, rows = curve_table([("mode 0", np.array([[1.0, 2.0], [3.0, 6.0]]))])
    assert header == ["series", "episode", "mean", "ci95_low", "ci95_high", "run_0", "run_1"]
    # Two runs: mean 2 and 4; standard errors 1 and 2; t(0.975, 1 dof) = 12.7062047...
    t = 12.706204736174698
    expected = [["mode 0", 1, 2.0, 2.0 - t, 2.0 + t, 1.0, 3.0], ["mode 0", 2, 4.0, 4.0 - 2 * t, 4.0 + 2 * t, 2.0, 6.0]]
    for row, want in zip(rows, expected, strict=True):
        assert row[:2] == want[:2]
        assert [float(v) for v in row[2:]] == pytest.approx(want[2:], rel=1e-12)
