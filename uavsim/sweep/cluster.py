"""The Dask cluster a command runs its units on: a ``LocalCluster`` it starts, or a scheduler's address.

Dask does the scheduling and the retries: a worker lost in the middle of a
unit (killed, out of memory) has its unit re-run elsewhere by the scheduler,
up to ``distributed.scheduler.allowed-failures`` times (3 by default), after
which the unit's future fails with ``KilledWorker`` and the command stops with
:class:`ClusterError` (finished units are kept for ``--resume``). Nothing here
retries or schedules by itself.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import uuid

from uavsim.engine import interrupt
from uavsim.api import CMDLINE, Session, WorkerDied
from uavsim.plugin.params import ScenarioError, show
from uavsim.io.provenance import differences
from uavsim.sweep.work import environment, run_unit

#: The environment variable Dask itself reads for a scheduler's address.
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
CONNECT_S = 5  # seconds to reach a scheduler (and for its first worker): the error comes within 10 s
POLL_S = 0.1  # how often the command looks for finished units and for Ctrl-C / SIGTERM


class ClusterError(WorkerDied):
    """The cluster failed the command: the scheduler was lost, or a unit killed worker after worker."""


def scheduler_address(given: str | None) -> str | None:
    """``--scheduler``, else ``DASK_SCHEDULER_ADDRESS``, else None (a LocalCluster)."""
    return given or os.environ.get(SCHEDULER_ENV) or None


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:160]}" if text else type(exc).__name__


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None, plugins=()):
    """Yield a ``distributed.Client`` whose workers all run this uavsim and these plugins; close it after.

    Without ``scheduler``, a ``LocalCluster`` of ``workers`` (default: one per
    core) single-threaded worker processes, started here and stopped on exit.
    """
    from distributed import Client, LocalCluster

    # Dask logs its own view of a lost connection with tracebacks; the command says it in one line.
    loggers = [logging.getLogger(name) for name in ("distributed", "distributed.client", "distributed.core",
                                                    "distributed.comm")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        cluster = None
        if scheduler:
            where = scheduler
            probe(scheduler)
            try:
                client = Client(scheduler, timeout=f"{CONNECT_S}s", set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise ScenarioError(CMDLINE, "--scheduler", f"cannot reach the Dask scheduler {show(scheduler)} "
                                    f"within {CONNECT_S} s ({_reason(exc)})") from None
        else:
            where = "LocalCluster"
            # dashboard_address ":0": a free port (None would still bind the scheduler's HTTP server to 8787).
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster, set_as_default=False)
        try:
            _register_children(client, cluster)
            check_workers(client, where, list(plugins))
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=5)
            interrupt.children.clear()
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def probe(address: str) -> None:
    """Refuse, within :data:`CONNECT_S` seconds, an address that is malformed or where no scheduler answers.

    A plain connection first: a ``Client`` that fails to connect still waits
    10 s to close itself when it is collected.
    """
    import asyncio

    from distributed.comm import connect, parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(CMDLINE, "--scheduler", f"{show(address)} is not a scheduler address like "
                            f"tcp://HOST:PORT ({_reason(exc)})") from None

    async def handshake() -> None:
        comm = await connect(address, timeout=CONNECT_S)
        await comm.close()

    try:
        asyncio.run(handshake())
    except (OSError, TimeoutError) as exc:
        raise ScenarioError(CMDLINE, "--scheduler", f"cannot reach the Dask scheduler {show(address)} within "
                            f"{CONNECT_S} s ({_reason(exc)})") from None
    except Exception as exc:  # something answered, but not a Dask scheduler (its reply is garbage to Dask)
        raise ScenarioError(CMDLINE, "--scheduler", f"{show(address)} answered, but not as a Dask scheduler "
                            f"({type(exc).__name__})") from None


def _register_children(client, cluster) -> None:
    """A local cluster's processes end with this one, even on a forced exit (see uavsim.engine.interrupt)."""
    if cluster is None:
        return
    interrupt.children.update(client.run(os.getpid).values())


