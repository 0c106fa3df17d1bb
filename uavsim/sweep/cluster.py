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
import time
import uuid
from dataclasses import dataclass

from uavsim.engine import interrupt
from uavsim.api import CMDLINE, Session, WorkerDied
from uavsim.plugin.errors import ScenarioError, show
from uavsim.io.provenance import differences
from uavsim.sweep.work import environment, run_unit

#: The environment variable Dask itself reads for a scheduler's address.
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
ENVIRONMENT = "<environment>"  # how messages name a value that came from an environment variable
CONNECT_S = 5  # seconds to reach a scheduler, handshake included (and for its first worker): the error comes within 10 s
POLL_S = 0.1  # how often the command looks for finished units and for Ctrl-C / SIGTERM
#: Seconds any one call to the cluster may take that is not a unit's simulation: the local client's connection, the
#: checks run on every worker (its pid, its uavsim and plugins, whose import may be slow on a loaded host), the
#: workers' sizes, and fetching a finished unit's rows. Dask's own per-call timeouts carry it (``Client(timeout=)``,
#: ``callback_timeout``, ``Future.result(timeout=)``); without one a worker that hangs in a check (a plugin that blocks
#: on import there) holds the command until the scheduler drops the worker, 5 minutes later, or for ever.
#: Dask's configuration sets it: ``uavsim.call-timeout`` (``DASK_UAVSIM__CALL_TIMEOUT=120``).
CALL_S = 60
CALL_KEY = "uavsim.call-timeout"
DEADLINE = f"the deadline is Dask's configuration {CALL_KEY}"  # the end of every message of a missed deadline
LOOPBACK = "127.0.0.1"
#: The LocalCluster's HTTP servers (the scheduler's and each worker's) serve nothing, and the scheduler has no
#: dashboard: Dask's pages (/info/logs, /info/call-stacks, /eventstream, /metrics, /proxy, the Bokeh dashboard)
#: answer anyone who can connect, without a certificate. Dask starts the servers all the same (on loopback here).
NO_HTTP_ROUTES = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}


class ClusterError(WorkerDied):
    """The cluster failed the command: the scheduler was lost, or a unit killed worker after worker."""


@dataclass(frozen=True)
class Scheduler:
    """A scheduler's address, where it was given (for messages), and the TLS files of ``--tls-*`` (None: Dask's config)."""

    address: str
    source: str = CMDLINE
    key: str = "--scheduler"
    tls: tuple = (None, None, None)  # (ca_file, cert, key)

    def error(self, reason: str) -> ScenarioError:
        return ScenarioError(self.source, self.key, reason)


def scheduler_address(given: str | None, tls=(None, None, None), environment: bool = True) -> Scheduler | None:
    """``--scheduler``, else ``DASK_SCHEDULER_ADDRESS`` (if ``environment``), else None (a LocalCluster).

    ``tls``: the ``--tls-ca-file``, ``--tls-cert`` and ``--tls-key`` files (None: Dask's configuration).
    """
    if given:
        return Scheduler(given, tls=tuple(tls))
    if environment and os.environ.get(SCHEDULER_ENV):
        return Scheduler(os.environ[SCHEDULER_ENV], ENVIRONMENT, SCHEDULER_ENV, tuple(tls))
    if any(tls):
        raise ScenarioError(CMDLINE, "--tls-ca-file" if tls[0] else "--tls-cert" if tls[1] else "--tls-key",
                            "is for a tls:// --scheduler; the LocalCluster makes its own credentials")
    return None


def as_scheduler(scheduler) -> Scheduler | None:
    if scheduler is None or isinstance(scheduler, Scheduler):
        return scheduler
    return Scheduler(str(scheduler), "<python>", "scheduler")


#: Units of a duration Dask's own parser (``dask.utils.parse_timedelta``) does not know, as it names them: the
#: docs write ``"2 min"``, Dask's YAML files ``"2 minutes"`` or ``"2m"``; all three are taken.
_UNIT_ALIASES = {"min": "minutes", "mins": "minutes", "sec": "seconds", "secs": "seconds", "hr": "hours",
                 "hrs": "hours"}


