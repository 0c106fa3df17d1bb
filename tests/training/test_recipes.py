"""The training recipes of examples/ run as written, at a small scale, on their real libraries.

Each needs torch and its library, installed by the extra of the recipe's name (``pip install
"uavsim-spectrum[sb3]"``, ``[torchrl]``, ``[rllib]``; ``[train]`` for all three); a test skips, saying which is
missing, where they are not installed. Slow: each trains briefly, evaluated on its held-out seeds several times
(a small ``--eval-every``), writes its learning curve (CSV, PNG, TensorBoard), saves the policy and its best
checkpoint, and runs ``uavsim compare --modes 0,4,6`` on the first held-out seed with the example as the policy's
plugin: mode 6 there is the best row's score on that seed. Without its library a recipe stops at once with one
line naming that extra.
"""

from __future__ import annotations

import csv
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SMALL = ["--steps", "50", "--runs", "2", "--episodes", "2"]
#: Per recipe: the script, the modules it needs, its training options (a few agent-steps, an evaluation at each
#: rollout or iteration: three evaluations or more, the untrained policy's and the last one's among them), the
#: last and the best policy saved.
RECIPES = {
    "sb3": ("train_sb3_ppo.py", ["torch", "stable_baselines3"],
            ["--timesteps", "2000", "--lanes", "2", "--eval-every", "500"], "ppo.zip", "best.zip"),
    "torchrl": ("train_torchrl_ppo.py", ["torch", "torchrl", "tensordict", "tensorboard"],
                ["--frames", "200", "--batch", "100", "--eval-every", "400"], "actor.pt", "best.pt"),
    "rllib": ("train_rllib_ppo.py", ["torch", "ray", "tensorboardX"],
              ["--iterations", "2", "--batch", "400", "--eval-every", "2000"], "module", "best"),
}
MODE_6 = re.compile(r"^mode 6 \(.*\): mean sum throughput per episode (\S+) bit/s/Hz \(held-out seed (\d+)\)$")


@pytest.mark.slow
@pytest.mark.parametrize("recipe", list(RECIPES))
def test_the_recipe_trains_saves_and_compares(recipe, tmp_path):
    script, needs, options, saved, best = RECIPES[recipe]
    missing = [m for m in needs if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (pip install \"uavsim-spectrum[{recipe}]\")")
    r = subprocess.run([sys.executable, str(EXAMPLES / script), "--out", str(tmp_path), *options, *SMALL],
                       capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / saved).exists() and (tmp_path / best).exists()
    lines = [line for line in r.stdout.splitlines() if line.startswith("mode ")]
    assert [line.split()[1] for line in lines] == ["0", "4", "6"]
    rows = (tmp_path / "compare" / "episodes.csv").read_text().splitlines()
    assert {row.split(",")[0] for row in rows[1:]} == {"0", "4", "6"} and len(rows) == 1 + 3 * 2 * 2 * 5
    # The learning curve: a row per evaluation, its picture, the library's TensorBoard files.
    assert (tmp_path / "learning_curve.png").stat().st_size > 0
    assert any(f.is_file() and f.stat().st_size > 0 for f in (tmp_path / "tensorboard").rglob("*"))
    with open(tmp_path / "learning_curve.csv", newline="") as f:
        curve = list(csv.DictReader(f))
    assert len(curve) >= 3 and curve[0]["agent_steps"] == "0", curve
    first_seed = next(c for c in curve[0] if c.startswith("score_seed_")).removeprefix("score_seed_")
    top = max(curve, key=lambda row: float(row["score"]))  # the first of equals, as the curve keeps its best
    value, seed = MODE_6.match(lines[2]).groups()
    assert seed == first_seed, lines[2]
    assert value == f"{float(top[f'score_seed_{seed}']):.1f}", (lines[2], top)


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
