"""The registry: strategy lookup, offers and choice in one place, resolved once per mode; the extension points
declared once; the batch view as a protocol the engine implements; the errors in one module; run options
passed as one object; and compare's refusals before its output folder exists."""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import inspect
from collections import Counter
from pathlib import Path
from typing import Protocol

import numpy as np
import pytest

import counted_reward
import uavsim
from conftest import run_cli
from uavsim.plugin import registry as registry_module
from uavsim.plugin.protocol import EXTENSION_POINTS, POINTS, BatchView, ExtensionPoint, decided
from uavsim.plugin.registry import FACTORY_RETURNS, factory_returns

ROOT = Path(__file__).resolve().parents[2]
TINY = dict(runs=3, episodes=1, steps=4)
COUNTED = {"strategies.reward": "counted"}


def hooks():
    """docs/_hooks.py, imported by path as MkDocs does."""
    spec = importlib.util.spec_from_file_location("uavsim_docs_hooks_registry", ROOT / "docs" / "_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def lookups(monkeypatch):
    """The mode of every scenario whose strategy names are looked up, and the reward factory's calls, from here on."""
    modes = []
    real = registry_module.strategy_names

    def counted(registry, s, source="<scenario>"):
        modes.append(s.mode)
        return real(registry, s, source)

    monkeypatch.setattr(registry_module, "strategy_names", counted)
    counted_reward.BUILT.clear()
    return modes


# --------------------------------------------------------------------------------------------------
# Resolved once
# --------------------------------------------------------------------------------------------------

def test_compare_looks_each_mode_up_once_and_calls_each_factory_once_per_mode(lookups):
    # three units per mode (batch_size=1): the factories are not called again for each
    res = uavsim.compare(None, modes=[0, 4], sets=COUNTED, plugins=["counted_reward"], batch_size=1, **TINY)
    assert res.labels == ["0+reward=counted", "4+reward=counted"]
    assert Counter(lookups) == {0: 1, 4: 1}  # the scenario's own mode is mode 0: looked up once for both
    assert len(counted_reward.BUILT) == 2


def test_run_into_a_folder_looks_up_and_builds_once_per_mode(lookups, tmp_path):
    options = uavsim.RunOptions(sets=COUNTED, **TINY)
    uavsim.run_into(tmp_path / "cmp", modes=[1, 4], options=options, plugins=["counted_reward"], batch_size=1)
    # mode 0 is the scenario's own (checked when the session opens), 1 and 4 are compared
    assert Counter(lookups) == {0: 1, 1: 1, 4: 1}
    assert len(counted_reward.BUILT) == 2
    lookups.clear()
    counted_reward.BUILT.clear()
    uavsim.run_into(tmp_path / "run", options=options, plugins=["counted_reward"], batch_size=1, jobs=2)
    # built in this process before the workers fork: they inherit the strategies
    assert Counter(lookups) == {0: 1} and len(counted_reward.BUILT) == 1


def test_sharing_the_built_strategies_leaves_the_rows_as_they_were():
    # one unit per run or all runs in one unit: the same rows (the agents are built per batch)
    one = uavsim.simulate(None, sets=COUNTED, plugins=["counted_reward"], batch_size=1, **TINY)
    all_ = uavsim.simulate(None, sets=COUNTED, plugins=["counted_reward"], **TINY)
    assert one.csv_text() == all_.csv_text()


def test_a_session_keeps_a_bounded_number_of_resolved_scenarios():
    sess = uavsim.open_session(None, {"runs": 1})
    for k in range(sess.KEPT + 5):
        sess.offer(sess.scenario.replace(learning=sess.scenario.learning.replace(alpha=0.01 * (k + 1))))
    assert len(sess.resolved) == sess.KEPT


# --------------------------------------------------------------------------------------------------
# The extension points, declared once
# --------------------------------------------------------------------------------------------------

class Charging(Protocol):
    def __call__(self, situation, budget: float) -> int: ...


PLANTED = {**POINTS, "charging": ExtensionPoint(Charging, "station", "where a UAV recharges", "once per allocation",
                                                " (or None)")}


def test_a_point_added_to_the_declaration_shows_up_in_the_names_the_messages_and_the_docs():
    assert decided(PLANTED)["charging"] == "where a UAV recharges"
    assert factory_returns(PLANTED)["charging"] == "it must return f(situation, budget) -> station (or None)"
    table = hooks().points_markdown(PLANTED)
    assert ("| `charging` | where a UAV recharges | `f(situation, budget) -> station` "
            "([`Charging`][test_registry.Charging]) (or None) | once per allocation |") in table.splitlines()


def test_the_names_the_messages_and_the_docs_are_those_of_the_declaration():
    assert EXTENSION_POINTS == decided(POINTS) and list(EXTENSION_POINTS) == list(POINTS)
    assert FACTORY_RETURNS == factory_returns(POINTS)
    # the messages as they were written by hand before the declaration
    assert FACTORY_RETURNS["sensing_allocation"] == "it must return f(situation, uavs, regions, weight) -> regions"
    assert FACTORY_RETURNS["reward"] == ("it must return f(rate, previous_rate, moved) -> rewards, or a uavsim.Kernel, "
                                         "or an object with begin_episode(lanes, uavs) returning one of these")
    h = hooks()
    rows = [ln for ln in h.points_markdown().splitlines() if ln.startswith("| `")]
    assert [ln.split(" | ")[0].strip("| `") for ln in rows] == list(POINTS)
    # the plugin API page holds the table; the how-to holds the marker, and no copy of its own
    assert h.points_markdown() in h.api_pages()["reference/plugin-api.md"]
    howto = (ROOT / "docs" / "howto" / "strategy-plugin.md").read_text(encoding="utf-8")
    assert h.POINTS_MARKER in howto and not any(ln.startswith(f"| `{p}` |") for p in POINTS for ln in howto.splitlines())
    assert h.points_markdown() in h.on_page_markdown(howto, None, None, None)


def test_a_factory_returning_what_its_point_cannot_call_is_told_the_declared_signature(tmp_path):
    (tmp_path / "int_factory.py").write_text(
        "import uavsim\n@uavsim.hookimpl\ndef uavsim_strategies():\n"
        "    return [uavsim.Strategy('relay', 'seven', lambda params: 7, 'always UAV 7')]\n")
    r = run_cli("validate", "-p", "int_factory", "--set", "strategies.relay=seven", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr == ("uavsim: strategy error: plugin 'int_factory': relay strategy 'seven': factory(params) returned "
                        "a int, which is not callable; it must return f(situation, primary) -> UAV\n")


# --------------------------------------------------------------------------------------------------
# The batch view: a protocol of the plugin layer, implemented by the engine
# --------------------------------------------------------------------------------------------------

def _properties(cls) -> set[str]:
    return {n for n, v in vars(cls).items() if isinstance(v, property)}


def test_the_engines_view_implements_every_member_of_the_protocol_and_reads_the_live_batch():
    from uavsim.engine.batch import Batch, build_world
    from uavsim.engine.batchview import LiveBatchView
    from uavsim.io.results import Results

    assert len(_properties(BatchView)) == 27 and _properties(LiveBatchView) == _properties(BatchView)
    sess = uavsim.open_session(None, {"runs": 2, "episodes": 1, "steps": 3})
    s = sess.scenario
    b = Batch(s, build_world(s), sess.strategies(s), [0, 1], sess.pm.hook, Results(s, labels=["0"]))
    view = b.view
    assert isinstance(view, LiveBatchView) and isinstance(view, BatchView)
    assert (view.lanes, view.uavs, view.steps, view.runs, view.label) == (2, 5, 3, (0, 1), "0")
    b.slots.energy[1, 2] = 123.0  # live: the view sees the batch's arrays, not copies
    assert view.energy[1, 2] == 123.0 and not view.energy.flags.writeable
    with pytest.raises(dataclasses.FrozenInstanceError):
        view.scenario.runs = 5


def test_a_view_missing_a_member_is_not_a_batch_view():
    from uavsim.engine.batchview import LiveBatchView

    lacking = type("Lacking", (), {n: v for n, v in vars(LiveBatchView).items() if n != "flight"})
    assert not isinstance(lacking(object()), BatchView)


def test_the_plugin_layer_names_no_engine_attribute():
    # what the view reads of the engine (``self._b.``) is read in the engine only
    source = (ROOT / "uavsim" / "plugin" / "protocol.py").read_text(encoding="utf-8")
    assert "_b." not in source and "uavsim.engine" not in "".join(
        ast.unparse(n) for n in ast.walk(ast.parse(source)) if isinstance(n, (ast.Import, ast.ImportFrom)))


# --------------------------------------------------------------------------------------------------
# The errors, in one module
# --------------------------------------------------------------------------------------------------

ERRORS = ("ScenarioError", "PluginError", "PluginFault", "StrategyError", "UsageError", "InvalidAction")


def test_the_contracts_errors_are_defined_once_in_the_errors_module():
    defined = {}
    for path in (ROOT / "uavsim").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef) and node.name in ERRORS:
                defined.setdefault(node.name, []).append(str(path.relative_to(ROOT)))
    assert defined == {name: ["uavsim/plugin/errors.py"] for name in ERRORS}
    from uavsim.plugin import errors, manager
    from uavsim.scenario import schema

    assert uavsim.ScenarioError is errors.ScenarioError is schema.ScenarioError
    assert manager.PluginError is errors.PluginError and uavsim.StrategyError is errors.StrategyError


def test_the_errors_module_imports_nothing_of_uavsim():
    # so that every layer above the physics may raise its errors (scenario, io, engine, ...)
    tree = ast.parse((ROOT / "uavsim" / "plugin" / "errors.py").read_text(encoding="utf-8"))
    imported = [n.module if isinstance(n, ast.ImportFrom) else a.name for n in ast.walk(tree)
                if isinstance(n, (ast.Import, ast.ImportFrom)) for a in n.names]
    assert not [m for m in imported if m and m.startswith("uavsim")]


# --------------------------------------------------------------------------------------------------
# Run options passed once
# --------------------------------------------------------------------------------------------------

def test_the_run_options_are_an_object_or_the_documented_keywords_not_both(tmp_path):
    fields = [f.name for f in dataclasses.fields(uavsim.RunOptions)]
    assert set(fields) <= set(inspect.signature(uavsim.simulate).parameters)
    assert set(fields) - {"mode"} <= set(inspect.signature(uavsim.compare).parameters)
    by_keywords = uavsim.simulate(None, mode=4, runs=2, episodes=1, steps=5, sets={"seed": 3})
    by_options = uavsim.simulate(None, options=uavsim.RunOptions(mode=4, runs=2, episodes=1, steps=5, sets={"seed": 3}))
    assert by_keywords.csv_text() == by_options.csv_text()
    with pytest.raises(uavsim.UsageError, match=r"given twice: as options and as keywords \(runs\)"):
        uavsim.compare(None, modes=[0], runs=2, options=uavsim.RunOptions(runs=2))
    with pytest.raises(uavsim.UsageError, match="options must be a uavsim.RunOptions, got dict"):
        uavsim.run_into(tmp_path / "out", options={"runs": 2})
    assert not (tmp_path / "out").exists()


def rebuilt_options(source: str) -> list[int]:
    """Lines of ``source`` that build a RunOptions field by field (``RunOptions(runs=runs, ...)``)."""
    return [n.lineno for n in ast.walk(ast.parse(source)) if isinstance(n, ast.Call)
            and getattr(n.func, "id", getattr(n.func, "attr", "")) == "RunOptions" and any(k.arg for k in n.keywords)]


def test_no_module_of_the_package_rebuilds_the_options_by_hand():
    assert rebuilt_options("a = RunOptions(runs=runs, seed=seed)\nb = uavsim.RunOptions(**given)\n"
                           "c = uavsim.RunOptions(steps=5)\n") == [1, 3]  # the check sees a planted one
    found = {str(p.relative_to(ROOT)): rebuilt_options(p.read_text(encoding="utf-8"))
             for p in sorted((ROOT / "uavsim").rglob("*.py"))}
    assert {name: lines for name, lines in found.items() if lines} == {}


# --------------------------------------------------------------------------------------------------
# compare refuses before its folder exists
# --------------------------------------------------------------------------------------------------

NO_POLICY = ("uavsim: error: <scenario>: plugin.plugin-policy.name: no plugin registered a policy: load one with -p "
             "MODULE (a module whose uavsim_policies hook returns uavsim.Policy objects)\n")


@pytest.mark.parametrize("args, says", [
    (("compare", "--modes", "0,6"), NO_POLICY),
    (("compare", "-p", "linear_policy", "--modes", "0,6"),
     "uavsim: error: <scenario>: plugin.plugin-policy.name: several policies are registered (linear, linear-box): "
     "name one\n"),
    (("run", "--mode", "6"), NO_POLICY),
])
def test_a_policy_that_cannot_be_resolved_is_refused_before_the_folder_exists(tmp_path, args, says):
    out = tmp_path / "out"
    r = run_cli(*args, "--runs", 1, "--episodes", 1, "--steps", 5, "--quiet", "--out", out)
    assert (r.returncode, r.stderr) == (2, says)
    assert not out.exists()


def test_the_python_api_refuses_it_before_the_folder_exists_too(tmp_path):
    with pytest.raises(uavsim.ScenarioError, match="no plugin registered a policy"):
        uavsim.run_into(tmp_path / "out", modes=[0, 6], options=uavsim.RunOptions(runs=1, episodes=1, steps=5))
    assert not (tmp_path / "out").exists()
    # with the policy named, the same command writes its folder
    res = uavsim.run_into(tmp_path / "ok", modes=[0, 6], plugins=["linear_policy"],
                          options=uavsim.RunOptions(runs=1, episodes=1, steps=5,
                                                    sets={"plugin.plugin-policy.name": "linear"}))
    assert res.labels == ["0", "6"] and (tmp_path / "ok" / "manifest.json").is_file()
    assert np.isfinite(res.column("throughput")).all()
