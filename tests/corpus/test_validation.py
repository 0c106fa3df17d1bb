"""Bad input is refused before anything is simulated: exit code 2 and one line naming file, key and reason.

``tests/corpus/invalid/`` holds the corpus: one invalid scenario per file, whose first line is
``# expect: <the exact message>``: the whole error line is ``uavsim: error: FILE: <message>``, or
``uavsim: error: <message>`` when the message names another source (``<command line>: -p ...``).
An optional ``# args: ...`` line gives options (``-p MODULE``, ``--max-memory``). Every file goes
through :func:`uavsim.cli.main`, the console script's entry, in-process; a sample also through the
real console script in a subprocess, and a few through ``uavsim run`` and ``uavsim compare``,
which must refuse them before they create any output. ``tests/corpus/invalid/MESSAGES.md`` is the table
of every file and its message, kept in step with the files by a test.

The inputs a text file of the corpus cannot hold (empty, binary, not UTF-8, a directory, a
missing file, a device) are written by the tests and go through the real ``uavsim validate`` too.

A CLI process costs about half a second (the interpreter and the imports; none of them
simulates), so they are started in parallel, and the rest goes through the same
:func:`uavsim.cli.main` in-process: the command-line overrides and further checks of the schema.
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

if __name__ == "__main__":  # run as a script to regenerate its file: find tests/conftest.py as pytest does
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import conftest
from conftest import run_cli, run_main
from uavsim import ScenarioError, open_session
from uavsim.cli import main

INVALID = Path(__file__).parent / "invalid"
CORPUS = sorted(INVALID.glob("*.toml"))
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
PREFIX = "# expect: "

# Inputs that cannot live in a text file of the corpus: name -> (bytes to write, expected message).
# ``None`` is a missing file, ``"dir"`` a directory, ``"device"`` /dev/null.
GENERATED = {
    "empty.toml": (b"", "empty file"),
    "blank.toml": (b" \n\t\n", "empty file"),
    "binary.toml": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary file, not TOML"),
    "latin1.toml": ('name = "Montr\u00e9al"\n'.encode("latin-1"), "not UTF-8 text, not TOML"),
    "utf16.toml": ("runs = 3\n".encode("utf-16"), "binary file, not TOML"),
    "missing.toml": (None, "no such file"),
    "folder.toml": ("dir", "is a directory, not a scenario file"),
    "null": ("device", "not a regular file"),
    "huge.toml": (b"name = '" + b"x" * (5 << 20) + b"'\n", "larger than 1024 KiB: not a scenario file"),
    "nested.toml": (b"a = " + b"[" * 100_000 + b"]" * 100_000 + b"\n", "malformed TOML (nested more than 16 levels deep)"),
    "nested-small.toml": (b"a = " + b"[" * 900 + b"]" * 900 + b"\n", "malformed TOML (nested more than 16 levels deep)"),
}

# More scenarios, checked in-process: TOML text -> expected message.
MORE = {
    "[wrold]\ngrid = 9\n": "wrold: unknown key (did you mean 'world'?)",
    "steps = 60.5\n": "steps: must be an integer, got float 60.5",
    "[world]\ngrid = [9, 9, 9]\n": "world.grid: must be a positive integer or a list of two, got list [9, 9, 9]",
    "[world]\nregions = 8\n": "world.regions: 8 regions is not a perfect square; give [Mx, My] instead",
    "[world]\nregions = -4\n": "world.regions: must be positive, got -4",
    "[uav]\ncount = 1\n": "uav.count: must be >= 2, got 1",
    "[uav]\nenergy_min = 6000.0\n": "uav.energy_min: must not exceed uav.energy_max",
    "[radio]\nnoise_nw = 0\n": "radio.noise_nw: must be >= 1e-9, got 0",
    "[radio]\nfading = 'ricean'\n": "radio.fading: must be one of 'rayleigh', 'none', got 'ricean'",
    "[dynamics]\nspeed = -1.0\n": "dynamics.speed: must be 0 or in [0.001, 1e6], got -1.0",
    "[learning]\nbeta1 = nan\n": "learning.beta1: must be finite, got nan",
    "events = [1, 2]\n": "events: must be a list of [[events]] tables, got list [1, 2]",
    "[[events]]\ntime = 3\n": "events[0].kind: unknown event kind None; known: move_pt, move_pr, uav_failure, uav_join, priority",
    "[[events]]\nkind = 'move_pt'\n": "events[0]: needs exactly one of 'time' (a slot) or 'rate' (per slot)",
    "[[events]]\nkind = 'move_pt'\ntime = 2.5\n": "events[0].time: must be an integer slot, got 2.5",
    "[[events]]\nkind = 'uav_failure'\nrate = -0.1\n": "events[0].rate: must be a probability in [0, 1], got -0.1",
    "[[events]]\nkind = 'uav_join'\ntime = 1\nenergy = -5.0\n": "events[0].energy: must be >= 0, got -5.0",
    "[[events]]\nkind = 'uav_join'\ntime = 1\ncell = [1, -1]\n": "events[0].cell: must be a cell [x, y] of the grid, got [1, -1]",
    "[[events]]\nkind = 'uav_failure'\ntime = 1\nuav = 'leader'\n": "events[0].uav: must be a UAV index 0..4, 'relay' or 'random', got 'leader'",
    "[[events]]\nkind = 'priority'\ntime = 1\nmap = [1, 1, 1, 1, -1, 1, 1, 1, 1]\n":
        "events[0].map: needs 9 priorities >= 0 (one per region)",
    "mode = 3\n[strategies]\nmobility = 'teleport'\n":
        "strategies.mobility: no strategy named 'teleport' (available: constant-down, constant-left, constant-right, "
        "constant-stay, constant-up, hill-climb, plugin-policy, policy, q-learning, random-walk, team-q-learning)",
    "[plugin.wildfire]\nburn_steps = -1\n": "plugin.wildfire.burn_steps: must be >= 0, got -1",
    "[disaster]\nmodel = 'wildfire'\n[plugin.wildfire]\nwind = [1.0]\n": "plugin.wildfire.wind: must be a list of two numbers [x, y], got list [1.0]",
    "plugins = ['.relative']\n": "plugins[0]: '.relative' is not a module name (like 'package.module')",
}

# Command-line overrides on a valid scenario: the 'file' is <command line>.
COMMAND_LINE = [
    (["--set", "learning.epsilon=2"], "<command line>: learning.epsilon: must be in [0, 1], got 2"),
    (["--set", "learning.gama=0.5"], "<command line>: learning.gama: unknown key (did you mean 'learning.gamma'?)"),
    (["--set", "runs=five"], "<command line>: runs: must be an integer, got str 'five'"),
    (["--grid", "0"], "<command line>: world.grid: must be positive, got 0"),
    (["--grid", "10"], "<command line>: world.regions: a 10x10 grid cannot be cut into 3x3 equal regions"),
    (["--uavs", "10"], "<command line>: world.regions: 9 regions are fewer than the 10 UAVs need (one region per UAV)"),
    (["--episodes", "0"], "<command line>: episodes: must be > 0, got 0"),
    (["--set", "world.h_uav=0"], "<command line>: world.h_uav: must be > 0 with the default PT/PR positions (PT at (0, 13.5, 0), "
     "PR at (20.25, 13.5, 0) among the UAV cells); place world.pt and world.pr explicitly to fly at altitude 0"),
    (["--steps", "10", "--episodes", "1", "--set", "events=[{kind='uav_failure', time=10}]"],
     "<command line>: events[0].time: slot 10 is outside the schedule (0 .. 9 = episodes x steps - 1)"),
    (["--set", "strategies.relay=strongest"],
     "<command line>: strategies.relay: no strategy named 'strongest' (available: max-residual-energy, random)"),
    (["--mode", "9"], "<command line>: mode: mode 9 is not defined by any plugin (available: 0, 1, 2, 3, 4, 5, 6)"),
    (["--set", "disaster.model=earthquake"],
     "<command line>: disaster.model: no disaster model named 'earthquake' (available: wildfire)"),
    (["-p", ""], "<command line>: -p: '' is not a module name (like 'package.module')"),
    (["--set", "noequals"], "<command line>: --set: expected KEY=VALUE, got 'noequals'"),
    (["--set", "runs=1\nsteps=0"], "<command line>: --set: a value must be on one line"),
    (["--set", "world..grid=9"], "<command line>: --set: 'world..grid' is not a dotted key like world.grid"),
    (["--set", "mode=" + "9" * 5000], "<command line>: mode: malformed TOML (an integer of more than 4300 digits)"),
    (["--set", "runs=" + "[" * 3000], "<command line>: runs: malformed TOML (nested more than 16 levels deep)"),
    (["--set", "runs=" + "[" * 20 + "]" * 20], "<command line>: runs: malformed TOML (nested more than 16 levels deep)"),
    (["--set", "mode=99999999999999999999999"], "<command line>: mode: must be <= 1e6, got 99999999999999999999999"),
    (["--mode", "9" * 5000], "<command line>: argument --mode: expected an integer, got 5000 characters"),
    (["--set", "plugin.random-walk.foo=1"],
     "<command line>: plugin.random-walk.foo: unknown key (random-walk declares no parameters)"),
    (["--set", "plugin.q-learning.alpha=5.0"], "<command line>: plugin.q-learning.alpha: must be in (0, 1], got 5.0"),
    (["--set", "plugin.wildfir.spread=0.1"],
     "<command line>: plugin.wildfir: no strategy or disaster model named 'wildfir' (did you mean 'plugin.wildfire'?)"),
    (["--set", "plugins=['this']"], "<command line>: plugins: not registered: 'this'; a scenario never imports code: "
     "pass -p this (or install it through the 'uavsim' entry-point group)"),
    (["--set", "world.pt=[nan, 1, 0]"], "<command line>: world.pt: must be finite, got nan"),
    (["--set", "dynamics.speed=5e-324"],
     "<command line>: dynamics.speed: must not be subnormal (0 < |x| < 2.2e-308), got 5e-324"),
    (["--max-memory", "1k"], f"{SCENARIOS / 'default.toml'}: memory: needs about 312.7 MiB (largest: rate-map pass "
     "(states) 11.9 MiB; the process itself 300.0 MiB), more than --max-memory 1.0 KiB; uavsim itself takes about "
     "300.0 MiB: give --max-memory 312.7 MiB or more"),
    (["--max-memory", "lots"], "<command line>: argument --max-memory: expected a size such as 4G, 512M or bytes, "
     "got 'lots'"),
    # A plugin's whole-scenario check (uavsim_configure) blames where the key it names was set.
    (["--set", "plugin.wildfire.ignitions=[[500, 500]]"], "<command line>: plugin.wildfire.ignitions: must be a "
     "non-empty list of grid cells [[x, y], ...], got [[500, 500]]"),
    (["--set", "strategies.mobility=policy", "--set", "plugin.policy.path=no-such-policy.npz"],
     "<command line>: plugin.policy.path: 'no-such-policy.npz': no such file"),
]

# Corpus files that also go through `run` and `compare`: one per stage of the checks
# (file syntax, schema, whole scenario and events, names, plugin configuration).
THROUGH_RUN = ["malformed-toml", "steps-zero", "event-after-schedule", "strategy-unknown", "wildfire-spread"]
THROUGH_COMPARE = ["disaster-model-unknown", "fewer-regions-than-uavs"]


def expected(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith(PREFIX), f"{path.name}: the first line must be '{PREFIX}<message>'"
    return first[len(PREFIX):]


def corpus_args(path: Path) -> list[str]:
    """The options of a corpus file's ``# args:`` line (none without one)."""
    for line in path.read_text(encoding="utf-8").splitlines()[1:4]:
        if line.startswith("# args: "):
            return shlex.split(line[len("# args: "):])
    return []