def parse_duration(value) -> float | None:
    """Seconds of a duration as Dask's configuration gives it, or None when it is none: a number of seconds, a
    ``datetime.timedelta``, or a string Dask's ``parse_timedelta`` reads (``"90"``, ``"90s"``, ``"1.5 h"``,
    ``"500ms"``, ``"2 minutes"``, ``"2m"``), and also ``"2 min"``, ``"30 sec"``, ``"1 hr"``."""
    import datetime
    import re

    from dask.utils import parse_timedelta

    if isinstance(value, bool) or not isinstance(value, (int, float, str, datetime.timedelta)):
        return None
    if isinstance(value, str):
        m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([A-Za-z]+)\s*", value)
        if m and m.group(2).lower() in _UNIT_ALIASES:
            value = f"{m.group(1)} {_UNIT_ALIASES[m.group(2).lower()]}"
    try:
        seconds = parse_timedelta(value, "s")
    except (TypeError, ValueError, KeyError, IndexError, OverflowError):  # IndexError: an empty string
        return None
    return float(seconds) if isinstance(seconds, (int, float)) else None


def call_timeout() -> float:
    """:data:`CALL_S`, or Dask's configuration ``uavsim.call-timeout`` (see :func:`parse_duration`)."""
    dask = import_dask()
    value = dask.config.get(CALL_KEY, CALL_S)
    seconds = parse_duration(value)
    if seconds is None or not 0 < seconds < 10**6:
        raise ScenarioError(ENVIRONMENT, CALL_KEY, f"must be a duration in seconds, more than 0 and less than "
                            f"1,000,000 (a number, or with a unit: 90s, 2 min, 1.5 h), in Dask's configuration or "
                            f"DASK_UAVSIM__CALL_TIMEOUT; got {show(value)}")
    return seconds


def import_dask():
    """``import dask``, which reads Dask's YAML configuration (``~/.config/dask``, ``DASK_CONFIG``): a file that is
    not YAML is one line naming it (:func:`dask_config_error`), not Dask's traceback."""
    try:
        import dask
    except ValueError as exc:
        bad = dask_config_error(exc)
        if bad is None:
            raise
        raise bad from None
    return dask


def dask_config_error(exc: ValueError) -> ScenarioError | None:
    """The one line for Dask's refusal of a configuration file on import (``FILE: not a valid Dask configuration
    file (YAML): line L, column C: what``), or None for any other error."""
    import re

    m = re.match(r"A dask config file at '(.*)' is malformed", str(exc))
    if m is None:
        return None
    cause = exc.__cause__ or exc.__context__
    mark = getattr(cause, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    lines = str(cause).strip().splitlines() if cause is not None else []
    what = getattr(cause, "problem", None) or (lines[0] if lines else "malformed")
    return ScenarioError(m.group(1), "", f"not a valid Dask configuration file (YAML): {where}{what}")


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:160]}" if text else type(exc).__name__


def local_security():
    """Dask's TLS with credentials made for this cluster alone (in memory, never on disk), required both ways.

    Every process of the cluster and its client hold the same self-signed
    certificate and key; a connection without them (another user's process,
    a plain ``tcp://`` client) fails its TLS handshake before any message.
    """
    from distributed.security import Security

    try:
        return Security.temporary()
    except ImportError:
        raise ScenarioError("LocalCluster", "security", "needs the package cryptography for its TLS credentials "
                            "(pip install cryptography)") from None


