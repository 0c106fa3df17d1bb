"""The authors' lifetime and consumption rate, ``[metrics]`` (docs/model.md#metrics).

Their plotting script, ``sensorsimulation.py``: lines 359-363 (Part 1) and 616-620 (Part 2) take
``lifetime = argmin_t E(t) + (min_t E(t) / trans_consump).astype(int) - 1`` over the slots of an
episode (``E(t)`` the energy after slot ``t``; their script first averages ``E`` over the runs);
lines 610-612 and 648-662 divide the drop ``E(0) - E(int(0.75 T))`` by that lifetime.
"""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import numpy as np
import pytest

from uavsim.cli import main
from uavsim.paper.profiles import AUTHORS_PER_MODE, AUTHORS_SETS
from uavsim.physics.energy import consumption_rate_per_lifetime, lifetime_energy_minimum
from uavsim.scenario.schema import defaults

ROOT = Path(__file__).resolve().parents[2]
RULES = ["--set", "metrics.lifetime=energy-minimum", "--set", "metrics.consumption=per-lifetime"]


def their_lifetime(energy_after_slots, tx=0.5):
    """Their formula on one energy trajectory, as sensorsimulation.py computes it (numpy's argmin, astype(int))."""
    e = np.asarray(energy_after_slots, dtype=float)
    return int(np.argmin(e) + (np.min(e) / tx).astype(int) - 1)


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_their_lifetime_worked_by_hand():
    # Never empty: the energy falls in every slot, so the minimum is after the last slot (t = 3, 98.5 J):
    # 3 + int(98.5 / 0.5) - 1 = 3 + 197 - 1 = 199.
    assert their_lifetime([100.0, 99.5, 99.0, 98.5]) == 199
    assert lifetime_energy_minimum(3, 98.5, 0.5) == 199
    # Empty at t = 4 and 0 J from then on: the first minimum counts, 4 + 0 - 1 = 3.
    assert their_lifetime([4.0, 3.5, 2.0, 1.5, 0.0, 0.0]) == 3
    assert lifetime_energy_minimum(4, 0.0, 0.5) == 3
    # A transmission from 0.2 J leaves -0.3 J at t = 2 (the clamp sets it to 0 next slot):
    # int(-0.6) truncates to 0, so 2 + 0 - 1 = 1.
    assert their_lifetime([1.2, 0.2, -0.3, 0.0, 0.0]) == 1
    assert lifetime_energy_minimum(2, -0.3, 0.5) == 1
    # Empty after the first slot: their formula gives -1; uavsim's lifetime is at least 0.
    assert their_lifetime([0.0, 0.0]) == -1
    np.testing.assert_array_equal(lifetime_energy_minimum(np.array([0, 5]), np.array([0.0, 10.2]), 0.5), [0, 24])


def test_consumption_per_lifetime_worked_by_hand():
    # 4500 J at the start, 4200 J after slot floor(0.75 T): 300 J over a lifetime of 600 -> 0.5 J per transmission.
    assert consumption_rate_per_lifetime(4500.0, 4200.0, 600) == pytest.approx(0.5, rel=1e-15)
    np.testing.assert_array_equal(consumption_rate_per_lifetime(np.array([10.0, 10.0]), np.array([4.0, 4.0]),
                                                                np.array([3, 0])), [2.0, 0.0])


def test_the_default_rules_are_the_model():
    assert defaults()["metrics"] == {"consumption": "per-slot", "lifetime": "transmissions"}