def error_line(path: Path) -> str:
    """The exact line ``uavsim validate`` must print for a corpus file."""
    message = expected(path)
    return f"uavsim: error: {message}" if message.startswith("<") else f"uavsim: error: {path}: {message}"


def messages_table() -> str:
    rows = ["# The invalid corpus and the exact message of each file", "",
            "Regenerate with `python tests/corpus/test_validation.py` after adding a file.", "",
            "| file | message |", "|---|---|"]
    rows += [f"| `{p.name}` | {expected(p).replace('|', chr(92) + '|')} |" for p in CORPUS]
    return "\n".join(rows) + "\n"


def _parallel(calls: list[tuple]) -> list:
    """Each call through the real console script, in parallel processes; in the developers' fast loop
    (``pytest -m "not slow"``) through :func:`uavsim.cli.main` in this process, one after another, which
    checks the same messages and exit codes without an interpreter start-up per call."""
    if conftest.FAST:
        return [run_main(*args) for args in calls]
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 1)) as pool:
        return list(pool.map(lambda args: run_cli(*args), calls))


SUBPROCESS_SAMPLE = ["malformed-toml.toml", "code-plugins-marker.toml", "plugin-import-exits.toml",
                     "plugin-import-interrupts.toml", "toml-deep-nesting.toml", "bomb-steps.toml",
                     "random-walk-undeclared-key.toml", "nan-node-position.toml"]


