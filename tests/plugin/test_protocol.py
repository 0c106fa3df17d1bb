"""The plugin protocol: the public names, a one-file strategy plugin, checks at the boundary."""

import subprocess
import sys

import pytest

import uavsim
from conftest import SMALL, run_cli
from uavsim.engine import fusion
SMALL_ARGS = ["--runs", "2", "--episodes", "2", "--steps", "30", "--grid", "12", "--regions", "9"]


def test_every_protocol_name_is_exported():
    from uavsim import (DOWN, LEFT, RIGHT, STAY, UP, DisasterModel, EpisodeRecord, MobilitySpec, SlotView,  # noqa: F401
                        Strategy, hookimpl)
    assert (UP, DOWN, LEFT, RIGHT, STAY) == (0, 1, 2, 3, 4)


def test_the_physics_imports_without_simpy_or_numba():
    code = ("import sys\nsys.modules['simpy'] = None\nsys.modules['numba'] = None\n"
            "from uavsim.physics import channel, energy, ratemap, rng, topology\n"
            "import uavsim\nfrom uavsim import Strategy, MobilitySpec, STAY\n"
            "r = topology.Regions((9, 9), (3, 3))\nassert r.states == 9\n"
            "assert 'simpy' not in {k for k, v in sys.modules.items() if v is not None}\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.slow
def test_a_one_file_mobility_plugin_runs_through_p_and_is_listed(tmp_path):
    r = run_cli("run", *SMALL_ARGS, "-p", "patrol", "--set", "strategies.mobility=patrol",
                "--set", "plugin.patrol.stay_every=5", "--quiet", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "episodes.csv").read_text().count("\n") == 1 + 2 * 2 * 5
    listing = run_cli("plugins", "-p", "patrol")
    assert listing.returncode == 0, listing.stderr
    assert "mobility" in listing.stdout and "patrol" in listing.stdout
    assert "stay_every" in listing.stdout and "hover every this many slots" in listing.stdout


def test_the_one_file_plugin_is_fused_and_equals_its_numpy_twin(monkeypatch):
    import patrol

    built = []
    real = fusion.slot_end
    monkeypatch.setattr(fusion, "slot_end", lambda r, m: built.append(m) or real(r, m))
    s = {**SMALL, "strategies": {"mobility": "patrol"}, "plugin": {"patrol": {"stay_every": 3}}}
    fused = uavsim.simulate(s, plugins=["patrol"])
    assert built and set(built) == {patrol.patrol_kernel}  # the fast path
    built.clear()
    plain = uavsim.simulate({**s, "strategies": {"mobility": "patrol-numpy"},
                             "plugin": {"patrol-numpy": {"stay_every": 3}}}, plugins=["patrol"])
    assert not built  # nothing declared: unfused
    assert [r[1:] for r in fused.rows] == [r[1:] for r in plain.rows]
    assert fused.column("moves").sum() > 0


@pytest.mark.parametrize("name, says", [
    ("float-actions", "mobility strategy 'float-actions': act() returned an array of float64, shape (2, 5); "
                      "expected int64 of shape (lanes, uavs) = (2, 5)"),
    ("wrong-shape", "mobility strategy 'wrong-shape': act() returned an array of int64, shape (5,); "
                    "expected int64 of shape (lanes, uavs) = (2, 5)"),
    ("seven", "mobility strategy 'seven': chose action 7, outside 0..4 (UP, DOWN, LEFT, RIGHT, STAY)"),
    ("no-learn", "mobility strategy 'no-learn': the agent (NoLearn) has no method learn; a mobility agent needs "
                 "allocate, begin_episode, act, learn"),
    ("float-kernel", "mobility strategy 'float-kernel': kernel 'float_kernel' returns array(float64, 2d, C) as "
                     "actions; expected a 2-D int64 array (lanes, uavs)"),
    ("partial-kernel", "mobility strategy 'partial-kernel': declares partial as its kernel; expected a "
                       "uavsim.Kernel or None"),
])
@pytest.mark.slow
def test_a_broken_agent_stops_with_one_line_naming_it(tmp_path, name, says):
    r = run_cli("run", *SMALL_ARGS, "-p", "bad_agents", "--set", f"strategies.mobility={name}", "--quiet",
                "--out", tmp_path / "out")
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "numba" not in r.stderr.lower()


@pytest.mark.slow
def test_compare_applies_a_strategy_override_to_every_mode_and_says_so(tmp_path):
    r = run_cli("compare", *SMALL_ARGS, "--modes", "0,4", "-p", "patrol", "--set", "strategies.mobility=patrol",
                "--quiet", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "episodes.csv").read_text().splitlines()[1:]
    assert {row.split(",")[0] for row in rows} == {"0+mobility=patrol", "4+mobility=patrol"}
    manifest = (tmp_path / "manifest.json").read_text()
    assert manifest.count('"name": "patrol"') == 2 and "q-learning" not in manifest and "random-walk" not in manifest
    # Mode 0 with patrol is mode 0 run with strategies.mobility=patrol: the same rows but for the label.
    one = run_cli("run", *SMALL_ARGS, "-p", "patrol", "--set", "strategies.mobility=patrol", "--quiet",
                  "--out", tmp_path / "run")
    assert one.returncode == 0, one.stderr
    run_rows = (tmp_path / "run" / "episodes.csv").read_text().splitlines()[1:]
    assert [x.split(",", 1)[1] for x in run_rows] == [x.split(",", 1)[1] for x in rows[:len(run_rows)]]


ARGS_4 = ["--runs", "4", "--episodes", "2", "--steps", "20", "--grid", "12", "--quiet"]


def _split(path):
    lines = path.read_text().splitlines()
    return [x.rsplit(",", 1) for x in lines]


@pytest.mark.slow
def test_an_observer_plugin_adds_a_column_and_a_file_of_its_own(tmp_path):
    plain = run_cli("run", *ARGS_4, "--out", tmp_path / "plain")
    r = run_cli("run", *ARGS_4, "-p", "energy_used", "--jobs", "2", "--batch", "1", "--out", tmp_path / "col")
    assert plain.returncode == 0 and r.returncode == 0, r.stderr
    rows = _split(tmp_path / "col" / "episodes.csv")
    assert rows[0][1] == "energy_used"
    # The core columns keep their bytes; the new one is energy_start - energy_end.
    assert [a for a, _ in rows] == (tmp_path / "plain" / "episodes.csv").read_text().splitlines()
    header = rows[0][0].split(",")
    for core, used in rows[1:]:
        cells = core.split(",")
        assert float(used) == float(cells[header.index("energy_start")]) - float(cells[header.index("energy_end")])
    total = float((tmp_path / "col" / "energy_used.txt").read_text())
    assert total == sum(float(u) for _, u in rows[1:])
    assert "energy_used.txt" in (tmp_path / "col" / "manifest.json").read_text()


@pytest.mark.slow
def test_a_plugin_column_survives_resume(tmp_path):
    out = tmp_path / "out"
    r = run_cli("run", *ARGS_4, "--batch", "1", "-p", "stop_after", "-p", "energy_used", "--out", out,
                env_extra={"UAVSIM_STOP_AFTER": "5"})
    assert r.returncode == 130, r.stderr
    r = run_cli("run", *ARGS_4, "--batch", "1", "-p", "energy_used", "--out", out, "--resume")
    assert r.returncode == 0, r.stderr
    whole = run_cli("run", *ARGS_4, "--batch", "1", "-p", "energy_used", "--out", tmp_path / "whole")
    assert whole.returncode == 0, whole.stderr
    for name in ("episodes.csv", "energy_used.txt"):
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()


def test_episode_record_and_csv_columns_follow_the_one_metrics_table():
    from dataclasses import fields

    from uavsim.engine import slotkernels
    from uavsim.io.columns import COLUMNS
    from uavsim.plugin.protocol import EPISODE_METRICS

    names = [m.name for m in EPISODE_METRICS]
    assert [f.name for f in fields(uavsim.EpisodeRecord)] == ["runs", "episode", *names, "failed"]
    assert COLUMNS == ("mode", "run", "episode", "uav", "role", *(m.name for m in EPISODE_METRICS if m.csv))
    # A metric copied from the stacks names a real LAYOUT row; every kind is one the writer knows.
    assert all(m.row in slotkernels.ROW for m in EPISODE_METRICS if m.row is not None)
    assert {m.kind for m in EPISODE_METRICS} <= {"int", "float", "bool"}
