"""``[mode_strategies.N]``: strategies for one mode only, so a comparison runs each mode as a profile defines it."""

import json

import pytest

from conftest import SMALL, run_cli
from uavsim.api import mode_scenarios, open_session
from uavsim.plugin.errors import ScenarioError


def _resolve(table):
    return open_session({**SMALL, "mode_strategies": table})


@pytest.mark.parametrize("table, key, reason", [
    ({"x": {"relay": "random"}}, "mode_strategies.x", "must be named by a mode number"),
    ({"01": {"relay": "random"}}, "mode_strategies.01", "must be named by a mode number"),
    ({"99": {"relay": "random"}}, "mode_strategies.99", "mode 99 is not defined by any plugin (available: 0, 1, 2"),
    ({"1": "random"}, "mode_strategies.1", "must be a table, got str"),
    ({"1": {"rleay": "random"}}, "mode_strategies.1.rleay", "unknown key (did you mean 'mode_strategies.1.relay'?)"),
    ({"1": {"relay": "randon"}}, "mode_strategies.1.relay", "no strategy named 'randon' (available: "),
    ({"1": {"relay": 3}}, "mode_strategies.1.relay", "must be a string, got int 3"),
])
def test_a_bad_table_is_refused_naming_its_key(table, key, reason):
    with pytest.raises(ScenarioError) as e:
        _resolve(table)
    assert e.value.key == key and reason in e.value.reason


def test_each_mode_takes_its_own_table_after_the_shared_one():
    sess = open_session({**SMALL, "strategies": {"reward": "best-so-far"},
                         "mode_strategies": {"0": {"sensing_allocation": "serial-dictatorship"},
                                             "1": {"primary_region": "nearest-receiver", "reward": "rate-change"}}})
    got = {label: sess.offer(s).names for label, s in mode_scenarios(sess, [0, 1, 2])}
    assert list(got) == ["0+reward=best-so-far+sensing_allocation=serial-dictatorship",
                         "1+reward=rate-change+primary_region=nearest-receiver", "2+reward=best-so-far"]
    n0, n1, n2 = got.values()
    assert (n0["sensing_allocation"], n0["reward"], n0["primary_region"]) == ("serial-dictatorship", "best-so-far",
                                                                             "best-throughput")
    assert (n1["primary_region"], n1["reward"], n1["sensing_allocation"]) == ("nearest-receiver", "rate-change",
                                                                             "random")
    assert (n2["primary_region"], n2["reward"]) == ("random", "best-so-far")


def test_a_mode_table_runs_as_the_same_strategy_given_to_every_mode(tmp_path):
    # [mode_strategies.0] in mode 0 is [strategies] in mode 0: the same bytes.
    base = ["--runs", "2", "--episodes", "2", "--steps", "40", "--grid", "12", "--regions", "9"]
    a, b = tmp_path / "a", tmp_path / "b"
    r1 = run_cli("run", *base, "--set", "mode_strategies.0.sensing_allocation=serial-dictatorship", "--out", a)
    r2 = run_cli("run", *base, "--set", "strategies.sensing_allocation=serial-dictatorship", "--out", b)
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    assert (a / "episodes.csv").read_bytes() == (b / "episodes.csv").read_bytes()


def test_compare_records_what_each_mode_ran_in_the_manifest(tmp_path):
    out = tmp_path / "c"
    r = run_cli("compare", "--runs", "2", "--episodes", "2", "--steps", "40", "--grid", "12", "--regions", "9",
                "--modes", "0,2", "--set", "mode_strategies.0.primary_region=nearest-receiver", "--out", out)
    assert r.returncode == 0, r.stderr
    modes = {m["mode"]: m["strategies"] for m in json.loads((out / "manifest.json").read_text())["modes"]}
    assert modes["0+primary_region=nearest-receiver"]["primary_region"]["name"] == "nearest-receiver"
    assert modes["2"]["primary_region"]["name"] == "random"