@pytest.fixture(scope="module")
def validated() -> dict:
    """``uavsim validate FILE`` through the real console script for a sample of the corpus, in parallel."""
    paths = [INVALID / name for name in SUBPROCESS_SAMPLE]
    return dict(zip(SUBPROCESS_SAMPLE, _parallel([("validate", p, *corpus_args(p)) for p in paths])))


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> dict:
    """``uavsim validate PATH`` for every input of GENERATED, in parallel: name -> (path, CompletedProcess)."""
    folder = tmp_path_factory.mktemp("generated")
    paths = {}
    for name, (content, _) in GENERATED.items():
        path = paths[name] = Path(os.devnull) if content == "device" else folder / name
        if content == "dir":
            path.mkdir()
        elif isinstance(content, bytes):
            path.write_bytes(content)
    results = _parallel([("validate", paths[name]) for name in GENERATED])
    return {name: (paths[name], r) for name, r in zip(GENERATED, results)}


def _main(capsys, *args) -> subprocess.CompletedProcess:
    """``uavsim ARGS`` in this process (leaving its signal handlers as they were)."""
    handler = signal.getsignal(signal.SIGTERM)
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:  # argparse ends bad options this way, as the console script would
        code = exc.code
    finally:
        signal.signal(signal.SIGTERM, handler)
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