def scheduler_security(sched: Scheduler):
    """The client's side of a ``tls://`` scheduler: ``--tls-*`` files, else Dask's configuration
    (``distributed.comm.tls.ca-file``, ``.client.cert``, ``.client.key``); None for ``tcp://``."""
    from distributed.security import Security

    ca, cert, key = sched.tls
    if not sched.address.startswith("tls://"):
        if any(sched.tls):
            raise ScenarioError(CMDLINE, "--tls-ca-file" if ca else "--tls-cert" if cert else "--tls-key",
                                f"is for a tls:// scheduler, not {show(sched.address)}")
        return None
    for opt, path in (("--tls-ca-file", ca), ("--tls-cert", cert), ("--tls-key", key)):
        if path is not None and not os.path.isfile(path):
            raise ScenarioError(CMDLINE, opt, f"{show(path, 300)}: no such file")
    given = {k: v for k, v in (("tls_ca_file", ca), ("tls_client_cert", cert), ("tls_client_key", key)) if v}
    sec = Security(require_encryption=True, **given)
    if not (sec.tls_ca_file and sec.tls_client_cert):
        raise sched.error(f"{show(sched.address)} needs TLS credentials: give --tls-ca-file and --tls-cert (and "
                          "--tls-key unless the certificate holds it), or set Dask's distributed.comm.tls.ca-file, "
                          "distributed.comm.tls.client.cert and distributed.comm.tls.client.key")
    _no_pass_phrase(sec.tls_client_cert, sec.tls_client_key, given)
    try:
        sec.get_connection_args("client")
    except (OSError, ValueError) as exc:  # ssl.SSLError is an OSError: a file that holds no certificate or key
        raise sched.error(f"cannot use the TLS credentials for {show(sched.address)} ({_reason(exc)})") from None
    return sec


class _PassPhrase(Exception):
    """OpenSSL asked for the pass phrase of an encrypted key."""


def _no_pass_phrase(cert: str, key: str | None, given: dict) -> None:
    """Refuse an encrypted private key before Dask loads it: without a password OpenSSL would ask for its pass
    phrase on the terminal (``Enter PEM pass phrase:``) and wait there, in a command that may run unattended.

    The key is loaded here with a password callback that raises instead, so OpenSSL never prompts; any other
    fault of the files is left to Dask's own loading, which says what it is."""
    import ssl

    def ask():
        raise _PassPhrase

    try:
        ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT).load_cert_chain(cert, key, password=ask)
    except _PassPhrase:
        path = key or cert
        source, opt = (CMDLINE, "--tls-key" if key else "--tls-cert") if path in given.values() else \
            ("<Dask configuration>", f"distributed.comm.tls.client.{'key' if key else 'cert'}")
        raise ScenarioError(source, opt, f"{show(path, 300)}: the private key is encrypted (it needs a pass phrase); "
                            "uavsim never asks for one: give the key unencrypted, readable by you alone (e.g. "
                            "openssl pkey -in KEY -out PLAIN.key; chmod 600 PLAIN.key)") from None
    except (OSError, ValueError):
        pass


