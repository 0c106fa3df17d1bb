"""The same bytes on every kind of x86-64 CPU, with and without AVX-512.

numpy's float64 ``log2`` and ``power`` are CPU-dispatched. With
AVX-512 (numpy's ``X86_V4``) they run SVML, elsewhere the C library's code;
the two differ in the last bit for some inputs. Mode 2 of ``part1.toml`` on
the golden schedule visits cells where they differ: with numpy's functions the
sums in ``episodes.csv`` come out one digit apart. uavsim takes both from
:mod:`uavsim.physics.transcendental` (correctly rounded, built from
``+ - * /`` only).

A test cannot switch AVX-512 on where the CPU has none, so the other CPU is
emulated two ways, on whatever machine runs the suite:

* every numpy function that has an AVX-512 variant is made one ulp off (up or
  down by a bit of its input): the golden digests must not move; and the same
  nudge does move them when the channel takes numpy's log2 and power instead,
  so the test fails if the channel goes back to numpy's;
* a subprocess with numpy's dispatch switched off (``NPY_DISABLE_CPU_FEATURES``,
  baseline code only) and numba compiling for a generic x86-64
  (``NUMBA_CPU_NAME=generic``) gives the golden digests too.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from numpy.lib.introspect import opt_func_info

from test_golden_scenarios import GOLDEN, MODES, ROOT, _name, digests

import uavsim.physics.channel as channel

#: The case whose bytes differed between an AVX-512 machine and an AVX2 one, and one where the maps are
#: bigger (64 x 64, 256 regions).
CASES = [("part1.toml", m) for m in MODES] + [("table-06-grid64-regions256.toml", 2)]
#: Exact operations (max, min, negation, argmax): the same result whatever code computes them.
EXACT = {"fmax", "fmin", "maximum", "minimum", "negative", "absolute", "sqrt", "floor", "ceil", "rint", "trunc",
         "argmax", "argmin"}


def dispatched_transcendentals() -> list[str]:
    """numpy's float64 functions that have an AVX-512 (X86_V4) implementation and can round differently."""
    names = []
    for name, sigs in opt_func_info(signature="float64").items():
        if name not in EXACT and any("X86_V4" in s["available"] and set(k) == {"d"} for k, s in sigs.items()):
            names.append(name)
    return sorted(names)


def one_ulp_off(f):
    """``f`` with every float64 result moved one ulp, up or down by bit 3 of the first input's pattern."""
    @functools.wraps(f)
    def g(*args, **kwargs):
        out = np.asarray(f(*args, **kwargs))
        if out.dtype != np.float64:
            return out
        bits = np.ascontiguousarray(np.broadcast_to(np.asarray(args[0], dtype=np.float64), out.shape)).view(np.uint64)
        return np.where((bits >> np.uint64(3)) & np.uint64(1), np.nextafter(out, np.inf), np.nextafter(out, -np.inf))
    return g


class OtherCPU(types.ModuleType):
    """numpy, with the functions named in ``nudged`` one ulp off."""

    def __init__(self, nudged: dict) -> None:
        super().__init__("numpy")
        self.__dict__.update(nudged)

    def __getattr__(self, name):
        return getattr(np, name)


@pytest.fixture
def other_cpu(monkeypatch):
    """numpy, as uavsim's code sees it, on a CPU whose transcendental functions round every result the other way.

    Every uavsim and plugin module's ``np`` (and any dispatched function it imported by name) is
    replaced; numpy itself is left alone (numba reads it to compile the kernels).
    """
    import uavsim  # noqa: F401  (load every module of the engine and the built-in plugins)

    names = dispatched_transcendentals()
    assert {"log2", "power", "exp", "log", "sin", "cos"} <= set(names)
    nudged = {name: one_ulp_off(getattr(np, name)) for name in names}
    proxy = OtherCPU(nudged)
    ufuncs = {id(getattr(np, name)): name for name in names}
    for modname, mod in list(sys.modules.items()):
        if mod is None or not modname.split(".")[0] in ("uavsim", "uavsim_plugins"):
            continue
        for attr, value in list(vars(mod).items()):
            if value is np:
                monkeypatch.setattr(mod, attr, proxy)
            elif id(value) in ufuncs:
                monkeypatch.setattr(mod, attr, nudged[ufuncs[id(value)]])
    return proxy


def golden(scenario: str, mode: int) -> dict:
    return json.loads(GOLDEN.read_text())[_name(scenario, mode)]


@pytest.mark.parametrize("scenario,mode", CASES)
def test_golden_bytes_with_numpy_rounding_the_other_way(other_cpu, scenario, mode):
    assert other_cpu.log2(8.0) != 3.0 and other_cpu.power(2.0, 2.0) != 4.0  # the nudge is on
    assert channel.np is other_cpu
    assert digests(scenario, mode) == golden(scenario, mode)


def test_the_nudge_moves_the_bytes_of_a_channel_on_numpys_log2_and_power(other_cpu, monkeypatch):
    # The channel on numpy's log2 and power (nudged, like another CPU's): the bytes move, so the test
    # above would fail if uavsim used them.
    monkeypatch.setattr(channel, "log2", lambda x: other_cpu.log2(np.asarray(x, dtype=float)))
    monkeypatch.setattr(channel, "power", lambda x, y: other_cpu.power(np.asarray(x, dtype=float), y))
    got = digests("part1.toml", 2)
    want = golden("part1.toml", 2)
    assert got["episodes.csv"] != want["episodes.csv"]
    # only the sums' last digits move: every discrete decision is the same
    assert got["allocations.csv"] == want["allocations.csv"] and got["events.csv"] == want["events.csv"]


EMULATE = """
import json, sys
from numpy.lib.introspect import opt_func_info
import numba
sys.path.insert(0, {tests!r})
from test_golden_scenarios import digests
info = opt_func_info(func_name="^(log2|power|add)$", signature="float64")
print(json.dumps({{"numpy": {{k: v[next(iter(v))]["current"] for k, v in info.items()}},
                  "numba_cpu": numba.config.CPU_NAME,
                  "digests": {{f"{{s}}/{{m}}": digests(s, m) for s, m in {cases!r}}}}}))
"""


@pytest.mark.slow
def test_golden_bytes_with_cpu_dispatch_off_and_generic_numba(tmp_path):
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX512_ICL AVX512_SPR", NUMBA_CPU_NAME="generic",
               NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    code = EMULATE.format(tests=str(Path(__file__).resolve().parents[1] / "golden"), cases=CASES)
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True,
                          timeout=1800)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(out["numpy"].values()) == {"baseline(X86_V2)"} and out["numba_cpu"] == "generic"
    assert out["digests"] == {f"{s}/{m}": golden(s, m) for s, m in CASES}
