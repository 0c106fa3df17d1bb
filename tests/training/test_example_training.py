"""examples/train_your_own_agent.py closes the loop at a small scale: train through the env, save, compare."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # `pytest -m "not slow"` leaves it out; the full suite runs it

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "train_your_own_agent.py"


def test_the_example_trains_saves_and_compares(tmp_path):
    r = subprocess.run([sys.executable, str(EXAMPLE), "--out", str(tmp_path), "--train-episodes", "3", "--steps", "50",
                        "--runs", "2", "--episodes", "2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with np.load(tmp_path / "policy.npz") as policy:
        assert str(policy["index"]) == "region" and policy["q"].shape == (9, 81, 5)
        assert np.abs(policy["q"]).sum() > 0  # it learnt something
    lines = r.stdout.splitlines()
    assert [line.split()[:2] for line in lines[1:]] == [["mode", "0"], ["mode", "4"], ["mode", "5"]]
    rows = (tmp_path / "compare" / "episodes.csv").read_text().splitlines()
    assert {row.split(",")[0] for row in rows[1:]} == {"0", "4", "5"} and len(rows) == 1 + 3 * 2 * 2 * 5
