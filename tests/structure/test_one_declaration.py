"""Lists that would otherwise be kept in step by hand come from one declaration."""

import argparse
import hashlib
import json

import pytest

import counted_reward
import uavsim
from conftest import run_cli
import uavsim.engine.events as events
import uavsim.engine.slotkernels as slotkernels
from uavsim.scenario.options import RunOptions
from uavsim.scenario.schema import EVENT_KINDS


def test_every_declared_event_kind_has_one_handler():
    assert set(events.HANDLERS) == set(EVENT_KINDS)


def test_a_kind_declared_with_a_required_key_is_refused_without_it():
    s = {**{"runs": 1, "episodes": 1, "steps": 10}, "events": [{"kind": "priority", "time": 1}]}
    with pytest.raises(uavsim.ScenarioError, match="events\\[0\\].map: a priority event needs the new map"):
        uavsim.load(s)
    s["events"] = [{"kind": "uav_join", "rate": 0.1}]
    with pytest.raises(uavsim.ScenarioError, match="events\\[0\\].rate: a uav_join needs a fixed 'time'"):
        uavsim.load(s)


def test_run_options_are_the_overrides_they_name():
    opts = RunOptions(runs=2, grid=9, regions=9, uavs=4, mode=3, sets={"learning.alpha": 0.2})
    assert opts.overrides() == {"runs": 2, "world": {"grid": 9, "regions": 9}, "uav": {"count": 4}, "mode": 3,
                                "learning": {"alpha": 0.2}}
    assert RunOptions().overrides() == {}
    args = argparse.Namespace(runs=3, episodes=None, steps=50, grid=None, regions=None, uavs=None, seed=7,
                              mode=1, set=["x=1"], out="o")
    assert RunOptions.from_args(args, mode=None, sets={"seed": 8}) == RunOptions(runs=3, steps=50, seed=7,
                                                                                  sets={"seed": 8})


def test_slot_arrays_need_every_field_by_name():
    with pytest.raises(TypeError, match="needs exactly F, B, I, spectrum"):
        slotkernels.slot_arrays(F=None)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_run_into_is_the_command(tmp_path):
    """The Python function writes the folder the command writes, byte for byte, and lists what it wrote."""
    cmd = ["compare", "--modes", "0,4", "--runs", "2", "--episodes", "2", "--steps", "30", "--quiet"]
    r = run_cli(*cmd, "--out", tmp_path / "cli")
    assert r.returncode == 0, r.stderr
    res = uavsim.run_into(tmp_path / "py", modes=[0, 4], options=RunOptions(runs=2, episodes=2, steps=30))
    written = sorted(p.name for p in (tmp_path / "py").iterdir() if not p.name.startswith("."))
    assert sorted([*res.outputs, "manifest.json"]) == written
    manifest = json.loads((tmp_path / "py" / "manifest.json").read_text())
    assert manifest["outputs"] == res.outputs
    assert json.loads((tmp_path / "cli" / "manifest.json").read_text())["outputs"] == res.outputs
    for name in ("episodes.csv", "events.csv", "allocations.csv", "sum_throughput.csv"):
        assert _sha(tmp_path / "py" / name) == _sha(tmp_path / "cli" / name), name


def test_run_into_refuses_a_folder_where_it_would_write_a_figure(tmp_path):
    (tmp_path / "out" / "sum_throughput.png").mkdir(parents=True)
    with pytest.raises(uavsim.ScenarioError, match="sum_throughput.png is a folder, where uavsim writes a file"):
        uavsim.run_into(tmp_path / "out", modes=[0], options=RunOptions(runs=1, episodes=1, steps=5))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["sum_throughput.png"]  # nothing else made
    # `run` draws no comparison figure, so a folder of that name is no obstacle to it
    res = uavsim.run_into(tmp_path / "out", options=RunOptions(runs=1, episodes=1, steps=5))
    assert "sum_throughput.png" not in res.outputs


def test_each_strategy_is_built_once_per_mode_and_unit():
    counted_reward.BUILT.clear()
    uavsim.compare(None, modes=(0, 4), runs=2, episodes=1, steps=5, sets={"strategies.reward": "counted"},
                   plugins=["counted_reward"])
    # one build per unit (one unit a mode here); none for the labels or the manifest's strategies
    assert len(counted_reward.BUILT) == 2
    counted_reward.BUILT.clear()
    uavsim.simulate(None, mode=0, runs=2, episodes=1, steps=5, sets={"strategies.reward": "counted"},
                    plugins=["counted_reward"])
    assert len(counted_reward.BUILT) == 1
