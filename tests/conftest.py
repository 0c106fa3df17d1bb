import contextlib
import io
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
EXAMPLES = HERE / "example_plugins"
sys.path.insert(0, str(EXAMPLES))
# The tests sit in folders named for the package or suite they test (tests/engine, tests/golden, ...). A few
# share helpers across folders by module name (``from test_faults import one_line``); with every folder on
# sys.path from the start, such an import does not depend on the order in which pytest collects the folders.
SUITES = sorted(d for d in HERE.iterdir() if d.is_dir() and any(d.glob("test_*.py")))
sys.path[1:1] = [str(d) for d in SUITES]

SMALL = {"runs": 2, "episodes": 3, "steps": 40, "world": {"grid": 12, "regions": 9}}

#: Whether this session is the developers' fast loop (``-m "not slow"``): see :func:`examples`.
FAST = False


def pytest_configure(config):
    global FAST
    FAST = "not slow" in (config.getoption("markexpr") or "")


def examples(n: int) -> int:
    """Hypothesis examples for a property: ``n`` in the full suite, a tenth (at least 10) in the fast loop.

    Test modules are imported after ``pytest_configure``, so ``@settings(max_examples=examples(n))``
    sees the session's choice. The full suite (the README's test command ``pytest``, and CI) always runs all ``n``.
    """
    return n if not FAST else max(10, n // 10)


def run_cli(*args, cwd=None, env_extra=None):
    """Run the installed ``uavsim`` console script in a subprocess."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(EXAMPLES), env.get("PYTHONPATH", "")])
    env.update(env_extra or {})
    script = Path(sys.executable).parent / "uavsim"
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "uavsim.cli"]
    return subprocess.run([*cmd, *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def start_scheduler(where: Path, *args: str, **popen) -> tuple[subprocess.Popen, str]:
    """``dask scheduler --host 127.0.0.1 --port 0 --scheduler-file WHERE ARGS``; returns the process and its address.

    The scheduler picks its own port (a port chosen here could be taken before it binds) and writes where it
    listens to ``where``: this waits for that file or the scheduler's end, never against the host's speed."""
    import json
    import time

    proc = subprocess.Popen([str(Path(sys.executable).parent / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                             "0", "--scheduler-file", str(where), *args], **popen)
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"dask scheduler exited with {proc.returncode} before it listened")
        try:
            return proc, json.loads(where.read_text())["address"]
        except (OSError, ValueError, KeyError):  # not written yet, or half written
            time.sleep(0.1)


def run_main(*args) -> subprocess.CompletedProcess:
    """``uavsim ARGS`` through :func:`uavsim.cli.main`, the console script's entry, in this process.

    For the faults that need no process of their own (a file, a folder, a manifest), this saves
    the interpreter's start-up per case; the signal handlers are put back afterwards.
    """
    from uavsim.cli import main

    err, out = io.StringIO(), io.StringIO()
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:
                code = exc.code
    finally:
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def run_on_terminal(*args) -> tuple[int, bytes]:
    """Run ``uavsim`` with stderr on a pseudo-terminal 100 columns wide; return its exit code and what it drew."""
    import fcntl
    import struct
    import termios

    master, slave = os.openpty()
    # A fresh pty has no width, and tqdm would draw a bar of width 0.
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    script = Path(sys.executable).parent / "uavsim"
    proc = subprocess.run([str(script), *map(str, args)], stderr=slave, stdout=subprocess.PIPE, timeout=300)
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    return proc.returncode, seen


@pytest.fixture
def small():
    import copy

    return copy.deepcopy(SMALL)


@pytest.fixture(scope="session")
def quick(tmp_path_factory):
    """One real ``uavsim reproduce --scale quick --topologies 3`` for the whole session (test_reproduce,
    test_sensitivity)."""
    out = tmp_path_factory.mktemp("reproduce")
    r = run_cli("reproduce", "--scale", "quick", "--topologies", "3", "--out", out)
    assert r.returncode == 0, r.stderr
    return out, r


#: Modules whose tests share an expensive module- or session-scoped fixture (a Dask cluster, the
#: session's `uavsim reproduce --scale quick`, reference runs): under pytest-xdist's
#: ``--dist loadgroup`` each group runs on one worker, so the fixture is built once.
XDIST_GROUPS = {"test_reproduce": "reproduce-quick", "test_sensitivity": "reproduce-quick",
                "test_sweep": "sweep", "test_sweep_remote": "sweep-remote", "test_faults": "faults",
                "test_pictures": "pictures", "test_controller": "controller", "test_energy": "energy",
                "test_primary_region": "primary-region", "test_validation": "validation",
                # the fuzzers' "reaches both outcomes" checks read what the fuzz tests saw in this process
                "test_fuzz": "fuzz"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        group = XDIST_GROUPS.get(item.path.stem)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))

