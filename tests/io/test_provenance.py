"""Provenance: which versions, CPU and checkout made an output, in every manifest and --version."""

from __future__ import annotations

import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from conftest import run_main
import uavsim
from uavsim.io.provenance import PACKAGES, describe, differences, git_commit, provenance

SMALL = ["--runs", "2", "--episodes", "2", "--steps", "20", "--grid", "12", "--quiet"]
ROOT = Path(__file__).resolve().parents[2]


def test_the_fields_are_this_environments():
    p = provenance()
    assert p["python"] == platform.python_version() and p["machine"] == platform.machine()
    assert p["packages"]["numpy"] == np.__version__ == metadata.version("numpy")
    assert set(p["packages"]) == set(PACKAGES) and all(p["packages"][k] for k in ("numba", "llvmlite", "scipy"))
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    simd = p["numpy_simd"]
    assert sorted(simd["found"] + simd["not_found"]) == sorted(__cpu_dispatch__)
    assert all(__cpu_features__[f] for f in simd["found"]) and simd["baseline"]
    assert p["cpu"] and json.loads(json.dumps(p)) == p  # plain JSON, nothing of the moment (no time, no path)


def test_git_commit_of_a_checkout_and_none_elsewhere(tmp_path):
    if (ROOT / ".git").exists():
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
        if head.returncode == 0:
            assert git_commit(ROOT)["commit"] == head.stdout.strip()
            if Path(uavsim.__file__).resolve().parent.parent == ROOT:  # run from this checkout (editable install)
                assert git_commit()["commit"] == head.stdout.strip()  # found without being told where
    assert git_commit(tmp_path) is None  # not a checkout: no failure, no commit


def test_differences_name_what_changed():
    p = provenance()
    other = json.loads(json.dumps(p))
    other["packages"]["numba"] = "0.1.0"
    other["numpy_simd"]["found"] = []
    assert differences(p, p) == []
    assert differences(other, p) == [f"numba 0.1.0 -> {p['packages']['numba']}",
                                     f"numpy_simd.found none -> {' '.join(p['numpy_simd']['found']) or 'none'}"]
    assert differences(None, p) == ["no provenance recorded"]


@pytest.mark.slow
def test_version_and_every_manifest_carry_it(tmp_path):
    r = run_main("--version")
    assert r.returncode == 0 and r.stdout.splitlines() == describe()
    assert r.stdout.startswith("uavsim 0.1.0") and f"numpy {np.__version__}" in r.stdout and "numpy SIMD" in r.stdout
    for command in ("run", "compare"):
        first, second = tmp_path / f"{command}-1", tmp_path / f"{command}-2"
        for out in (first, second):
            assert run_main(command, *SMALL, "--out", out).returncode == 0
        a, b = (json.loads((out / "manifest.json").read_text()) for out in (first, second))
        assert a["provenance"] == provenance()
        # Two runs on one machine: the same manifest.
        assert a == b
