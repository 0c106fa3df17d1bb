"""Which software and machine made an output: the ``provenance`` of manifests, reports and ``--version``.

The same on every call in one environment (no time, no host name, no path), so
that outputs stay byte-identical from run to run. The versions are read from
the installed distributions' metadata, without importing them; numpy's SIMD
features are those its dispatcher found and uses (after any
``NPY_DISABLE_CPU_FEATURES``).
"""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path

from uavsim.version import __version__

#: The distributions whose versions can change a result or an output file.
PACKAGES = ("numpy", "numba", "llvmlite", "scipy", "simpy", "pluggy", "pandas", "pyarrow", "dask", "distributed")
#: How long ``git`` may take to say the commit (it is skipped otherwise).
GIT_TIMEOUT_S = 5


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what the platform module knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "cpu model"):
                return " ".join(value.split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def numpy_simd() -> dict:
    """numpy's compiled-in baseline and the dispatched SIMD targets this CPU has (``found``) and lacks."""
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    return {"baseline": list(__cpu_baseline__),
            "found": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)],
            "not_found": [f for f in __cpu_dispatch__ if not __cpu_features__.get(f)]}


def git_commit(where: Path | None = None) -> dict | None:
    """``{"commit", "dirty"}`` of the checkout uavsim runs from, or None (an installed copy, or no git)."""
    here = Path(where or Path(__file__).resolve().parents[2])  # uavsim/io/provenance.py -> the checkout
    if not (here / ".git").exists():
        return None
    try:
        def git(*args: str) -> str:
            return subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True, check=True,
                                  timeout=GIT_TIMEOUT_S).stdout.strip()

        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty} if len(commit) == 40 else None


@functools.lru_cache(maxsize=1)
def provenance() -> dict:
    """The versions, CPU and checkout that produce this process's outputs (computed once)."""
    return {
        "uavsim": __version__,
        "git": git_commit(),
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
        "machine": platform.machine(),
        "cpu": cpu_model(),
        "numpy_simd": numpy_simd(),
    }


def differences(old: dict, new: dict) -> list[str]:
    """What differs between two provenances, as short ``what: old -> new`` phrases (empty if none)."""
    if not isinstance(old, dict):
        return ["no provenance recorded"]

    def flat(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            if isinstance(v, dict) and k != "git":
                out.update(flat(v, f"{prefix}{k}."))
            else:
                out[prefix + k] = v
        return out

    a, b = flat(old), flat(new)
    shown = []
    for key in [*b, *(k for k in a if k not in b)]:
        if a.get(key) != b.get(key):
            name = key.removeprefix("packages.")
            if key == "git":
                va, vb = (v["commit"][:12] + ("+dirty" if v["dirty"] else "") if isinstance(v, dict) and "commit" in v
                          else "none" for v in (a.get(key), b.get(key)))
            elif key.startswith("numpy_simd."):
                va, vb = (" ".join(v) or "none" if isinstance(v, list) else str(v) for v in (a.get(key), b.get(key)))
            else:
                va, vb = a.get(key), b.get(key)
            shown.append(f"{name} {va} -> {vb}")
    return shown


def describe(p: dict | None = None) -> list[str]:
    """Three lines for ``uavsim --version`` and report.md: uavsim and its checkout, the versions, the CPU."""
    p = p or provenance()
    git = p["git"]
    where = f" (git {git['commit']}{', with uncommitted changes' if git['dirty'] else ''})" if git else ""
    packages = ", ".join(f"{k} {v}" for k, v in p["packages"].items() if v)
    simd = p["numpy_simd"]
    return [f"uavsim {p['uavsim']}{where}",
            f"Python {p['python']}, {packages}",
            f"CPU {p['machine']} {p['cpu']}; numpy SIMD baseline {' '.join(simd['baseline'])}, "
            f"dispatched {' '.join(simd['found']) or 'none'} (not found: {' '.join(simd['not_found']) or 'none'})"]
