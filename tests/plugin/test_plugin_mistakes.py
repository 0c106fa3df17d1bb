"""A plugin author's mistakes are refused at registration or before any slot runs, each in one line naming the plugin.

The plugins of ``tests/example_plugins/`` each plant one mistake: a hook name uavsim does not have
(``misspelled_hook``, ``mobility_hook``), a ``uavsim_*`` function without ``@hookimpl``
(``unmarked_hook``), a hook implementation pluggy refuses (``bad_hookimpl``), and strategies whose
results their extension point cannot use (``bad_results``). Every case goes through the command
line, :func:`uavsim.cli.main` in this process, and one through the console script in a subprocess.
"""

from __future__ import annotations

import pluggy
import pytest

import slot_trace
import uavsim
from conftest import run_cli, run_main
from uavsim.plugin import manager
from uavsim.plugin.manager import PluginError, check_hooks, make_plugin_manager

TINY = ["--runs", "2", "--episodes", "1", "--steps", "5", "--quiet"]

MISSPELLED = ("uavsim: error: <command line>: -p misspelled_hook: uavsim_strategis is marked @hookimpl but is no "
              "hook of uavsim (did you mean 'uavsim_strategies'?)\n")
MOBILITY = ("uavsim: error: <command line>: -p mobility_hook: uavsim_mobilty is marked @hookimpl but is no hook of "
            "uavsim (there is no hook per extension point: uavsim_strategies returns the mobility strategies, "
            "Strategy('mobility', name, factory, description))\n")


def test_a_misspelled_hook_is_refused_with_the_nearest_hook(tmp_path):
    for command in (["validate"], ["plugins"], ["run", *TINY, "--out", tmp_path / "out"]):
        r = run_main(*command, "-p", "misspelled_hook")
        assert (r.returncode, r.stderr, r.stdout) == (2, MISSPELLED, "")
    assert not (tmp_path / "out").exists()


def test_a_hook_per_extension_point_is_refused_through_the_console_script(tmp_path):
    r = run_cli("run", *TINY, "-p", "mobility_hook", "--out", tmp_path / "out")
    assert (r.returncode, r.stderr, r.stdout) == (2, MOBILITY, "")
    assert not (tmp_path / "out").exists()


def test_check_hooks_follows_pluggy_an_optional_hook_is_accepted():
    class Later:
        @uavsim.hookimpl(optionalhook=True)
        def uavsim_in_a_later_release(self):
            pass

    class Typo:
        @uavsim.hookimpl
        def uavsim_slotend(self, batch, slot):
            pass

    pm = make_plugin_manager(entry_points=False)
    pm.register(Later(), name="later")
    check_hooks(pm)  # pluggy's check_pending lets an optional hook wait for its specification
    pm.register(Typo(), name="typo")
    with pytest.raises(PluginError) as e:
        check_hooks(pm)
    assert str(e.value) == ("<entry point>: typo: uavsim_slotend is marked @hookimpl but is no hook of uavsim "
                            "(did you mean 'uavsim_slot_end'?)")
    with pytest.raises(pluggy.PluginValidationError):  # the check is pluggy's own
        pm.check_pending()


def test_an_unmarked_hook_function_is_named_in_a_warning_once(monkeypatch):
    monkeypatch.setattr(manager, "_WARNED", set())
    warning = ("uavsim: warning: <command line>: -p unmarked_hook: uavsim_modes is not marked @hookimpl, so it is "
               "never called: mark it @uavsim.hookimpl for uavsim to call it\n")
    r = run_main("validate", "-p", "unmarked_hook", "--set", "strategies.mobility=unmarked-stay")
    assert (r.returncode, r.stderr) == (0, warning)
    assert r.stdout.startswith("ok: <default scenario> (mode 0 with custom strategies")
    # What pluggy skipped is really skipped: the unmarked function's mode 12 does not exist.
    r = run_main("validate", "-p", "unmarked_hook", "--mode", "12")
    assert r.returncode == 2 and r.stderr.startswith("uavsim: error: <command line>: mode: mode 12 is not defined")
    assert warning not in r.stderr  # once per process: a sweep opens a session per point


