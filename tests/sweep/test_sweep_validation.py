"""Every bad input of ``uavsim sweep`` is refused before anything runs: exit 2, one exact line, no output folder.

The cases go through :func:`uavsim.cli.main` in this process (the console
script's entry; no cluster is started for a refused sweep), a sample also
through the real console script. Sweep files are written by the tests: their
format is not a scenario's, so they do not belong to ``tests/corpus/invalid/``.
"""

from __future__ import annotations


import pytest

from conftest import run_cli
from test_faults import cli

CL = "<command line>"

# --sweep and other options -> the exact message after "uavsim: error: ".
OPTIONS = [
    (["--sweep", "learning.epslon=0.1,0.2"], f"{CL}: learning.epslon: unknown key (did you mean 'learning.epsilon'?)"),
    (["--sweep", "learning.epsilon="], f"{CL}: learning.epsilon: empty axis: give at least one value"),
    (["--sweep", "uav.count=3,four"], f"{CL}: uav.count: must be an integer, got str 'four'"),
    (["--sweep", "learning.epsilon=0.1,2"], f"{CL}: learning.epsilon: must be in [0, 1], got 2"),
    (["--sweep", "uav.count=5,10"], f"{CL}: world.regions: 9 regions are fewer than the 10 UAVs need (one region per "
     "UAV) (at point 2 of 2: uav.count=10)"),
    (["--sweep", "uav.count=5,10", "--sweep", "world.regions=9,16", "--grid", "12"],
     f"{CL}: world.regions: 9 regions are fewer than the 10 UAVs need (one region per UAV) (at point 3 of 4: "
     "uav.count=10, world.regions=9)"),
    (["--sweep", "world.grid=10"], f"{CL}: world.regions: a 10x10 grid cannot be cut into 3x3 equal regions (at point "
     "1 of 1: world.grid=10)"),
    (["--sweep", "learning.epsilon=1,1.0"], f"{CL}: learning.epsilon: the value 1.0 is given twice"),
    (["--sweep", "uav.count=5", "--sweep", "uav.count=6"],
     f"{CL}: uav.count: is swept twice: each key may be on one axis only"),
    (["--sweep", "learning={epsilon=0.1}", "--sweep", "learning.epsilon=0.2"],
     f"{CL}: learning.epsilon: overlaps the axis learning: each key may be on one axis only"),
    (["--sweep", "mode=0,1"], f"{CL}: mode: modes are swept with --modes (or modes = [...] in the sweep file), not "
     "as an axis"),
    ([], f"{CL}: --sweep: no axis: give --sweep KEY=V1,V2,... or [axes] in a sweep file"),
    (["--sweep", "noequals"], f"{CL}: --sweep: expected KEY=V1,V2,..., got 'noequals'"),
    (["--sweep", "world..grid=9"], f"{CL}: --sweep: 'world..grid' is not a dotted key like learning.epsilon"),
    (["--sweep", "learning.epsilon=0.1", "--modes", "0,9"],
     f"{CL}: --modes: mode 9 is not defined by any plugin (available: 0, 1, 2, 3, 4, 5, 6)"),
    (["--sweep", "learning.epsilon=0.1", "--modes", "0,0"], f"{CL}: --modes: expected distinct modes, got '0,0'"),
    (["--sweep", "learning.epsilon=0.1", "--set", "learning.gama=0.5"],
     f"{CL}: learning.gama: unknown key (did you mean 'learning.gamma'?)"),
    (["--sweep", "learning.epsilon=0.1", "--workers", "0"], f"{CL}: --workers: must be >= 1, got 0"),
    (["--sweep", "learning.epsilon=0.1", "--batch", "0"], f"{CL}: --batch: must be >= 1, got 0"),
    (["--sweep", "learning.epsilon=0.1", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
     f"{CL}: --workers: sizes the LocalCluster; with a scheduler the cluster has its own workers"),
    (["--sweep", "learning.epsilon=0.1", "--scheduler", "nonsense"],
     f"{CL}: --scheduler: 'nonsense' is not a scheduler address like tcp://HOST:PORT or tls://HOST:PORT "
     "(ValueError: missing port number in address 'nonsense')"),
    (["--sweep", "learning.epsilon=0.1", "--runs", "0"], f"{CL}: runs: must be > 0, got 0"),
    # Budgets before work: the grid's size is counted from the axes' lengths, before any point is built.
    (["--sweep", "seed=1,2,3", "--sweep", "learning.epsilon=0.1,0.2", "--max-points", "5"],
     f"{CL}: points: 3 x 2 = 6 points, more than the 5 allowed; give fewer values, or --max-points N (each point "
     "is checked before anything runs)"),
    (["--sweep", "seed=" + ",".join(map(str, range(1, 201))), "--sweep", "learning.alpha=" +
      ",".join(str(k / 100) for k in range(1, 101))],
     f"{CL}: points: 200 x 100 = 20000 points, more than the 10000 allowed; give fewer values, or --max-points N "
     "(each point is checked before anything runs)"),
    (["--sweep", "learning.epsilon=0.1", "--plan", "--resume"],
     f"{CL}: --plan: shows the whole sweep; it does not combine with --resume"),
    (["--sweep", "learning.epsilon=0.1", "--max-points", "0"], f"{CL}: --max-points: must be >= 1, got 0"),
    (["--sweep", "learning.epsilon=0.1", "--tls-key", "k.pem"],
     f"{CL}: --tls-key: is for a tls:// --scheduler; the LocalCluster makes its own credentials"),
    (["--sweep", "learning.epsilon=0.1", "--scheduler", "udp://127.0.0.1:1"],
     f"{CL}: --scheduler: 'udp://127.0.0.1:1' is not a scheduler address like tcp://HOST:PORT or tls://HOST:PORT "
     "(ValueError: unknown protocol 'udp')"),
]

# Sweep files (TOML text) -> the exact message after "uavsim: error: FILE: ".
FILES = {
    '[[zip]]\n"learning.alpha" = [0.1, 0.2]\n"learning.gamma" = [0.9, 0.8, 0.7]\n':
        "zip[0]: zipped axes of unequal length (learning.alpha has 2, learning.gamma has 3)",
    'runs = 1\n[base]\nsteps = 5\n[[zip]]\n"uav.count" = [3, 10]\n"world.grid" = [12, 12]\n':
        "world.regions: 9 regions are fewer than the 10 UAVs need (one region per UAV) (at point 2 of 2: "
        "uav.count=10, world.grid=12)",
    '[[zip]]\n"learning.alpha" = [0.1, 0.1]\n"learning.gamma" = [0.9, 0.9]\n':
        "zip[0]: the value [0.1, 0.9] is given twice",
    "[[zip]]\n": "zip[0]: empty: give two or more keys that vary together",
    '[axes]\n"learning.epsilon" = []\n': "axes.learning.epsilon: empty axis: give at least one value",
    '[axes]\n"uav.count" = [3, "four"]\n': "axes.uav.count: must be an integer, got str 'four'",
    '[axes]\n"learning.epsilon" = [0.1, 2.0]\n': "axes.learning.epsilon: must be in [0, 1], got 2.0",
    '[axes]\n"learning.epslon" = [0.1]\n': "axes.learning.epslon: unknown key (did you mean 'learning.epsilon'?)",
    "[axes]\nlearning.epsilon = 0.1\n": "axes.learning.epsilon: must be a list of values, got float 0.1",
    '[axis]\n"learning.epsilon" = [0.1]\n': "axis: unknown key (did you mean 'axes'?)",
    '[base]\nstepz = 3\n[axes]\n"learning.epsilon" = [0.1]\n': "base.stepz: unknown key (did you mean 'steps'?)",
    'runs = 0\n[axes]\n"learning.epsilon" = [0.1]\n': "runs: must be > 0, got 0",
    'modes = [0, 9]\n[axes]\n"learning.epsilon" = [0.1]\n':
        "modes: mode 9 is not defined by any plugin (available: 0, 1, 2, 3, 4, 5, 6)",
    'modes = 4\n[axes]\n"learning.epsilon" = [0.1]\n': "modes: must be a list, got int 4",
    'zip = 3\n': "zip: must be a list, got int 3",
    '[axes]\n"mode" = [0, 1]\n': "axes.mode: modes are swept with --modes (or modes = [...] in the sweep file), not "
                                "as an axis",
    'modes = []\n[axes]\n"learning.epsilon" = [0.1]\n':
        "modes: empty: list at least one mode, or leave modes out (the scenario's mode)",
    "[axes]\nseed = [" + ", ".join(map(str, range(1, 1001))) + "]\n\"learning.alpha\" = [" +
    ", ".join(str(k / 1000) for k in range(1, 1001)) + "]\n\"learning.gamma\" = [" +
    ", ".join(str(k / 1000) for k in range(1, 1001)) + "]\n":
        "points: 1000 x 1000 x 1000 = 1000000000 points, more than the 10000 allowed; give fewer values, or "
        "--max-points N (each point is checked before anything runs)",
    # Found by the sweep-file fuzz (tests/corpus/test_fuzz.py): a file without an axis named <command line>.
    "runs = 1\n": 'axes: no axis: give [axes] "KEY" = [V1, V2, ...], a [[zip]] of keys, or --sweep KEY=V1,V2,...',
    "[axes]\nlearning = {}\n": 'axes: no axis: give [axes] "KEY" = [V1, V2, ...], a [[zip]] of keys, or --sweep '
                               "KEY=V1,V2,...",
    # Found by the fuzz: a value of [base] refused by a check across keys was blamed on the base scenario.
    '[base]\nworld.grid = 6\nworld.regions = 4\nuav.count = 2\nplugin.wildfire.ignitions = [[0, 6]]\n'
    '[axes]\n"disaster.every" = [1]\n':
        "base.plugin.wildfire.ignitions: must be a non-empty list of grid cells [[x, y], ...], got [[0, 6]]",
    '[base]\nworld.grid = 6\nworld.regions = 4\nuav.count = 2\n[axes]\n"plugin.wildfire.ignitions" = [[[0, 6]]]\n':
        "axes.plugin.wildfire.ignitions: must be a non-empty list of grid cells [[x, y], ...], got [[0, 6]] (at point 1 "
        "of 1: plugin.wildfire.ignitions=[[0, 6]])",
    # Found by the fuzz: a missing base scenario was named, not the sweep file's key that names it.
    'scenario = "nosuch.toml"\n[axes]\nseed = [1]\n': "scenario: '{folder}/nosuch.toml': no such file",
    'scenario = "."\n[axes]\nseed = [1]\n': "scenario: '{folder}': is a directory, not a scenario file",
    "axes = [\n": None,  # malformed TOML: the message is tomllib's, checked by its start
}


@pytest.mark.parametrize("args, line", OPTIONS, ids=[" ".join(a) or "no axis" for a, _ in OPTIONS])
def test_bad_options_are_refused_in_one_line(tmp_path, args, line):
    out = tmp_path / "out"
    r = cli("sweep", *args, "--out", out)
    assert (r.returncode, r.stderr, r.stdout) == (2, f"uavsim: error: {line}\n", "")
    assert not out.exists()


@pytest.mark.parametrize("text", list(FILES), ids=[(m or "malformed")[:60] for m in FILES.values()])
def test_bad_sweep_files_are_refused_in_one_line(tmp_path, text):
    path = tmp_path / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    r = cli("sweep", path, "--out", out)
    assert r.returncode == 2 and r.stdout == "" and len(r.stderr.splitlines()) == 1, r.stderr
    if FILES[text] is None:
        assert r.stderr.startswith(f"uavsim: error: {path}: malformed TOML (")
    else:
        assert r.stderr == f"uavsim: error: {path}: {FILES[text].replace('{folder}', str(tmp_path))}\n"
    assert not out.exists()


@pytest.mark.slow
def test_a_missing_sweep_file_and_the_console_script(tmp_path):
    r = run_cli("sweep", tmp_path / "missing.toml", "--out", tmp_path / "out")
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: {tmp_path / 'missing.toml'}: no such file\n")
    r = run_cli("sweep", "--sweep", "learning.epslon=0.1", "--out", tmp_path / "out")
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: {CL}: learning.epslon: unknown key (did you mean "
                                           "'learning.epsilon'?)\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_nothing_written(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        # The command's own limit (5 s to connect) is what the message states; the test does not time it,
        # so that it holds on a loaded host.
        r = run_cli("sweep", "--sweep", "learning.epsilon=0.1", "--scheduler", f"tcp://127.0.0.1:{port}",
                    "--out", tmp_path / "out")
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"uavsim: error: {CL}: --scheduler: cannot reach the Dask scheduler "
                               f"'tcp://127.0.0.1:{port}' within 5 s (")
    assert not (tmp_path / "out").exists()
    r = run_cli("run", "--scheduler", "nonsense", "--out", tmp_path / "run")
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: {CL}: --scheduler: 'nonsense' is not a scheduler address "
                                           "like tcp://HOST:PORT or tls://HOST:PORT (ValueError: missing port number "
                                           "in address 'nonsense')\n")
    assert not (tmp_path / "run").exists()
    # The environment variable Dask reads is used the same way.
    r = run_cli("sweep", "--sweep", "learning.epsilon=0.1", "--out", tmp_path / "out",
                env_extra={"DASK_SCHEDULER_ADDRESS": "nonsense"})
    assert r.returncode == 2 and r.stderr.startswith("uavsim: error: <environment>: DASK_SCHEDULER_ADDRESS: 'nonsense' "
                                                     "is not a scheduler address"), r.stderr