def refused(r, path, needle: str) -> None:
    """Exit 2, exactly one line on stderr naming ``path`` with ``needle``, no traceback, nothing on stdout."""
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("uavsim: error: "), lines[0]
    if path is not None:
        assert str(path) in lines[0], lines[0]
    assert lines[0] == f"uavsim: error: {needle}", f"expected {needle!r}, got {lines[0]!r}"
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_the_corpus_is_large_and_every_file_says_what_it_expects():
    assert len(CORPUS) >= 103  # every class of bad input has files
    for path in CORPUS:
        assert expected(path)
    assert (INVALID / "MESSAGES.md").read_text(encoding="utf-8") == messages_table(), \
        "tests/corpus/invalid/MESSAGES.md is out of date: run python tests/corpus/test_validation.py"


def exactly(r, line: str) -> None:
    """Exit 2 and exactly ``line`` on stderr, nothing on stdout."""
    assert (r.returncode, r.stderr, r.stdout) == (2, line + "\n", ""), (r.returncode, r.stderr)


@pytest.mark.parametrize("name", [p.name for p in CORPUS])
def test_validate_gives_every_corpus_file_its_exact_message(capsys, name):
    path = INVALID / name
    exactly(_main(capsys, "validate", path, *corpus_args(path)), error_line(path))


@pytest.mark.parametrize("name", SUBPROCESS_SAMPLE)
def test_the_console_script_gives_the_same_messages(validated, name):
    exactly(validated[name], error_line(INVALID / name))


@pytest.mark.parametrize("name", list(GENERATED))
def test_validate_refuses_files_that_are_not_toml_text(generated, name):
    path, r = generated[name]
    refused(r, path, f"{path}: {GENERATED[name][1]}")


@pytest.mark.parametrize("args, needle", COMMAND_LINE, ids=[" ".join(a) for a, _ in COMMAND_LINE])
def test_validate_refuses_bad_command_line_overrides(capsys, args, needle):
    refused(_main(capsys, "validate", SCENARIOS / "default.toml", *args), None, needle)