def test_only_functions_the_module_defines_are_looked_at():
    import unmarked_hook

    pm = make_plugin_manager(entry_points=False)
    assert manager.unmarked_hooks(pm, unmarked_hook) == ["uavsim_modes"]
    import greedy_allocation  # every uavsim_* function marked

    assert manager.unmarked_hooks(pm, greedy_allocation) == []
    for name, plugin in make_plugin_manager().list_name_plugin():  # the built-in strategies mark theirs
        assert manager.unmarked_hooks(pm, plugin) == [], name


def test_pluggys_validation_message_is_shown_in_full_on_one_line():
    r = run_main("validate", "-p", "bad_hookimpl")
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == ("uavsim: error: <command line>: -p bad_hookimpl: cannot be registered: PluginValidationError: "
                        "Plugin 'bad_hookimpl' for hook 'uavsim_episode_end'; hookimpl definition: "
                        "uavsim_episode_end(batch, episode, record, colour); Argument(s) {'colour'} are declared in "
                        "the hookimpl but can not be found in the hookspec\n")


RESULTS = {
    "sensing_allocation=bare-int": "sensing_allocation strategy 'bare-int' returned 3 (an int); expected a sequence "
                                   "of regions (one for each of the 4 sensing UAVs)",
    "mobility=no-protocol": "mobility strategy 'no-protocol': the agent (NoProtocol) has no method allocate, "
                            "begin_episode, act, learn; a mobility agent needs allocate, begin_episode, act, learn",
    "mobility=not-callable": "mobility strategy 'not-callable': factory(params) returned a NoProtocol, which is not "
                             "callable; it must return f(spec) -> agent (an agent class itself, e.g. `lambda params: "
                             "MyAgent`, or MyAgent.strategy(name) for a uavsim.MobilityAgent)",
    "primary_region=raises": "primary_region strategy 'raises': f(situation) failed: IndexError: index 9 is out of "
                             "bounds for axis 0 with size 9",
}


@pytest.mark.parametrize("choice", list(RESULTS))
def test_a_wrong_strategy_result_stops_run_before_any_slot(tmp_path, choice):
    slot_trace.SEEN.update(slots=0, allocations=0)
    r = run_main("run", *TINY, "-p", "bad_results", "-p", "slot_trace", "--set", f"strategies.{choice}",
                 "--out", tmp_path / "out")
    assert (r.returncode, r.stderr) == (1, f"uavsim: strategy error: plugin 'bad_results': {RESULTS[choice]}\n")
    assert slot_trace.SEEN["slots"] == 0 and slot_trace.SEEN["allocations"] == 0
    assert not (tmp_path / "out" / "episodes.csv").exists()


@pytest.mark.parametrize("choice", [*RESULTS, "reward=scalar"])
def test_validate_refuses_a_wrong_strategy_result_with_its_dry_allocation_and_slot(tmp_path, choice):
    says = RESULTS.get(choice, "reward strategy 'scalar': the reward returned a float; expected float64 of shape "
                               "(lanes, uavs) = (1, 5)")  # only a slot shows it: the dry run's one run is one lane
    slot_trace.SEEN.update(slots=0, episodes=0)
    r = run_main("validate", "-p", "bad_results", "-p", "slot_trace", "--set", f"strategies.{choice}")
    assert (r.returncode, r.stderr, r.stdout) == (2, f"uavsim: strategy error: plugin 'bad_results': {says}\n", "")
    assert slot_trace.SEEN["slots"] == 0 and slot_trace.SEEN["episodes"] == 0  # observers are never called


def test_validate_passes_the_dry_run_of_good_strategies():
    slot_trace.SEEN.update(slots=0, allocations=0)
    r = run_main("validate", "-p", "bad_results", "-p", "slot_trace", "--set", "strategies.mobility=random-walk")
    assert (r.returncode, r.stderr) == (0, "")
    assert slot_trace.SEEN["slots"] == 0 and slot_trace.SEEN["allocations"] == 0


def test_the_api_raises_the_exported_strategy_error():
    from uavsim.engine.emergency_centre import StrategyError

    assert uavsim.StrategyError is StrategyError and "StrategyError" in uavsim.__all__
    with pytest.raises(uavsim.StrategyError, match=r"^plugin 'bad_results': sensing_allocation strategy 'bare-int' "):
        uavsim.simulate({"strategies": {"sensing_allocation": "bare-int"}}, runs=1, episodes=1, steps=2,
                        plugins=["bad_results"])
