"""Every command's memory budget is checked before any work: just above it, one line and exit 2 before the output
folder (or file) exists; at it, the command runs. ``--max-memory`` is a ceiling the run keeps: a real command
run at its own estimate peaks (``ru_maxrss`` of the child process) below it.

The boundary of each case is the estimate itself (:mod:`uavsim.scenario.budget`), so ``--max-memory E - 1`` must
be refused and ``--max-memory E`` accepted, whatever the machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import run_main
from uavsim import ScenarioError, open_session
from uavsim.scenario import budget
from uavsim.scenario.schema import recorded as recorded_scenario


def scenario(tmp_path, text: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def refused(r, path, key: str = "memory", part: str | None = None) -> str:
    """The one refusal line, naming the file, the key, the estimate and (``part``) its largest part."""
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(f"uavsim: error: {path}: {key}: needs about "), line
    if part is not None:
        assert f"(largest: {part}" in line, line
    return line


ONE_CELL_REGIONS = """\
    runs = 1
    episodes = 1
    steps = 3
    [world]
    grid = 300
    regions = 90000
    [uav]
    count = 5
    """

WILDFIRE = """\
    runs = 2
    episodes = 1
    steps = 20
    [world]
    grid = 120
    regions = 4
    [uav]
    count = 3
    [disaster]
    model = "wildfire"
    """

FLEET_POSITIONS = """\
    runs = 1
    episodes = 2
    steps = 30
    [world]
    grid = 60
    regions = 36
    [uav]
    count = 30
    """


@pytest.mark.parametrize("text, args, est, part", [
    (ONE_CELL_REGIONS, ["run"], {}, "regions (M, and lanes x M)"),
    (WILDFIRE, ["run"], {}, None),
    (WILDFIRE, ["compare", "--modes", "0,1"], {"modes": 2}, None),
    (FLEET_POSITIONS, ["run", "--positions", "--every", "1"], {"positions": 1}, None),
], ids=["one-cell-regions", "wildfire", "compare", "positions"])
def test_run_and_compare_refused_just_above_their_estimate_and_run_at_it(tmp_path, text, args, est, part):
    path = scenario(tmp_path, text)
    s = open_session(str(path)).scenario
    need = budget.estimate(s, **est)["memory"]
    out = tmp_path / "out"
    r = run_main(args[0], path, *args[1:], "--quiet", "--out", out, "--max-memory", need - 1)
    refused(r, path, part=part)
    assert not out.exists()
    r = run_main(args[0], path, *args[1:], "--quiet", "--out", out, "--max-memory", need)
    assert r.returncode == 0, r.stderr
    assert (out / "manifest.json").is_file()


def test_positions_count_in_the_estimate():
    """--positions adds every lane's frames and the merged record: 10,000 UAVs x 10^5 slots does not fit in 8 GiB."""
    s = open_session(None, {"runs": 1, "episodes": 1, "steps": 100_000, "world": {"grid": 1000, "regions": 10_000},
                            "uav": {"count": 10_000}}).scenario
    plain, recorded = budget.estimate(s), budget.estimate(s, positions=1)
    frames = recorded["parts"]["positions frames (lanes x episodes x steps / K)"]
    assert frames >= 100_000 * 10_000 * 8  # cells 4, role 1, alive 1, flight 2 bytes per UAV per frame
    assert recorded["parts"]["positions.npz (runs x episodes x steps / K)"] >= 100_000 * 10_000 * 8
    assert recorded["memory"] - plain["memory"] >= 2 * 100_000 * 10_000 * 8
    assert recorded["output"] - plain["output"] >= 100_000 * 10_000 * 8