@contextlib.contextmanager
def connect(scheduler=None, workers: int | None = None, plugins=()):
    """Yield a ``distributed.Client`` whose workers all run this uavsim and these plugins; close it after.

    ``scheduler``: a :class:`Scheduler` (or an address). Without it, a
    ``LocalCluster`` of ``workers`` (default: one per core) single-threaded
    worker processes, started here and stopped on exit: TLS with credentials
    of its own (:func:`local_security`), every listener on the loopback
    interface, HTTP servers that serve nothing.
    """
    dask = import_dask()
    from distributed import Client, LocalCluster

    sched = as_scheduler(scheduler)
    limit = call_timeout()  # a bad deadline is refused before anything starts
    # Dask logs its own view of a lost connection with tracebacks; the command says it in one line.
    loggers = [logging.getLogger(name) for name in ("distributed", "distributed.client", "distributed.core",
                                                    "distributed.comm")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        cluster = None
        if sched:
            where = sched.address
            security = scheduler_security(sched)
            deadline = time.monotonic() + CONNECT_S
            probe(sched, security, deadline)
            try:
                client = Client(sched.address, timeout=max(0.5, deadline - time.monotonic()), security=security,
                                set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise sched.error(f"cannot reach the Dask scheduler {show(sched.address)} within {CONNECT_S} s "
                                  f"({_reason(exc)})") from None
        else:
            where = "LocalCluster"
            _quiet_resource_tracker()
            # silence_logs: a worker whose scheduler closes under its heartbeat logs an ERROR with a traceback; the
            # command says in one line what went wrong. The workers' processes get NO_HTTP_ROUTES from their nanny.
            with dask.config.set(NO_HTTP_ROUTES):
                cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                       host=LOOPBACK, protocol="tls://", security=local_security(),
                                       dashboard_address=f"{LOOPBACK}:0", scheduler_kwargs={"dashboard": False},
                                       silence_logs=logging.CRITICAL)
            try:
                client = Client(cluster, set_as_default=False, timeout=limit)
            except (OSError, TimeoutError) as exc:  # the deadline is shorter than this host needs to connect
                with contextlib.suppress(Exception):
                    cluster.close(timeout=5)
                raise ScenarioError(where, "workers", f"this process could not connect to its LocalCluster within "
                                    f"{limit:g} s ({_reason(exc)}); {DEADLINE}") from None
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


#: The warning filter multiprocessing's resource tracker starts with (see :func:`_quiet_resource_tracker`).
TRACKER_FILTER = "ignore::UserWarning:multiprocessing.resource_tracker"


def _quiet_resource_tracker() -> None:
    """An interrupt SIGKILLs the workers (:func:`uavsim.engine.interrupt.end_children`), so the semaphores they
    held are left to multiprocessing's resource tracker, which frees them and warns of each "leak" on the
    command's stderr, after the command's one line. The tracker takes this process's ``-W`` options when it
    starts: the filter keeps it quiet and changes nothing else (it still frees them)."""
    if TRACKER_FILTER not in sys.warnoptions:
        sys.warnoptions.append(TRACKER_FILTER)


def _accepts(location: str) -> bool:
    """Whether something accepts a TCP connection at ``HOST:PORT`` now (one attempt of at most 2 s)."""
    import socket

    from distributed.comm.addressing import parse_host_port

    try:
        with socket.create_connection(parse_host_port(location), timeout=2):
            return True
    except OSError:
        return False


def probe(sched, security=None, deadline: float | None = None) -> None:
    """Refuse, within :data:`CONNECT_S` seconds in all, an address that is malformed or where no scheduler answers.

    A plain connection and Dask's handshake, under one deadline: a peer that
    accepts and then says nothing (a silent listener, an HTTP server waiting
    for a request line) would otherwise hold the handshake for ever. And a
    ``Client`` that fails to connect still waits 10 s to close itself.
    """
    import asyncio

    from distributed.comm import connect, parse_address
    from distributed.comm.addressing import parse_host_port

    sched = as_scheduler(sched)
    address = sched.address
    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
        else:
            raise ValueError(f"unknown protocol {scheme!r}")
    except (ValueError, TypeError) as exc:
        raise sched.error(f"{show(address)} is not a scheduler address like tcp://HOST:PORT or tls://HOST:PORT "
                          f"({_reason(exc)})") from None
    deadline = deadline if deadline is not None else time.monotonic() + CONNECT_S
    args = security.get_connection_args("client") if security is not None else {}

    async def handshake() -> None:
        # Dask's connect retries a refused connection until its timeout, then raises OSError; it ends half a second
        # before the deadline below, so that a refused port is "cannot reach" on any load, never a race with
        # the deadline (which is for a peer that accepts and then says nothing: Dask's handshake has no timeout).
        comm = await connect(address, timeout=max(0.1, deadline - time.monotonic() - 0.5), **args)
        await comm.close()

    async def bounded() -> None:
        await asyncio.wait_for(handshake(), max(0.1, deadline - time.monotonic()))

    try:
        try:
            asyncio.run(bounded())
        except OSError as exc:  # Dask's connect gave up: every attempt timed out (a TLS handshake that never ends),
            if isinstance(exc.__cause__, TimeoutError):  # or was refused (nobody listens)
                raise TimeoutError from None
            raise
    except TimeoutError:
        # On a loaded host a refused port can also end in a timeout (Dask's last attempt, or the deadline itself):
        # one plain connection tells a peer that says nothing from one where nothing listens.
        if not _accepts(location):
            raise sched.error(f"cannot reach the Dask scheduler {show(address)} within {CONNECT_S} s (nothing "
                              "accepts connections there)") from None
        raise sched.error(f"{show(address)} did not answer as a Dask scheduler within {CONNECT_S} s (it accepts "
                          "connections, but says nothing)") from None
    except OSError as exc:
        raise sched.error(f"cannot reach the Dask scheduler {show(address)} within {CONNECT_S} s "
                          f"({_reason(exc)})") from None
    except Exception as exc:  # something answered, but not a Dask scheduler (its reply is garbage to Dask)
        raise sched.error(f"{show(address)} answered, but not as a Dask scheduler ({type(exc).__name__})") from None


def _register_children(client, cluster) -> None:
    """A local cluster's processes end with this one, even on a forced exit (see uavsim.engine.interrupt)."""
    if cluster is None:
        return
    interrupt.children.update(call_workers(client, "LocalCluster", "its process id", os.getpid).values())


def call_workers(client, where: str, what: str, function, *args) -> dict:
    """``client.run(function, *args)`` on every worker, under :func:`call_timeout`: one line if any worker is silent."""
    limit = call_timeout()
    try:
        return client.run(function, *args, callback_timeout=limit)
    except TimeoutError:
        try:
            of = f" (of {len(client.nthreads(callback_timeout=limit))})"
        except (TimeoutError, OSError):  # the scheduler too is slower than the deadline
            of = ""
        raise ScenarioError(where, "workers", f"a worker{of} did not answer within {limit:g} s when asked for "
                            f"{what} (a plugin that blocks on import there? a worker too loaded?); {DEADLINE}") \
            from None


def nthreads(client, where: str = "the cluster") -> dict:
    """The workers' thread counts, asked of the scheduler within :func:`call_timeout`."""
    limit = call_timeout()
    try:
        return client.nthreads(callback_timeout=limit)
    except (TimeoutError, OSError) as exc:
        raise ScenarioError(where, "workers", f"the scheduler did not say its workers' sizes within {limit:g} s "
                            f"({_reason(exc)}); {DEADLINE}") from None


def check_workers(client, where: str, plugins: list[str]) -> dict:
    """Refuse a cluster whose workers run another uavsim, or other plugins, than this process (before any work)."""
    try:
        client.wait_for_workers(1, timeout=CONNECT_S)
    except (OSError, TimeoutError) as exc:
        raise ScenarioError(where, "workers", f"no worker joined within {CONNECT_S} s ({_reason(exc)}); start "
                            "`dask worker ADDRESS` on the machines that should work") from None
    mine = environment(plugins)
    everyone = sorted(call_workers(client, where, "its uavsim version and plugins", environment, plugins).items())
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
    return nthreads(client, where)


def warn_other_environments(mine: dict, workers: list[tuple[str, dict]]) -> None:
    """One warning line if some workers run other dependency versions, or on other CPUs, than this process.

    Not refused: the results are the same for the same versions on any x86-64 CPU (docs/guide/reproducibility.md), but a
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
    threads = nthreads(client)
    return {"workers": len(threads), "threads": sum(threads.values())}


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

    limit = call_timeout()
    token = uuid.uuid4().hex[:12]
    futures = {client.submit(run_unit, t, key=f"uavsim-unit-{token}-{i}", pure=False): i
               for i, t in enumerate(tasks)}
    pending = set(futures)
    try:
        while pending:
            try:
                try:
                    with client.as_current():  # wait() asks for the current client; ours is not the default
                        finished, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:  # no unit finished in this poll
                    finished = ()
                results = [(futures[f], _result(f, limit)) for f in finished]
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


def _result(future, limit: float):
    """A finished unit's result, fetched from its worker within ``limit`` seconds."""
    try:
        return future.result(timeout=limit)
    except TimeoutError:
        raise ClusterError(f"the rows of a finished unit did not arrive from its worker within {limit:g} s (the "
                           f"deadline is Dask's configuration {CALL_KEY})") from None


def executor(client, sess: Session):
    """``run`` and ``compare`` on a cluster: the ``executor`` argument of :func:`uavsim.api.simulate`."""

    def execute(units, progress, finish) -> None:
        def done(i: int, result) -> None:
            payload, _ = result
            finish(units[i], payload)
            progress(len(units[i].runs) * units[i].scenario.episodes)

        run_tasks(client, [task(sess, u) for u in units], done)

    return execute


def run_on(scheduler: str):
    """``run_into``'s ``cluster`` for the Dask scheduler at ``scheduler``: connect, yield ``(workers, executor)``."""

    @contextlib.contextmanager
    def cluster(sess: Session):
        with connect(scheduler, plugins=sess.plugins) as client:
            yield size(client)["workers"], executor(client, sess)

    return cluster
