"""The scripts of examples/ treat a bad argument as uavsim treats bad input: one line, exit 2, nothing written.

Every case runs the script in a process of its own (as a user does), in an empty folder with ``--out``
inside it: exit 2, one line ``SCRIPT: error: ...`` on stderr, no traceback, and the folder still empty.
A missing training library is named with the extra that installs it, by the script and by its plugin.
The TOML value the tabular recipe hands to ``uavsim compare --set`` is quoted: any folder name reads back.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from conftest import examples, run_cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(EXAMPLES))

from train_your_own_agent import toml_string  # noqa: E402

HUGE = str(10**30)
INVALID = Path(__file__).resolve().parents[1] / "corpus" / "invalid"

# (script, arguments) -> what the one line says after "SCRIPT: error: " ({here}: the folder the script runs in).
CASES = [
    ("train_your_own_agent.py", ["--train-episodes", "0"],
     "argument --train-episodes: expected an integer in 1..1,000,000,000,000, got '0'"),
    ("train_your_own_agent.py", ["--train-episodes", "-3"],
     "argument --train-episodes: expected an integer in 1..1,000,000,000,000, got '-3'"),
    ("train_your_own_agent.py", ["--train-episodes", "ten"],
     "argument --train-episodes: expected an integer in 1..1,000,000,000,000, got 'ten'"),
    ("train_your_own_agent.py", ["--train-episodes", "1_000"],
     "argument --train-episodes: expected an integer in 1..1,000,000,000,000, got '1_000'"),
    ("train_your_own_agent.py", ["--train-episodes", HUGE],
     f"argument --train-episodes: expected an integer in 1..1,000,000,000,000, got '{HUGE}'"),
    ("train_your_own_agent.py", ["--steps", "0"], "argument --steps: expected an integer in 1..1,000,000,000,000, "
                                                  "got '0'"),
    ("train_your_own_agent.py", ["--runs", "2.5"], "argument --runs: expected an integer in 1..1,000,000,000,000, "
                                                   "got '2.5'"),
    ("train_your_own_agent.py", ["--episodes", "-1"], "argument --episodes: expected an integer in "
                                                      "1..1,000,000,000,000, got '-1'"),
    ("train_your_own_agent.py", ["--seed", "-1"], "argument --seed: expected an integer in "
                                                  "0..18,446,744,073,709,551,615, got '-1'"),
    ("train_your_own_agent.py", ["--runs", "1000000000"], "<command line>: runs: must be <= 1e6, got 1000000000"),
    ("train_your_own_agent.py", ["--scenario", "nosuch.toml"], "argument --scenario: 'nosuch.toml': no such file"),
    ("train_your_own_agent.py", ["--scenario", "."], "argument --scenario: '.': is a directory, not a scenario file"),
    ("train_your_own_agent.py", ["--scenario", str(INVALID / "alpha-nan.toml")],
     f"{INVALID / 'alpha-nan.toml'}: learning.alpha: must be finite, got nan"),
    ("train_your_own_agent.py", ["--out", "{here}/file"], "argument --out: '{here}/file': {here}/file is a file, "
                                                          "not a folder"),
    ("train_your_own_agent.py", ["--out", "{here}/file/sub"], "argument --out: '{here}/file/sub': {here}/file is a "
                                                              "file, not a folder"),
    ("train_your_own_agent.py", ["--bogus"], "unrecognized arguments: --bogus"),
    ("train_sb3_ppo.py", ["--lanes", "0"], "argument --lanes: expected an integer in 1..4,096, got '0'"),
    ("train_sb3_ppo.py", ["--lanes", "100000"], "argument --lanes: expected an integer in 1..4,096, got '100000'"),
    ("train_sb3_ppo.py", ["--timesteps", "-5"], "argument --timesteps: expected an integer in 1..1,000,000,000,000, "
                                                "got '-5'"),
    ("train_sb3_ppo.py", ["--out", "{here}/file"], "argument --out: '{here}/file': {here}/file is a file, not a "
                                                   "folder"),
    ("train_torchrl_ppo.py", ["--frames", "0"], "argument --frames: expected an integer in 1..1,000,000,000,000, "
                                                "got '0'"),
    ("train_torchrl_ppo.py", ["--batch", "3"], "argument --batch: expected an integer in 4..1,000,000,000,000, "
                                               "got '3'"),
    ("train_torchrl_ppo.py", ["--frames", "100", "--batch", "200"],
     "argument --batch: 200 env steps per update is more than the --frames 100"),
    ("train_torchrl_ppo.py", ["--scenario", "nosuch.toml"], "argument --scenario: 'nosuch.toml': no such file"),
    ("train_rllib_ppo.py", ["--iterations", "0"], "argument --iterations: expected an integer in 1..1,000,000, "
                                                  "got '0'"),
    ("train_rllib_ppo.py", ["--iterations", HUGE], f"argument --iterations: expected an integer in 1..1,000,000, "
                                                   f"got '{HUGE}'"),
    ("train_rllib_ppo.py", ["--batch", "2"], "argument --batch: expected an integer in 4..1,000,000,000,000, "
                                             "got '2'"),
    ("train_rllib_ppo.py", ["--seed", "x"], "argument --seed: expected an integer in 0..18,446,744,073,709,551,615, "
                                            "got 'x'"),
]


def script(name: str, *args, cwd: Path, env_extra=None) -> subprocess.CompletedProcess:
    env = {**os.environ, **(env_extra or {})}
    return subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=cwd, env=env)


@pytest.mark.parametrize("name, args, line", CASES, ids=[f"{n} {' '.join(a)[:40]}" for n, a, _ in CASES])
def test_a_bad_argument_is_one_line_exit_2_and_nothing_written(tmp_path, name, args, line):
    (tmp_path / "file").write_text("not a folder")
    args = [a.replace("{here}", str(tmp_path)) for a in args]
    out = [] if "--out" in args else ["--out", tmp_path / "out"]
    r = script(name, *args, *out, cwd=tmp_path)
    assert (r.returncode, r.stdout, r.stderr) == (2, "", f"{name}: error: {line.replace('{here}', str(tmp_path))}\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


LIBRARIES = {"train_sb3_ppo.py": ("sb3", "torch"), "train_torchrl_ppo.py": ("torchrl", "torch"),
             "train_rllib_ppo.py": ("rllib", "torch")}


@pytest.mark.parametrize("name", list(LIBRARIES))
def test_the_recipes_plugin_without_its_library_names_the_extra(tmp_path, name):
    extra, module = LIBRARIES[name]
    if importlib.util.find_spec(module) is not None:
        pytest.skip(f"{module} is installed here: the line for a missing {module} cannot be seen")
    r = run_cli("compare", "-p", name.removesuffix(".py"), "--modes", "0,6", "--out", tmp_path / "out",
                env_extra={"PYTHONPATH": str(EXAMPLES)})
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: <command line>: -p {name.removesuffix('.py')}: "
                                           f"uavsim_policies failed: ImportError: needs {module} (not installed): "
                                           f"pip install \"uavsim-spectrum[{extra}]\"\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", list(LIBRARIES))
def test_the_recipe_without_its_library_names_the_extra_after_checking_its_arguments(tmp_path, name):
    extra, module = LIBRARIES[name]
    if importlib.util.find_spec(module) is not None:
        pytest.skip(f"{module} is installed here: the line for a missing {module} cannot be seen")
    r = script(name, "--out", tmp_path / "out", "--steps", "5", cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    line, = r.stderr.splitlines()
    assert line.startswith(f"{name}: error: needs {module}") and \
        line.endswith(f"(not installed): pip install \"uavsim-spectrum[{extra}]\""), line
    assert not list(tmp_path.iterdir())


TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=40)


@settings(max_examples=examples(500))
@given(TEXT)
def test_a_toml_string_reads_back_as_the_text(text):
    assert tomllib.loads(f"v = {toml_string(text)}") == {"v": text}


@settings(max_examples=examples(300))
@given(TEXT)
def test_set_reads_the_quoted_value_back_as_the_text(text):
    from uavsim.scenario.schema import parse_value

    assert parse_value(toml_string(text), "plugin.policy.path") == text


def test_a_text_toml_cannot_hold_is_refused():
    with pytest.raises(ValueError, match="not UTF-8 text"):
        toml_string("folder\udcff")


@pytest.mark.slow
def test_a_folder_named_like_toml_reaches_compare_as_it_is(tmp_path):
    """``--out '"t" #'``: a quote and a comment sign in the name; the comparison reads the policy from that folder."""
    import json

    out = tmp_path / '"t" #'
    r = script("train_your_own_agent.py", "--out", out, "--train-episodes", "1", "--steps", "5", "--runs", "1",
               "--episodes", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((out / "compare" / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["scenario"]["plugin"]["policy"]["path"] == str(out / "policy.npz")