@pytest.mark.parametrize("depletion", ["clamps", "dies"])
def test_a_run_records_their_lifetime_from_its_own_energy_trace(tmp_path, depletion):
    # Small batteries, so that many UAVs run empty inside the episode and the minimum is not the last slot.
    args = ["run", str(ROOT / "scenarios" / "authors-code.toml"), "--runs", "3", "--episodes", "3", "--steps", "60",
            "--grid", "12", "--quiet", "--set", "uav.energy_min=15", "--set", "uav.energy_max=45",
            "--set", f"energy.depletion={depletion}", *RULES]
    traced = tmp_path / "traced"
    assert main([*args, "--out", str(traced), "--trace"]) == 0
    energy: dict = {}
    for r in rows(traced / "trace.csv"):
        energy.setdefault((r["run"], r["episode"], r["uav"]), []).append(float(r["energy"]))
    episodes = rows(traced / "episodes.csv")
    assert len(episodes) == 3 * 3 * 5
    early = 0
    for r in episodes:
        e = energy[(r["run"], r["episode"], r["uav"])]
        assert len(e) == 60
        want = max(their_lifetime(e), 0)
        assert int(r["lifetime"]) == want, (r["run"], r["episode"], r["uav"])
        early += want < 60
        drop = float(r["energy_start"]) - float(r["energy_75"])
        assert float(r["energy_75"]) == e[45 - 1]  # after floor(0.75 * 60) = 45 slots
        assert float(r["consumption_rate"]) == pytest.approx(drop / want if want > 0 else 0.0, rel=1e-15)
    assert early >= 10  # the case that differs from the model's lifetime is exercised
    fast = tmp_path / "fast"  # the compiled (fused) path records the same minimum
    assert main([*args, "--out", str(fast)]) == 0
    assert (fast / "episodes.csv").read_bytes() == (traced / "episodes.csv").read_bytes()


def test_the_default_rules_leave_the_model_s_columns(tmp_path):
    base = ["run", "--runs", "2", "--episodes", "2", "--steps", "40", "--grid", "12", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    assert main([*base, "--out", str(tmp_path / "b"), "--set", "metrics.lifetime=transmissions",
                 "--set", "metrics.consumption=per-slot"]) == 0
    assert (tmp_path / "a" / "episodes.csv").read_bytes() == (tmp_path / "b" / "episodes.csv").read_bytes()
    for r in rows(tmp_path / "a" / "episodes.csv"):
        assert int(r["lifetime"]) == int(r["transmissions"]) + int(float(r["energy_end"]) // 0.5)
        drop = float(r["energy_start"]) - float(r["energy_75"])
        assert float(r["consumption_rate"]) == pytest.approx(drop / 30, rel=1e-15)


def test_bad_metrics_rules_are_refused_in_one_line(capsys):
    assert main(["validate", "--set", "metrics.lifetime=forever"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavsim: error: ") and "metrics.lifetime: must be one of" in err and "\n" not in err


def test_the_authors_profile_file_and_the_reproduce_profile_are_in_step():
    s = tomllib.loads((ROOT / "scenarios" / "authors-code.toml").read_text())
    for dotted, value in AUTHORS_SETS.items():
        table, key = dotted.split(".")
        assert s[table][key] == value, dotted
    # [strategies] holds only what every mode shares; each mode's own choices are its [mode_strategies.N] table,
    # and a mode without one (mode 2) keeps its preset.
    assert set(s["strategies"]) == {"reward"}
    per_mode = {m: {f"strategies.{k}": v for k, v in table.items()} for m, table in s["mode_strategies"].items()}
    assert per_mode == {m: keys for m, keys in AUTHORS_PER_MODE.items() if keys}


def test_compare_of_the_profile_file_runs_each_mode_as_the_reproduce_profile_defines_it():
    from uavsim.api import mode_scenarios, open_session
    from uavsim.plugin.registry import strategy_names

    sess = open_session(str(ROOT / "scenarios" / "authors-code.toml"))
    ran = {s.mode: strategy_names(sess.registry, s)[0] for _, s in mode_scenarios(sess, range(5))}
    for m in range(5):
        nested: dict = {"mode": m}
        for dotted, value in {**AUTHORS_SETS, **AUTHORS_PER_MODE[str(m)]}.items():
            table, key = dotted.split(".")
            nested.setdefault(table, {})[key] = value
        ref = open_session(None, nested)
        assert ran[m] == strategy_names(ref.registry, ref.scenario)[0], m
    # Their choices differ between modes: mode 2 draws its primary region, mode 1 its allocation, at random.
    assert ran[0]["primary_region"] == "nearest-receiver" and ran[2]["primary_region"] == "random"
    assert ran[3]["sensing_allocation"] == "serial-dictatorship" and ran[1]["sensing_allocation"] == "random"
