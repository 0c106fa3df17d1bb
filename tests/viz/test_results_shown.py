"""Results where users look: the table ``run`` and ``compare`` print, the modes' names in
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

ROOT = Path(__file__).resolve().parents[2]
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


def expected_shares(episodes_csv: Path, modes) -> dict[str, str]:
    """Per mode, the column "of best cell" worked out here: the mean over runs and episodes of the sum of the
    UAVs' throughput in episodes.csv, over the mean of T x the sum of the UAVs' best rates that
    uavsim.paper.bestcell.BestCellObserver records at every episode's end of the whole simulation."""
    from uavsim import compare, open_session
    from uavsim.paper.bestcell import BestCellObserver

    sess = open_session({"runs": 3, "episodes": 2, "steps": 30, "world": {"grid": 12, "regions": 9}}, modes=modes)
    best = BestCellObserver()
    sess.pm.register(best, name="test-best-cell")
    compare(session=sess, modes=modes)
    thr: dict = {}
    with open(episodes_csv, newline="") as fh:
        for row in csv.DictReader(fh):
            key = (row["run"], row["episode"])
            thr.setdefault(row["mode"], {}).setdefault(key, 0.0)
            thr[row["mode"]][key] += float(row["throughput"])
    return {m: f"{100 * np.mean(list(thr[m].values())) / (30 * best.array(m, 'best_rate').sum(axis=2)).mean():.1f}%"
            for m in thr}


def table_rows(stdout: str, bound: bool = False) -> dict[str, list[str]]:
    """The table's rows by mode name; ``bound``: compare's, with the column of the best-cell share and its note."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("per mode: mean ± 95% CI over 3 runs"))
    share = ["of", "best", "cell"] if bound else []
    assert lines[start + 1].split() == ["mode", "sum", "throughput", *share, "network", "lifetime", "consumption",
                                        "rate", "(J/slot)"]
    rows = {}
    for line in lines[start + 2:]:
        if line.startswith("of best cell: "):  # the note that says what the column is
            assert bound and line is lines[-1]
            break
        name, *cells = [c.strip() for c in line.strip().split("   ") if c.strip()]
        rows[name] = cells
    return rows


@pytest.mark.slow
def test_compare_ends_with_the_table_of_episodes_csv_and_names_the_modes(tmp_path):
    out = tmp_path / "c"
    r = run_cli("compare", *SHORT, "--modes", "0,1,4", "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("wrote episodes.csv")  # the line users and scripts read, as before
    rows = table_rows(r.stdout, bound=True)
    names = {"0": "0 proposed", "1": "1 random relay + allocation", "4": "4 random-walk mobility"}
    assert list(rows) == list(names.values())
    shares = expected_shares(out / "episodes.csv", modes=[0, 1, 4])
    for mode, cells in expected_cells(out / "episodes.csv").items():
        assert rows[names[mode]] == [cells[0], shares[mode], *cells[1:]], mode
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


def test_a_half_width_of_float_rounding_is_shown_as_zero_and_a_real_one_is_kept():
    from uavsim.viz.meantable import cell

    assert cell(0.6944, 1.0e-15) == cell(0.6944, 0.0) == "0.6944 ± 0"  # equal samples, rounding of their sum
    assert cell(10185.3, 97.2) == "10,185 ± 97"
    assert cell(1e-12, 1e-13).endswith("± 0.00000000000010")  # small numbers keep their spread