@pytest.mark.parametrize("sets, limit, part", [
    (["--grid", "10000", "--regions", "100000000"], "16G", "regions (M, and lanes x M)"),
    (["--grid", "3000", "--set", "disaster.model=wildfire"], "4G", None),
    (["--grid", "27000", "--set", "disaster.model=wildfire"], "64G", None),
    (["--uavs", "10000", "--grid", "1000", "--regions", "10000", "--runs", "1", "--episodes", "1", "--steps",
      "100000", "--positions", "--every", "1"], "16G", None),
    (["--runs", "1", "--episodes", "1", "--steps", "50", "--grid", "1000", "--regions", "10000", "--uavs", "10000"],
     "250M", None),
], ids=["1e8-regions", "wildfire-3000", "wildfire-27000", "positions-10k-uavs", "10k-uavs-250M"])
def test_fleet_scale_commands_are_refused_before_the_folder(tmp_path, sets, limit, part):
    import inspect

    from uavsim import api

    # Without its positions, the 10,000-UAV record's run alone would fit in 16 GiB, and run for hours.
    if "--positions" in sets:
        assert "positions" in inspect.signature(api.check_budget).parameters, "check_budget must count --positions"
    out = tmp_path / "out"
    r = run_main("run", *sets, "--quiet", "--out", out, "--max-memory", limit)
    refused(r, "<default scenario>", part=part)
    assert f"more than --max-memory {budget.human(budget.parse_size(limit))}" in r.stderr
    assert not out.exists()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A finished ``run --positions`` of a small wildfire, for animate."""
    tmp = tmp_path_factory.mktemp("recorded")
    path = scenario(tmp, WILDFIRE.replace("runs = 2", "runs = 1").replace("grid = 120", "grid = 40"))
    out = tmp / "out"
    r = run_main("run", path, "--positions", "--every", "5", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    return out


def test_animate_refused_just_above_its_estimate_and_drawn_at_it(recorded, tmp_path):
    manifest = json.loads((recorded / "manifest.json").read_text())
    need = budget.check_animate(recorded_scenario(manifest["scenario"]), "", 5, limit=1 << 60)["memory"]
    still = tmp_path / "last.png"
    r = run_main("animate", recorded, "--out", still, "--max-memory", need - 1)
    refused(r, recorded / "positions.npz", part="the figure (grid cells)")
    assert not still.exists()
    r = run_main("animate", recorded, "--out", still, "--max-memory", need)
    assert r.returncode == 0, r.stderr
    assert still.is_file()


def test_animate_of_a_4000_grid_is_refused_from_the_manifest_alone():
    s = open_session(None, {"world": {"grid": 4000, "regions": 16}, "disaster": {"model": "wildfire"}}).scenario
    with pytest.raises(ScenarioError) as e:
        budget.check_animate(s, "OUT/positions.npz", 10, limit=16 << 30)
    assert e.value.key == "memory" and "the figure (grid cells)" in e.value.reason
    assert budget.scene_bytes(s) >= 4000 * 4000 * 25 * 4 * 8  # 5x5 pixels of RGBA doubles per cell


def test_render_refused_just_above_its_estimate_and_drawn_at_it(monkeypatch):
    from uavsim.env import parallel_env

    sets = {"disaster.model": "wildfire"}
    kw = dict(grid=60, regions=4, uavs=3, episodes=1, steps=10, sets=sets)
    s = open_session(None, {"world": {"grid": 60, "regions": 4}, "uav": {"count": 3}, "episodes": 1, "steps": 10,
                            "disaster": {"model": "wildfire"}}).scenario
    need = budget.check_render(s, "", limit=1 << 60)["memory"]
    monkeypatch.setattr(budget, "default_limit", lambda: need - 1)
    with pytest.raises(ScenarioError) as e:
        parallel_env(render_mode="rgb_array", **kw)
    assert e.value.key == "render_mode" and "needs about" in e.value.reason
    monkeypatch.setattr(budget, "default_limit", lambda: need)
    env = parallel_env(render_mode="rgb_array", **kw)
    try:
        env.reset(seed=1)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.shape[2] == 3
    finally:
        env.close()


def test_render_of_a_4000_grid_wildfire_is_refused_before_any_frame(monkeypatch):
    from uavsim.env import parallel_env

    s = open_session(None, {"world": {"grid": 4000, "regions": 16}, "disaster": {"model": "wildfire"}}).scenario
    assert budget.check_render(s, "", limit=1 << 60)["memory"] > 12 << 30  # the 11.9 GiB image alone
    monkeypatch.setattr(budget, "default_limit", lambda: 12 << 30)  # what any machine with 16 GiB has
    with pytest.raises(ScenarioError) as e:
        parallel_env(render_mode="rgb_array", grid=4000, regions=16, sets={"disaster.model": "wildfire"})
    assert e.value.key == "render_mode" and "(largest: positions frames (episodes x steps)" in e.value.reason


def test_vector_env_refused_just_above_its_estimate_and_made_at_it(monkeypatch):
    from uavsim.env import vector_env

    s = open_session(None, {"episodes": 2, "steps": 5}).scenario
    need = budget.check_vector(s, "", 8, limit=1 << 60)["memory"]
    monkeypatch.setattr(budget, "default_limit", lambda: need - 1)
    with pytest.raises(ScenarioError) as e:
        vector_env(8, episodes=2, steps=5)
    assert e.value.key == "num_envs" and "lower num_envs (8; about 7 fit)" in e.value.reason
    monkeypatch.setattr(budget, "default_limit", lambda: need)
    env = vector_env(8, episodes=2, steps=5)
    try:
        env.reset(seed=1)
        env.step(np.zeros((8, env.uavs), dtype=np.int64))
    finally:
        env.close()


def test_vector_env_of_ten_million_lanes_is_refused():
    from uavsim.env import vector_env

    with pytest.raises(ScenarioError) as e:
        vector_env(10**7)
    assert e.value.key == "num_envs"
    s = open_session(None).scenario
    assert budget.check_vector(s, "", 10**7, limit=1 << 62)["memory"] > 10**7 * 2000


def test_plot_refused_above_its_row_budget_before_the_folder(tmp_path):
    out = tmp_path / "run"
    r = run_main("run", "--runs", "1", "--episodes", "2", "--steps", "5", "--uavs", "2", "--grid", "9", "--regions",
                 "9", "--quiet", "--out", out)
    assert r.returncode == 0, r.stderr
    rows = 1 * 2 * 2
    figures = tmp_path / "figures"
    r = run_main("plot", out, "--out", figures, "--format", "png", "--max-rows", rows - 1)
    assert r.returncode == 2
    assert r.stderr.strip() == (f"uavsim: error: {out / 'episodes.csv'}: rows: manifest.json announces {rows} rows, "
                                f"more than the {rows - 1} `uavsim plot` reads (about 9.2e-05 s of reading and "
                                "checking); raise --max-rows")
    assert not figures.exists()
    r = run_main("plot", out, "--out", figures, "--format", "png", "--max-rows", rows, "--quiet")
    assert r.returncode == 0, r.stderr
    assert any(figures.glob("*.png"))


def test_plot_row_budget_of_ten_million_rows():
    with pytest.raises(ScenarioError) as e:
        budget.check_plot_rows("OUT/episodes.csv", 10**7, budget.PLOT_ROWS, timeline=True)
    assert e.value.key == "rows"
    assert "announces 10000000 rows" in e.value.reason and "--metrics timeline" in e.value.reason
    budget.check_plot_rows("OUT/episodes.csv", budget.PLOT_ROWS, budget.PLOT_ROWS)


PEAK = """\
import resource, subprocess, sys
r = subprocess.run(sys.argv[1:], capture_output=True, text=True)
sys.stderr.write(r.stderr)
print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024)
"""


@pytest.mark.parametrize("text, args, est", [
    ("""\
        runs = 1
        episodes = 1
        steps = 20
        [world]
        grid = 450
        regions = 2025
        [uav]
        count = 2000
        """, [], {}),
    (WILDFIRE.replace("grid = 120", "grid = 400"), ["--positions", "--every", "2"], {"positions": 2}),
], ids=["2000-uavs", "wildfire-positions"])
def test_a_run_at_its_estimate_peaks_below_max_memory(tmp_path, text, args, est):
    """The child's peak resident memory (ru_maxrss, Linux: KiB) stays under the --max-memory it was accepted at."""
    if not sys.platform.startswith("linux"):
        pytest.skip("ru_maxrss is in KiB on Linux only")
    path = scenario(tmp_path, text)
    need = budget.estimate(open_session(str(path)).scenario, **est)["memory"]
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "uavsim", "run", str(path), *args, "--quiet", "--out", str(out),
           "--max-memory", str(need)]
    r = subprocess.run([sys.executable, "-c", PEAK, *cmd], capture_output=True, text=True, timeout=600)
    code, peak = map(int, r.stdout.split())
    assert code == 0, r.stderr
    assert (out / "manifest.json").is_file()
    assert peak <= need, f"peak {budget.human(peak)} above the --max-memory {budget.human(need)} it was accepted at"
