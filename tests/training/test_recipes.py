"""The training recipes of examples/ run as written, at a small scale, on their real libraries.

Each needs torch and its library, installed by the extra of the recipe's name (``pip install
"uavsim-spectrum[sb3]"``, ``[torchrl]``, ``[rllib]``; ``[train]`` for all three); a test skips, saying which is
missing, where they are not installed. Slow: each trains briefly, saves the policy and runs ``uavsim compare
--modes 0,4,6`` with the example as the policy's plugin. Without its library a recipe stops at once with one
line naming that extra.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SMALL = ["--steps", "50", "--runs", "2", "--episodes", "2"]
RECIPES = {
    "sb3": ("train_sb3_ppo.py", ["torch", "stable_baselines3"], ["--timesteps", "2000", "--lanes", "2"], "ppo.zip"),
    "torchrl": ("train_torchrl_ppo.py", ["torch", "torchrl", "tensordict"], ["--frames", "200", "--batch", "100"],
                "actor.pt"),
    "rllib": ("train_rllib_ppo.py", ["torch", "ray"], ["--iterations", "1", "--batch", "400"], "module"),
}


@pytest.mark.slow
@pytest.mark.parametrize("recipe", list(RECIPES))
def test_the_recipe_trains_saves_and_compares(recipe, tmp_path):
    script, needs, options, saved = RECIPES[recipe]
    missing = [m for m in needs if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (pip install \"uavsim-spectrum[{recipe}]\")")
    r = subprocess.run([sys.executable, str(EXAMPLES / script), "--out", str(tmp_path), *options, *SMALL],
                       capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / saved).exists()
    lines = [line for line in r.stdout.splitlines() if line.startswith("mode ")]
    assert [line.split()[1] for line in lines] == ["0", "4", "6"]
    rows = (tmp_path / "compare" / "episodes.csv").read_text().splitlines()
    assert {row.split(",")[0] for row in rows[1:]} == {"0", "4", "6"} and len(rows) == 1 + 3 * 2 * 2 * 5


#: Per recipe, the module that only its extra installs (hidden from the recipe below).
OWN_LIBRARY = {"sb3": "stable_baselines3", "torchrl": "torchrl", "rllib": "ray"}


@pytest.mark.parametrize("recipe", list(RECIPES))
def test_without_its_library_a_recipe_names_the_extra_that_installs_it(recipe, tmp_path):
    script = RECIPES[recipe][0]
    hide = OWN_LIBRARY[recipe]
    code = (f"import runpy, sys; sys.modules[{hide!r}] = None; sys.argv = [{script!r}, '--out', {str(tmp_path)!r}]; "
            f"runpy.run_path({str(EXAMPLES / script)!r}, run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 2, r.stderr[-2000:]
    line, = r.stderr.splitlines()
    assert line.startswith(f"{script}: error: needs ") and hide in line, line
    assert line.endswith(f"(not installed): pip install \"uavsim-spectrum[{recipe}]\""), line
    assert not list(tmp_path.iterdir())  # nothing trained, nothing written
