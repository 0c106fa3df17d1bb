"""Results where users look (issue 22, item 6): the table ``run`` and ``compare`` print, the modes' names in
legends, and the note on curves that coincide."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from conftest import run_cli
from uavsim.viz.figures import coinciding, curves
from uavsim.plugin.modenames import legend, mode_name
from uavsim.viz.numbers import f

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--runs", "3", "--episodes", "2", "--steps", "30", "--grid", "12", "--regions", "9"]


def expected_cells(episodes_csv: Path) -> dict[str, list[str]]:
    """Per mode, the three cells of the table worked out here from episodes.csv: per episode the sum of the UAVs'
    throughput, the relay's lifetime and the UAVs' mean consumption rate; per run the mean over episodes; over runs
    the mean and the Student-t 95% half-width."""
    per: dict = {}
    with open(episodes_csv, newline="") as fh:
        for row in csv.DictReader(fh):
            key = (row["mode"], int(row["run"]), int(row["episode"]))
            ep = per.setdefault(key, {"thr": 0.0, "life": 0.0, "rates": []})
            ep["thr"] += float(row["throughput"])
            ep["life"] += float(row["lifetime"]) if row["role"] == "relay" else 0.0
            ep["rates"].append(float(row["consumption_rate"]))
    out = {}
    for mode in dict.fromkeys(k[0] for k in per):
        runs = sorted({k[1] for k in per if k[0] == mode})
        cells = []
        for metric in ("thr", "life", "rates"):
            run_means = []
            for r in runs:
                eps = [v for k, v in per.items() if k[0] == mode and k[1] == r]
                run_means.append(np.mean([np.mean(e[metric]) if metric == "rates" else e[metric] for e in eps]))
            v = np.array(run_means)
            half = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
            cells.append(f"{f(v.mean(), 4)} ± {f(half, 2)}")
        out[mode] = cells
    return out


def table_rows(stdout: str) -> dict[str, list[str]]:
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("per mode: mean ± 95% CI over 3 runs"))
    assert lines[start + 1].split() == ["mode", "sum", "throughput", "network", "lifetime", "consumption", "rate",
                                        "(J/slot)"]
    rows = {}
    for line in lines[start + 2:]:
        name, *cells = [c.strip() for c in line.strip().split("   ") if c.strip()]
        rows[name] = cells
    return rows


@pytest.mark.slow
def test_compare_ends_with_the_table_of_episodes_csv_and_names_the_modes(tmp_path):
    out = tmp_path / "c"
    r = run_cli("compare", *SHORT, "--modes", "0,1,4", "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("wrote episodes.csv")  # the line users and scripts read, as before
    rows = table_rows(r.stdout)
    names = {"0": "0 proposed", "1": "1 random relay + allocation", "4": "4 random-walk mobility"}
    assert list(rows) == list(names.values())
    for mode, cells in expected_cells(out / "episodes.csv").items():
        assert rows[names[mode]] == cells, mode
    manifest = json.loads((out / "manifest.json").read_text())
    assert [(m["mode"], m["name"]) for m in manifest["modes"]] == [(k, v.split(" ", 1)[1]) for k, v in names.items()]
    # The figures' legends (their CSVs' series) name the strategies, and `plot` redraws the same.
    series = {row[0] for row in csv.reader((out / "sum_throughput.csv").open()) if row[0] != "series"}
    assert series == set(names.values())
    r = run_cli("plot", out, "--format", "png", "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr
    for stem in ("sum_throughput", "network_lifetime", "energy_consumption_rate"):
        assert (tmp_path / "p" / f"{stem}.csv").read_bytes() == (out / f"{stem}.csv").read_bytes(), stem


@pytest.mark.slow
def test_run_ends_with_the_table_of_its_one_mode_and_quiet_prints_nothing(tmp_path):
    r = run_cli("run", *SHORT, "--mode", "3", "--out", tmp_path / "r")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("wrote episodes.csv")
    assert table_rows(r.stdout) == {"3 random regions": expected_cells(tmp_path / "r" / "episodes.csv")["3"]}
    r = run_cli("run", *SHORT, "--mode", "3", "--quiet", "--out", tmp_path / "q")
    assert r.returncode == 0 and r.stdout == "", r.stderr


def test_mode_names_come_from_the_declared_strategies():
    from uavsim.plugin.manager import default_registry

    modes = default_registry().modes
    got = {m: mode_name(preset, modes[0]) for m, preset in modes.items()}
    assert got == {0: "proposed", 1: "random relay + allocation", 2: "random regions + relay + allocation",
                   3: "random regions", 4: "random-walk mobility", 5: "policy mobility",
                   6: "plugin-policy mobility"}
    # A strategy set of one's own: what differs, grouped by strategy, in the order of the extension points.
    own = {**modes[0], "relay": "random", "mobility": "random-walk", "sensing_regions": "random"}
    assert mode_name(own, modes[0]) == "random sensing regions + relay; random-walk mobility"
    # A scenario's disaster model is the scenario's, not the mode's.
    assert mode_name({**own, "disaster": "wildfire"}, modes[0]) == mode_name(own, modes[0])
    assert mode_name(own, None) == "" and legend("custom", "") == "mode custom"


def test_curves_that_coincide_are_named_and_those_apart_are_not():
    a = np.array([1.0, 2.0, 3.0])
    drawn = [("0 proposed", a, a), ("3 random regions", a + 0.01, a + 0.01), ("4 walk", a + 1, a + 1),
             ("5 policy", a.copy(), a.copy())]
    assert coinciding(drawn, 0.02, modes=True) == ["modes 0, 3 and 5: on one line at this scale"]
    assert coinciding(drawn, 0.001, modes=True) == ["modes 0 and 5: identical data, one line"]
    assert coinciding(drawn, 0.001) == ["0 proposed and 5 policy: identical data, one line"]


def test_a_figure_says_when_two_modes_coincide(tmp_path):
    v = np.array([[10.0, 12.0, 13.0], [11.0, 12.5, 14.0]])
    curves(tmp_path, "same", [("0 proposed", v), ("3 random regions", v.copy()), ("4 random-walk mobility", v * 2)],
           "y", modes=True, formats=("svg",))
    svg = (tmp_path / "same.svg").read_text()
    assert "modes 0 and 3: identical data, one line" in svg
    curves(tmp_path, "apart", [("0 proposed", v), ("4 random-walk mobility", v * 2)], "y", modes=True,
           formats=("svg",))
    assert "one line" not in (tmp_path / "apart.svg").read_text()
