"""The reward ``throughput`` (plugins/reward.py): the rate, less ``move_cost`` for a move, so a return is the score."""

import csv

import numpy as np
import pytest

from conftest import run_cli
from uavsim_plugins.reward import throughput, throughput_kernel


def test_the_kernel_pays_the_rate_and_charges_a_move():
    rate = np.array([[2.0, 3.5], [0.0, 1.25]])
    moved = np.array([[True, False], [True, True]])
    out = throughput_kernel(0.5, rate, np.zeros_like(rate), moved)
    assert out.tolist() == [[1.5, 3.5], [-0.5, 0.75]]


def test_the_strategy_binds_the_move_cost():
    k = throughput(0.25)
    assert k.function is throughput_kernel and k.args == (0.25,)


def _rows(out):
    with open(out / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("move_cost", [0.0, 0.75])
def test_an_episode_return_is_its_throughput_less_the_moves_cost(tmp_path, move_cost):
    # A static scenario: every slot a UAV sends is one it learns from, so the sum is exact (to rounding).
    out = tmp_path / "o"
    r = run_cli("run", "--set", "strategies.reward=throughput", "--set", f"plugin.throughput.move_cost={move_cost}",
                "--set", "runs=2", "--set", "episodes=2", "--set", "steps=120", "--out", out)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert len(rows) == 2 * 2 * 5
    for row in rows:
        expected = float(row["throughput"]) - move_cost * int(row["moves"])
        assert float(row["reward"]) == pytest.approx(expected, rel=1e-12, abs=1e-9)
    assert any(int(row["moves"]) > 0 for row in rows)


def test_in_a_dynamic_scenario_the_return_leaves_out_only_slots_not_learnt(tmp_path):
    # Across a re-allocation the UAV sends but does not learn (docs/model.md#learning): those rates are in the
    # throughput and not in the return, so the return is at most the throughput, and close to it.
    from pathlib import Path
    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "dynamic-wildfire.toml"
    out = tmp_path / "o"
    r = run_cli("run", scenario, "--set", "strategies.reward=throughput", "--set", "runs=1", "--set", "episodes=2",
                "--out", out)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    gaps = [float(row["throughput"]) - float(row["reward"]) for row in rows]
    assert min(gaps) >= -1e-9
    assert max(gaps) > 0  # the scenario re-allocates: some slot is sent and not learnt
    assert sum(float(row["reward"]) for row in rows) > 0.99 * sum(float(row["throughput"]) for row in rows)
