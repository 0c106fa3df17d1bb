"""The real ``uavsim`` command, end to end."""

import csv
import json
from pathlib import Path

import pytest

from conftest import run_cli, run_on_terminal
from uavsim.io.columns import COLUMNS

SMALL = ["--runs", "2", "--episodes", "3", "--steps", "30", "--grid", "12", "--quiet"]


@pytest.mark.slow
def test_run_writes_episodes_and_manifest(tmp_path):
    r = run_cli("run", *SMALL, "--mode", "0", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    rows = list(csv.reader((tmp_path / "episodes.csv").open()))
    assert tuple(rows[0][: len(COLUMNS)]) == COLUMNS
    assert len(rows) == 1 + 2 * 3 * 5
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert man["complete"] is True
    assert man["seed"] == 1 and man["scenario"]["world"]["grid"] == [12, 12]
    assert man["modes"][0]["strategies"]["relay"] == {"name": "max-residual-energy",
                                                      "plugin": "uavsim_plugins.relay"}
    assert man["uavsim_version"] and "wall_s" not in man  # the time is printed, not kept: folders stay byte-identical
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left behind


@pytest.mark.slow
def test_run_is_byte_reproducible_and_runs_do_not_depend_on_each_other(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert run_cli("run", *SMALL, "--runs", "3", "--out", a).returncode == 0
    assert run_cli("run", *SMALL, "--runs", "3", "--out", b).returncode == 0
    assert run_cli("run", *SMALL, "--runs", "5", "--batch", "2", "--out", c).returncode == 0
    assert (a / "episodes.csv").read_bytes() == (b / "episodes.csv").read_bytes()
    three = (a / "episodes.csv").read_text().splitlines()
    five = (c / "episodes.csv").read_text().splitlines()
    assert three == [five[0]] + [line for line in five[1:] if line.split(",")[1] in ("0", "1", "2")]


@pytest.mark.slow
def test_compare_writes_one_csv_for_all_modes_and_figures(tmp_path):
    r = run_cli("compare", *SMALL, "--modes", "0,2,4", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert sorted({row["mode"] for row in rows}) == ["0", "2", "4"]
    for name in ("sum_throughput.png", "network_lifetime.png", "energy_consumption_rate.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert [m["mode"] for m in man["modes"]] == ["0", "2", "4"]
    assert man["modes"][2]["strategies"]["mobility"]["name"] == "random-walk"


@pytest.mark.slow
def test_no_progress_bar_when_not_a_terminal(tmp_path):
    args = [a for a in SMALL if a != "--quiet"]
    r = run_cli("run", *args, "--jobs", "2", "--out", tmp_path)
    assert r.returncode == 0 and r.stderr == ""
    assert r.stdout.startswith("wrote episodes.csv")


def test_plugins_lists_every_strategy():
    r = run_cli("plugins")
    assert r.returncode == 0
    for point, name in [("primary_region", "nearest-receiver"), ("sensing_allocation", "bipartite"),
                        ("sensing_allocation", "preference"), ("mobility", "random-walk"),
                        ("relay", "max-residual-energy")]:
        assert any(line.split()[:2] == [point, name] for line in r.stdout.splitlines())


def test_plugins_lists_every_strategys_parameters():
    r = run_cli("plugins", "-p", "rate_difference")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    start = lines.index("parameters ([plugin.NAME] tables; those marked 'also [learning]' may be given there too):")
    section = lines[start + 1:lines.index("modes:")]
    for expected in ["  mobility random-walk: none", "  mobility q-learning:",
                     "    plugin.q-learning.alpha  float, default 0.1, in (0, 1], also [learning]: learning rate "
                     "(eq:Qupdate)",
                     "    plugin.rate-change.beta3  float, default -1.0, in [-1e6, 1e6], also [learning]: reward: moved "
                     "and the rate did not rise (eq:reward)",
                     "    plugin.wildfire.spread  float, default 0.15, in [0, 1]: probability per step that fire "
                     "crosses to a neighbour",
                     "    plugin.rate-difference.scale  float, default 1.0, in [-1e6, 1e6]: reward per unit of rate "
                     "change"]:
        assert expected in section, expected
    titles = [line for line in section if line.startswith("  ") and not line.startswith("    ")]
    assert len(titles) == sum(1 for line in lines[:start] if line[:1] in "prsm" and len(line.split()) > 2) + 1


@pytest.mark.slow
def test_third_party_plugin_from_the_command_line(tmp_path):
    r = run_cli("plugins", "-p", "greedy_allocation")
    assert "greedy_allocation" in r.stdout and "greedy" in r.stdout
    r = run_cli("run", *SMALL, "-p", "greedy_allocation", "--set", "mode=10", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert man["modes"][0]["strategies"]["sensing_allocation"] == {"name": "greedy", "plugin": "greedy_allocation"}
    r = run_cli("run", *SMALL, "-p", "greedy_allocation", "--set", "strategies.sensing_allocation=greedy",
                "--out", tmp_path / "b")
    assert r.returncode == 0, r.stderr
    man = json.loads((tmp_path / "b" / "manifest.json").read_text())
    assert man["modes"][0]["mode"] == "custom"


@pytest.mark.parametrize("args, needle", [
    (["--set", "learning.alpah=0.2"], "learning.alpah: unknown key (did you mean 'learning.alpha'?)"),
    (["--set", "learning.alpha=0"], "learning.alpha: must be in (0, 1]"),
    (["--steps", "0"], "steps: must be > 0"),
    (["--grid", "10"], "world.regions: a 10x10 grid cannot be cut into 3x3 equal regions"),
    (["--regions", "4", "--grid", "12"], "world.regions: 4 regions are fewer than the 5 UAVs need"),
    (["--mode", "7"], "mode: mode 7 is not defined by any plugin (available: 0, 1, 2, 3, 4, 5, 6)"),
    (["--set", "strategies.mobility=teleport"], "strategies.mobility: no strategy named 'teleport'"),
    (["-p", "no_such_plugin_module"], "<command line>: -p no_such_plugin_module: could not be imported"),
    (["--set", "noequals"], "--set: expected KEY=VALUE"),
    (["--jobs", "0"], "--jobs: must be >= 1"),
])
@pytest.mark.slow
def test_bad_command_line_input_is_one_line_and_exit_2(tmp_path, args, needle):
    r = run_cli("run", *SMALL, *args, "--out", tmp_path)
    assert r.returncode == 2
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "episodes.csv").exists()


@pytest.mark.parametrize("content, needle", [
    (None, "no such file"),
    (b"", "empty file"),
    (b"\x00\x01\x02binary", "binary file"),
    (b"runs = [1,\n", "malformed TOML"),
    (b"runs = 'three'\n", "runs: must be an integer"),
    (b"[world]\ngird = 9\n", "world.gird: unknown key (did you mean 'world.grid'?)"),
    (b"[learning]\ngamma = 1.0\n", "learning.gamma: must be in [0, 1)"),
    (b"[radio]\nfading = 'ricean'\n", "radio.fading: must be one of 'rayleigh', 'none'"),
])
@pytest.mark.slow
def test_bad_scenario_file_is_refused_naming_file_and_key(tmp_path, content, needle):
    path = tmp_path / "bad.toml"
    if content is not None:
        path.write_bytes(content)
    r = run_cli("run", path, "--quiet", "--out", tmp_path / "out")
    assert r.returncode == 2
    assert str(path) in r.stderr and needle in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_scenario_files_in_the_repository_are_valid():
    from uavsim import load

    folder = Path(__file__).resolve().parents[2] / "scenarios"
    files = sorted(folder.glob("*.toml"))
    assert len(files) >= 12
    for f in files:
        load(f)
    assert load(folder / "default.toml") == load(None)


@pytest.mark.slow
def test_progress_bar_on_a_terminal(tmp_path):
    args = [a for a in SMALL if a != "--quiet"]
    returncode, seen = run_on_terminal("run", *args, "--out", tmp_path)
    assert returncode == 0
    assert b"0/6 [" in seen and b"episode/s" in seen  # a bar over 2 runs x 3 episodes


@pytest.mark.slow
def test_trace_only_when_asked_and_consistent_with_episodes(tmp_path):
    assert run_cli("run", *SMALL, "--out", tmp_path / "plain").returncode == 0
    assert not (tmp_path / "plain" / "trace.csv").exists()
    r = run_cli("run", *SMALL, "--trace", "--out", tmp_path / "t")
    assert r.returncode == 0, r.stderr
    trace = list(csv.DictReader((tmp_path / "t" / "trace.csv").open()))
    assert len(trace) == 2 * 3 * 30 * 5  # runs x episodes x steps x UAVs
    episodes = list(csv.DictReader((tmp_path / "t" / "episodes.csv").open()))
    # Per-episode sums of the trace equal the episode rows.
    for row in episodes:
        mine = [t for t in trace if (t["run"], t["episode"], t["uav"]) == (row["run"], row["episode"], row["uav"])]
        assert len(mine) == 30
        assert sum(int(t["moved"]) for t in mine) == int(row["moves"])
        assert sum(int(t["sent"]) for t in mine) == int(row["transmissions"])
        assert abs(sum(float(t["rate"]) for t in mine) - float(row["throughput"])) <= 1e-9 * float(row["throughput"]) + 1e-12
        assert float(mine[-1]["energy"]) == float(row["energy_end"])
        assert all(0 <= int(t["x"]) < 12 and 0 <= int(t["y"]) < 12 for t in mine)
    # The episode's first trace row is the same file bytes with or without the trace.
    assert (tmp_path / "t" / "episodes.csv").read_bytes() == (tmp_path / "plain" / "episodes.csv").read_bytes()
    assert run_cli("run", *SMALL, "--trace", "--jobs", "2", "--out", tmp_path / "x").returncode == 2


@pytest.mark.slow
def test_bench_quick_json_reports_every_column():
    r = run_cli("bench", "--quick", "--json", "--no-scaling")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"total_s", "compile_s", "columns", "peak_rss_mb", "host_reference_s"} <= set(d)
    assert 0 < d["host_reference_s"] < 10
    assert [(c["grid"], c["regions"], c["steps"]) for c in d["columns"]] == [
        (9, 9, 75), (16, 16, 125), (27, 9, 600), (32, 64, 125), (32, 16, 500), (64, 256, 125), (64, 64, 500),
        (64, 16, 2000), (81, 81, 600), (81, 9, 6000)]
    assert all(c["s_per_episode"] > 0 and c["ns_per_uav_step"] > 0 for c in d["columns"])
    r = run_cli("bench", "--quick", "--json", "--no-scaling", "--jobs", "2")
    assert r.returncode == 0, r.stderr
    d2 = json.loads(r.stdout)
    assert d2["jobs"] == 2 and len(d2["columns"]) == 10 and all(c["wall_s"] > 0 for c in d2["columns"])