def check_workers(client, where: str, plugins: list[str]) -> dict:
    """Refuse a cluster whose workers run another uavsim, or other plugins, than this process (before any work)."""
    try:
        client.wait_for_workers(1, timeout=CONNECT_S)
    except (OSError, TimeoutError) as exc:
        raise ScenarioError(where, "workers", f"no worker joined within {CONNECT_S} s ({_reason(exc)}); start "
                            "`dask worker ADDRESS` on the machines that should work") from None
    mine = environment(plugins)
    everyone = sorted(client.run(environment, plugins).items())
    for addr, theirs in everyone:
        if theirs.get("uavsim") != mine["uavsim"]:
            raise ScenarioError(where, "workers", f"worker {addr} runs uavsim {theirs.get('uavsim')}, this "
                                f"process {mine['uavsim']}: install the same version on every worker")
        if "error" in theirs:
            raise ScenarioError(where, "workers", f"worker {addr} cannot load the plugins "
                                f"({', '.join(plugins) or 'the entry points'}): {theirs['error']}")
        if theirs["plugins"] != mine["plugins"]:
            names = sorted(set(theirs["plugins"]) ^ set(mine["plugins"])) or sorted(
                k for k in mine["plugins"] if theirs["plugins"].get(k) != mine["plugins"][k])
            raise ScenarioError(where, "workers", f"worker {addr} has other plugins than this process "
                                f"(differing: {', '.join(names)}): install the same plugins on every worker")
    warn_other_environments(mine, everyone)
    return client.nthreads()


def warn_other_environments(mine: dict, workers: list[tuple[str, dict]]) -> None:
    """One warning line if some workers run other dependency versions, or on other CPUs, than this process.

    Not refused: the results are the same for the same versions on any x86-64 CPU (see the README), but a
    different numpy or numba is worth knowing about."""
    other = [(addr, differences(theirs.get("provenance"), mine["provenance"])) for addr, theirs in workers]
    other = [(addr, d) for addr, d in other if d]
    if other:
        addr, d = other[0]
        more = f" (and {len(other) - 1} more worker{'s' if len(other) > 2 else ''})" if len(other) > 1 else ""
        print(f"uavsim: warning: worker {addr}{more} differs from this process: {'; '.join(d)} "
              "(worker -> this process)", file=sys.stderr)


def size(client) -> dict:
    """The cluster's workers and threads, for manifests."""
    nthreads = client.nthreads()
    return {"workers": len(nthreads), "threads": sum(nthreads.values())}


def task(sess: Session, unit, rows_only: bool = False) -> dict:
    """A unit as plain data for a worker (see :func:`uavsim.sweep.work.run_unit`)."""
    return {"plugins": list(sess.plugins), "source": sess.source, "scenario": unit.scenario, "label": unit.label,
            "runs": list(unit.runs), "rows_only": rows_only}


def run_tasks(client, tasks: list[dict], done) -> None:
    """Submit every task; call ``done(i, result)`` in this process as each finishes, in any order.

    Ctrl-C or SIGTERM (noted by :mod:`uavsim.engine.interrupt`) cancels the
    outstanding tasks and raises ``KeyboardInterrupt``.
    """
    from concurrent.futures import CancelledError

    from distributed import wait

    try:
        from distributed import KilledWorker
    except ImportError:  # older distributed
        from distributed.scheduler import KilledWorker

    token = uuid.uuid4().hex[:12]
    futures = {client.submit(run_unit, t, key=f"uavsim-unit-{token}-{i}", pure=False): i
               for i, t in enumerate(tasks)}
    pending = set(futures)
    try:
        while pending:
            try:
                with client.as_current():  # wait() asks for the current client; ours is not the default
                    finished, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
                results = [(futures[f], f.result()) for f in finished]
            except TimeoutError:
                finished, results = (), []
            except KilledWorker as exc:
                i = futures[next(f for f in finished if f.status == "error")]
                raise ClusterError(f"the unit of mode {tasks[i]['label']}, runs {tasks[i]['runs']} ended every "
                                   f"worker that ran it ({_reason(exc)}: out of memory?)") from None
            except (CancelledError, OSError) as exc:  # the scheduler went away: Dask cancels every future
                if interrupt.requested():
                    raise KeyboardInterrupt from None
                raise ClusterError(f"lost the Dask scheduler {client.scheduler.address} ({len(pending)} units were "
                                   f"not finished; {type(exc).__name__})") from None
            for f in finished:
                f.release()
            for i, result in results:
                done(i, result)
            interrupt.check()
    finally:
        if pending:
            with contextlib.suppress(Exception):
                client.cancel(list(pending), force=True)


def executor(client, sess: Session):
    """``run`` and ``compare`` on a cluster: the ``executor`` argument of :func:`uavsim.api.simulate`."""

    def execute(units, progress, finish) -> None:
        def done(i: int, result) -> None:
            payload, _ = result
            finish(units[i], payload)
            progress(len(units[i].runs) * units[i].scenario["episodes"])

        run_tasks(client, [task(sess, u) for u in units], done)

    return execute


def run_on(scheduler: str):
    """``run_into``'s ``cluster`` for the Dask scheduler at ``scheduler``: connect, yield ``(workers, executor)``."""

    @contextlib.contextmanager
    def cluster(sess: Session):
        with connect(scheduler, plugins=sess.plugins) as client:
            yield size(client)["workers"], executor(client, sess)

    return cluster
