"""Writing a plugin as a newcomer would: a 3-line always-stay mobility run from the
plugin's own folder, and an author's mistakes blamed in one line naming the plugin and the strategy."""

import textwrap

import numpy as np
import pytest

from conftest import run_cli
from uavsim import MobilityAgent, MobilitySpec, STAY, Strategy
from uavsim.plugin.manager import factory_problem

TINY = ["--set", "runs=1", "--set", "episodes=2", "--set", "steps=20"]

STAY3 = '''\
from uavsim import MobilityAgent, hookimpl
@hookimpl
def uavsim_strategies(): return [MobilityAgent.strategy("always-stay", "every UAV hovers where it starts")]
'''


def write(folder, name, text):
    (folder / f"{name}.py").write_text(textwrap.dedent(text))


@pytest.mark.slow
def test_a_three_line_plugin_from_its_own_folder_makes_an_always_stay_mobility(tmp_path):
    write(tmp_path, "stay3", STAY3)
    assert len(STAY3.strip().splitlines()) == 3
    done = run_cli("run", "-p", "stay3", "--set", "strategies.mobility=always-stay", *TINY, "--out", "out",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = (tmp_path / "out" / "episodes.csv").read_text().splitlines()
    moves = [int(r.split(",")[8]) for r in rows[1:]]
    assert rows[0].split(",")[8] == "moves" and len(moves) == 2 * 5 and set(moves) == {0}


def test_the_base_class_defaults():
    spec = MobilitySpec(2, 3, (3, 3), np.ones((9, 5), bool), np.zeros((9, 5), np.int64))
    agent = MobilityAgent(spec, {"x": 1})
    state = np.zeros((2, 3), np.int64)
    assert agent.act(0, state, np.ones((2, 3), bool)).tolist() == [[STAY] * 3] * 2
    assert agent.act(0, state, state > 0).dtype == np.int64
    agent.allocate(np.arange(6).reshape(2, 3))
    assert agent.region.tolist() == [[0, 1, 2], [3, 4, 5]] and agent.params == {"x": 1}
    assert agent.learn(0, state, state, state * 0.0, state, state > 0) is None
    built = MobilityAgent.strategy("s").factory({"y": 2})(spec)
    assert isinstance(built, MobilityAgent) and built.params == {"y": 2}


@pytest.mark.slow
def test_a_module_not_found_says_how_to_make_it_importable(tmp_path):
    done = run_cli("plugins", "-p", "stay_prio", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "No module named 'stay_prio'" in done.stderr and f"working directory {tmp_path}" in done.stderr
    assert "PYTHONPATH" in done.stderr


CLASS_AS_FACTORY = '''\
import numpy as np
from uavsim import STAY, Strategy, hookimpl

class Stay:
    def __init__(self, spec): self.spec = spec
    def allocate(self, region): pass
    def begin_episode(self, episode, streams, steps): pass
    def act(self, t, state, alive): return np.full(state.shape, STAY)
    def learn(self, t, state, action, reward, next_state, mask): pass

@hookimpl
def uavsim_strategies(): return [Strategy("mobility", "stay", Stay, "never moves")]
'''

NO_PARAMS = '''\
from uavsim import MobilityAgent, Strategy, hookimpl
@hookimpl
def uavsim_strategies(): return [Strategy("mobility", "stay", lambda: MobilityAgent, "never moves")]
'''


@pytest.mark.parametrize("name, text, says", [
    ("class_factory", CLASS_AS_FACTORY, "mobility strategy 'stay': its factory is the class Stay, whose objects are "
                                        "not callable"),
    ("no_params", NO_PARAMS, "mobility strategy 'stay': its factory() cannot be called as factory(params)"),
])
@pytest.mark.slow
def test_a_factory_that_breaks_the_protocol_is_blamed_when_the_plugin_registers(tmp_path, name, text, says):
    write(tmp_path, name, text)
    done = run_cli("plugins", "-p", name, cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert done.stderr.count("\n") == 1 and done.stdout == ""
    assert done.stderr.startswith(f"uavsim: error: <command line>: -p {name}: {says}")
    assert "internal error" not in done.stderr


RAISES = '''\
from uavsim import MobilityAgent, Strategy, hookimpl

class Broken(MobilityAgent):
    def __init__(self, spec, params):
        super().__init__(spec, params)
        raise KeyError("speed")

def factory(params):
    if params.get("fail_in_factory"):
        raise ValueError("no such table")
    return lambda spec: Broken(spec, params)

@hookimpl
def uavsim_strategies(): return [Strategy("mobility", "broken", factory, "fails")]
'''


@pytest.mark.slow
def test_an_agent_that_fails_to_build_is_one_line_naming_the_plugin_and_strategy(tmp_path):
    write(tmp_path, "broken_agent", RAISES)
    done = run_cli("run", "-p", "broken_agent", "--set", "strategies.mobility=broken", *TINY, "--out", "out",
                   cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert done.stderr == ("uavsim: strategy error: plugin 'broken_agent': mobility strategy 'broken': building the "
                           "agent failed: KeyError: 'speed'\n")
    assert not (tmp_path / "out" / "episodes.csv").exists()


def test_the_registration_check_reads_signatures_without_calling():
    ok = [Strategy("mobility", "a", lambda params: MobilityAgent, ""), MobilityAgent.strategy("b"),
          Strategy("reward", "c", lambda params, extra=1: None, "")]
    assert [factory_problem(s) for s in ok] == [None, None, None]
    bad = Strategy("relay", "d", lambda params, more: None, "")
    assert factory_problem(bad) == "its factory(params, more) cannot be called as factory(params)"
    assert factory_problem(Strategy("relay", "e", 5, "")) == "its factory is a int, not callable as factory(params)"