def test_validate_refuses_an_undeclared_plugin_parameter_through_the_console_script():
    r = run_cli("validate", "--set", "plugin.random-walk.foo=1")
    refused(r, None, "<command line>: plugin.random-walk.foo: unknown key (random-walk declares no parameters)")


@pytest.mark.parametrize("text, needle", list(MORE.items()), ids=list(MORE.values()))
def test_validate_refuses_more_scenarios(tmp_path, capsys, text, needle):
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    refused(_main(capsys, "validate", path), path, f"{path}: {needle}")


def test_run_and_compare_refuse_before_writing_anything(tmp_path):
    calls, outs, files = [], [], []
    for command, names in (("run", THROUGH_RUN), ("compare", THROUGH_COMPARE)):
        for name in names:
            path = INVALID / f"{name}.toml"
            out = tmp_path / command / name
            calls.append((command, path, "--quiet", "--out", out))
            outs.append(out)
            files.append(path)
    calls.append(("compare", "--modes", "0,9", "--runs", "1", "--episodes", "1", "--steps", "5", "--quiet",
                  "--out", tmp_path / "modes"))
    outs.append(tmp_path / "modes")
    for r, out, path in zip(_parallel(calls), outs, files + [None]):
        refused(r, path, error_line(path)[len("uavsim: error: "):] if path else
                "<command line>: --modes: mode 9 is not defined by any plugin (available: 0, 1, 2, 3, 4, 5, 6)")
        assert not out.exists()


def test_validate_accepts_a_valid_scenario():
    default, dynamic = _parallel([
        ("validate", SCENARIOS / "default.toml"),
        ("validate", SCENARIOS / "table-01-grid9-regions9.toml", "--runs", "2", "--set",
         "strategies.relay=random", "--set", "disaster.model=wildfire", "--set",
         "events=[{kind='uav_failure', time=5}, {kind='move_pr', rate=0.01}]"),
    ])
    assert default.returncode == 0 and default.stderr == ""
    assert default.stdout == (f"ok: {SCENARIOS / 'default.toml'} (mode 0: 5 UAVs, 27x27 grid, 9 regions, "
                              "40 episodes x 600 steps, 5 runs)\n")
    assert dynamic.returncode == 0, dynamic.stderr
    assert dynamic.stdout.startswith(f"ok: {SCENARIOS / 'table-01-grid9-regions9.toml'} (mode 0 with custom "
                                     "strategies: 5 UAVs, 9x9 grid, 9 regions, 40 episodes x 75 steps, 2 runs, "
                                     "2 events, disaster wildfire)")


def test_open_session_checks_every_name_before_simulating():
    with pytest.raises(ScenarioError) as e:
        open_session(None, modes=[0, 3, 9])
    assert (e.value.source, e.value.key) == ("<command line>", "--modes")
    assert "mode 9 is not defined by any plugin (available: 0, 1, 2, 3, 4, 5, 6)" in str(e.value)
    with pytest.raises(ScenarioError, match="requested twice"):
        open_session(None, modes=[0, 0])
    assert open_session(None, modes=[0, 1, 2, 3, 4]).scenario.mode == 0
    # A name is blamed on where it came from: the scenario, or the overrides.
    with pytest.raises(ScenarioError) as e:
        open_session({"strategies": {"relay": "strongest"}}, {"strategies": {"mobility": "random-walk"}})
    assert (e.value.source, e.value.key) == ("<dict>", "strategies.relay")
    with pytest.raises(ScenarioError) as e:
        open_session({"disaster": {"model": "wildfire"}}, {"disaster": {"model": "flood"}})
    assert (e.value.source, e.value.key) == ("<command line>", "disaster.model")


def test_messages_stay_on_one_line():
    with pytest.raises(ScenarioError) as e:
        open_session({"bad\nkey": 1})
    assert "\n" not in str(e.value) and "bad\\nkey" in str(e.value)


if __name__ == "__main__":  # regenerate the table of messages
    (INVALID / "MESSAGES.md").write_text(messages_table(), encoding="utf-8")
