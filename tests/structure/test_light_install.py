"""The core runs without the ``sweep`` extra, and every path that needs it says in one line which extra to install.

A subprocess hides Dask, distributed, pyarrow, pandas and cryptography behind a ``sys.meta_path``
finder that refuses them, as an install without the extra would: ``import uavsim, uavsim.cli`` and a
small ``run`` work, and ``uavsim sweep``, ``--format parquet``, ``--scheduler``, ``uavsim plot`` of a
Parquet folder, :func:`uavsim.load_sweep`, :func:`uavsim.run_sweep` and ``Results.to_pandas`` give
the line. ``.ci/wheel-check`` does the same with a real install of the wheel without extras.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from conftest import run_main
from uavsim.extras import EXTRAS, MissingExtra, require

BLOCKED = EXTRAS["sweep"]
INSTALL = 'pip install "uavsim-spectrum[sweep]"'


def line(feature: str, missing) -> str:
    return (f"{feature} needs the optional dependencies of the sweep extra ({', '.join(missing)} not installed): "
            f"{INSTALL}")


WITHOUT_EXTRA = textwrap.dedent('''\
    import importlib.abc, contextlib, io, json, signal, sys

    BLOCKED = set(sys.argv[1].split(","))

    class Absent(importlib.abc.MetaPathFinder):
        """As if the sweep extra were not installed: its modules cannot be found."""
        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, Absent())
    import uavsim, uavsim.cli
    out = {"loaded": sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED)}

    def cli(*args):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = uavsim.cli.main(list(args))
        signal.signal(signal.SIGINT, signal.default_int_handler)
        return [code, err.getvalue()]

    tmp = sys.argv[2]
    tiny = ["--runs", "1", "--episodes", "1", "--steps", "5", "--quiet"]
    out["run"] = cli("run", *tiny, "--out", f"{tmp}/csv")
    out["sweep"] = cli("sweep", "--sweep", "learning.alpha=0.1,0.2", "--out", f"{tmp}/sweep")
    out["parquet"] = cli("run", *tiny, "--format", "parquet", "--out", f"{tmp}/parquet")
    out["scheduler"] = cli("compare", *tiny, "--scheduler", "tcp://127.0.0.1:1", "--out", f"{tmp}/scheduler")
    out["plot"] = cli("plot", sys.argv[3])
    for name, call in [("load_sweep", lambda: uavsim.load_sweep(f"{tmp}/sweep")),
                       ("run_sweep", lambda: uavsim.run_sweep(f"{tmp}/api", {"learning.alpha": [0.1]})),
                       ("to_pandas", lambda: uavsim.simulate(None, runs=1, episodes=1, steps=5).to_pandas())]:
        try:
            call()
            out[name] = None
        except uavsim.extras.MissingExtra as exc:
            out[name] = str(exc)
    out["loaded_after"] = sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED)
    print(json.dumps(out))
''')


@pytest.fixture(scope="module")
def without_extra(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("light")
    parquet = tmp / "with-pyarrow"
    made = run_main("run", "--runs", "1", "--episodes", "1", "--steps", "5", "--quiet", "--format", "parquet",
                    "--out", parquet)
    assert made.returncode == 0, made.stderr
    r = subprocess.run([sys.executable, "-c", WITHOUT_EXTRA, ",".join(BLOCKED), str(tmp), str(parquet)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return {**json.loads(r.stdout.splitlines()[-1]), "tmp": tmp}


def test_importing_uavsim_and_its_command_line_loads_none_of_the_extra(without_extra):
    assert without_extra["loaded"] == [] and without_extra["loaded_after"] == []


def test_the_core_runs_without_the_extra(without_extra):
    assert without_extra["run"] == [0, ""]
    assert (without_extra["tmp"] / "csv" / "episodes.csv").is_file()


@pytest.mark.parametrize("name, feature, missing", [
    ("sweep", "uavsim sweep", BLOCKED),
    ("parquet", "--format parquet", ["pyarrow"]),
    ("scheduler", "--scheduler", ["dask", "distributed"]),
    ("plot", "uavsim plot of episodes.parquet", ["pyarrow"]),
])
def test_each_command_that_needs_the_extra_says_which_in_one_line(without_extra, name, feature, missing):
    assert without_extra[name] == [2, f"uavsim: error: {line(feature, missing)}\n"]
    if name != "plot":
        assert not (without_extra["tmp"] / name).exists()  # refused before the output folder is made


@pytest.mark.parametrize("name, feature, missing", [
    ("load_sweep", "uavsim.load_sweep", ["pyarrow", "pandas"]),
    ("run_sweep", "uavsim.run_sweep", BLOCKED),
    ("to_pandas", "Results.to_pandas()", ["pyarrow", "pandas"]),
])
def test_each_api_function_that_needs_the_extra_raises_missing_extra(without_extra, name, feature, missing):
    assert without_extra[name] == line(feature, missing)


def test_require_names_only_what_is_missing():
    require("a feature", ("json",))  # installed: nothing said
    with pytest.raises(MissingExtra) as e:
        require("a feature", ("json", "uavsim_no_such_module"))
    assert str(e.value) == line("a feature", ["uavsim_no_such_module"])
    assert isinstance(e.value, ImportError)  # code that falls back on ImportError keeps working