def test_run_sweep_refuses_a_string_where_a_list_of_values_belongs(tmp_path):
    import uavsim

    for axes, line in (({"name": "abc"}, "<command line>: name: must be a list of values, got str 'abc'"),
                       ({"learning.epsilon": 0.1}, "<command line>: learning.epsilon: must be a list of values, got "
                                                   "float 0.1"),
                       (["name"], "<command line>: axes: must be a dict of dotted keys to lists of values, got list "
                                  "['name']")):
        with pytest.raises(uavsim.ScenarioError) as e:
            uavsim.run_sweep(tmp_path / "out", axes, runs=1, episodes=1, steps=5)
        assert isinstance(e.value, ValueError) and str(e.value) == line
    with pytest.raises(uavsim.ScenarioError) as e:
        uavsim.run_sweep(tmp_path / "out", {"seed": [1, 2, 3]}, runs=1, episodes=1, steps=5, max_points=2)
    assert str(e.value).startswith("<command line>: points: 3 = 3 points, more than the 2 allowed")
    with pytest.raises(uavsim.ScenarioError) as e:
        uavsim.run_sweep(tmp_path / "out", {"seed": [1]}, modes=[], runs=1, episodes=1, steps=5)
    assert str(e.value) == "<command line>: --modes: empty: give at least one mode"
    assert not (tmp_path / "out").exists()
