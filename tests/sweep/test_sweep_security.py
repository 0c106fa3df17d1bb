"""A sweep only its user can reach: the default LocalCluster, and a ``tls://`` scheduler.

Real Dask processes only: the LocalCluster that ``uavsim sweep`` starts
(:func:`uavsim.sweep.cluster.connect`), and ``dask scheduler`` / ``dask worker``
subprocesses on 127.0.0.1 with certificates of their own. The other user is a
subprocess that imports distributed and then drops to uid ``nobody`` (CI runs
as root; the interpreter lives below root's home, which ``nobody`` could not
even execute, so the process changes uid after its imports rather than in
``preexec_fn``). As any other user it has no access to the cluster's
credentials, which exist only in the memory of the command's processes.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import psutil
import pyarrow.parquet as pq
import pytest

from conftest import run_cli, start_scheduler
from uavsim.sweep.cluster import connect

BIN = Path(sys.executable).parent
TINY = ["--sweep", "seed=1,2", "--runs", "1", "--episodes", "1", "--steps", "5"]
NOBODY = 65534

# What another local user tries: a plain Client, a TLS client with a certificate of its own, and a TLS
# client with no certificate; each would run a function on a worker that writes a marker file.
ATTACK = r"""
import json, os, sys
from distributed import Client
from distributed.security import Security

host_port, marker, uid = sys.argv[1], sys.argv[2], int(sys.argv[3])
own = Security.temporary()  # made before dropping privileges (it needs nothing of the cluster's)
if uid >= 0:
    os.setgroups([])
    os.setgid(uid)
    os.setuid(uid)
out = {"uid": os.getuid()}

def plant():
    with open(marker, "w") as f:
        f.write(str(os.getuid()))
    return os.getuid()

for name, address, security in (("tcp", "tcp://" + host_port, None), ("tls-own-certificate", "tls://" + host_port, own),
                                ("tls-no-certificate", "tls://" + host_port, Security(require_encryption=False))):
    try:
        with Client(address, timeout=2, security=security, set_as_default=False) as c:
            out[name] = "ran as uid %s" % list(c.run(plant).values())
    except Exception as exc:
        out[name] = "refused: " + type(exc).__name__
print(json.dumps(out))
"""


def _attack(address: str, marker: Path) -> dict:
    host_port = address.split("://", 1)[1]
    uid = NOBODY if os.geteuid() == 0 else -1  # not root: the same uid, still without the credentials
    p = subprocess.run([sys.executable, "-c", ATTACK, host_port, str(marker), str(uid)], capture_output=True,
                       text=True, timeout=300, cwd="/")
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _cluster_pids() -> set[int]:
    me = psutil.Process()
    return {me.pid, *(c.pid for c in me.children(recursive=True))}


def _listening(pids: set[int]) -> list:
    return [c for c in psutil.net_connections("inet") if c.status == psutil.CONN_LISTEN and c.pid in pids]


@pytest.mark.slow
def test_another_user_cannot_run_code_on_the_local_cluster(tmp_path):
    marker = tmp_path / "planted"
    with connect(None, 1) as client:
        address = client.scheduler.address
        assert address.startswith("tls://127.0.0.1:")
        seen = _attack(address, marker)
        assert client.run(os.getpid)  # the cluster still works for its own client
    if os.geteuid() == 0:
        assert seen["uid"] == NOBODY
    for name in ("tcp", "tls-own-certificate", "tls-no-certificate"):
        assert seen[name].startswith("refused: "), seen
    assert not marker.exists()


@pytest.mark.slow
def test_every_listener_of_the_local_cluster_is_on_loopback_and_http_serves_nothing():
    with connect(None, 2) as client:
        pids = _cluster_pids()
        listeners = _listening(pids)
        info = client.scheduler_info()
        http = info["services"]["dashboard"]
        pages = {}
        for path in ("/health", "/metrics", "/info/main/workers.html", "/info/logs", "/info/call-stacks",
                     "/eventstream", "/proxy/8786/127.0.0.1/status", "/statics/"):
            try:
                pages[path] = urllib.request.urlopen(f"http://127.0.0.1:{http}{path}", timeout=10).status
            except urllib.error.HTTPError as exc:
                pages[path] = exc.code
        with urllib.request.urlopen(f"http://127.0.0.1:{http}/sitemap.json", timeout=10) as r:
            sitemap = json.load(r)["paths"]
    # the scheduler, its HTTP server, and per worker: its nanny, the worker, the worker's HTTP server
    assert len(listeners) >= 2 + 3 * 2, listeners
    assert {c.laddr.ip for c in listeners} == {"127.0.0.1"}, listeners
    assert http in {c.laddr.port for c in listeners}
    assert set(pages.values()) == {404}, pages
    assert sitemap == ["/sitemap.json"]  # the list of what it serves: nothing else


# -- a tls:// scheduler ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """``dask scheduler`` and one ``dask worker`` with TLS required both ways; yields (address, ca, cert, key).

    The scheduler says where it listens (:func:`conftest.start_scheduler`), then the wait is for the worker."""
    from distributed import Client
    from distributed.security import Security

    d = tmp_path_factory.mktemp("tls")
    sec = Security.temporary()
    ca, cert, key = d / "ca.pem", d / "cert.pem", d / "key.pem"
    ca.write_text(sec.tls_ca_file)
    cert.write_text(sec.tls_scheduler_cert)
    key.write_text(sec.tls_scheduler_key)
    os.chmod(key, 0o600)
    tls = ["--tls-ca-file", str(ca), "--tls-cert", str(cert), "--tls-key", str(key)]
    where = d / "scheduler.json"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DASK_SCHEDULER_ADDRESS")}
    common = dict(env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, cwd="/")
    procs = []
    try:
        scheduler, address = start_scheduler(where, "--protocol", "tls", "--dashboard-address", "127.0.0.1:0", *tls,
                                             **common)
        procs.append(scheduler)
        assert address.startswith("tls://127.0.0.1:"), address
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                       "--dashboard-address", "127.0.0.1:0", *tls], **common))
        mine = Security(tls_ca_file=str(ca), tls_client_cert=str(cert), tls_client_key=str(key),
                        require_encryption=True)
        with Client(address, timeout="60s", security=mine, set_as_default=False) as c:
            c.wait_for_workers(1, timeout=600)  # its start, however loaded the host
        yield address, ca, cert, key
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def _encrypted_credentials(d: Path) -> tuple[Path, Path, Path]:
    """A self-signed certificate, its key encrypted with a pass phrase, and both in one file."""
    import datetime

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "uavsim-test")])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(1).not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
            .sign(key, hashes.SHA256()))
    pem_cert = cert.public_bytes(serialization.Encoding.PEM)
    pem_key = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.BestAvailableEncryption(b"secret"))
    paths = d / "cert.pem", d / "key.pem", d / "both.pem"
    for path, data in zip(paths, (pem_cert, pem_key, pem_cert + pem_key)):
        path.write_bytes(data)
        os.chmod(path, 0o600)
    return paths


def _on_a_terminal(args: list[str]) -> tuple[int, str]:
    """``uavsim ARGS`` with a pseudo-terminal as its controlling terminal, stdin, stdout and stderr (where OpenSSL
    would ask for a pass phrase); its exit code and everything it wrote. A command still silent after 120 s, as
    one waiting for an answer is, is killed and the test fails."""
    import pty
    import select

    pid, fd = pty.fork()
    if pid == 0:  # the child: exec at once
        try:
            os.execv(str(BIN / "uavsim"), [str(BIN / "uavsim"), *args])
        finally:
            os._exit(127)
    out = b""
    try:
        while True:
            ready, _, _ = select.select([fd], [], [], 120)
            if not ready:
                os.kill(pid, signal.SIGKILL)
                raise AssertionError(f"the command waits on its terminal, having written {out!r}")
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(fd)
    return os.waitstatus_to_exitcode(status), out.decode().replace("\r\n", "\n")


@pytest.mark.slow
def test_an_encrypted_tls_key_is_one_line_and_never_asks_for_its_pass_phrase(tmp_path):
    """On a terminal, with closed stdin, given as --tls-key, inside --tls-cert or in Dask's configuration: exit 2 and
    one line before any connection; OpenSSL never prompts (``Enter PEM pass phrase:``)."""
    cert, key, both = _encrypted_credentials(tmp_path)
    sched = ["--scheduler", "tls://127.0.0.1:9", "--tls-ca-file", str(cert)]
    why = ("the private key is encrypted (it needs a pass phrase); uavsim never asks for one: give the key "
           "unencrypted, readable by you alone (e.g. openssl pkey -in KEY -out PLAIN.key; chmod 600 PLAIN.key)")
    code, text = _on_a_terminal(["sweep", *TINY, *sched, "--tls-cert", str(cert), "--tls-key", str(key), "--quiet",
                                 "--out", str(tmp_path / "a")])
    assert (code, text) == (2, f"uavsim: error: <command line>: --tls-key: '{key}': {why}\n")
    code, text = _on_a_terminal(["run", *sched, "--tls-cert", str(both), "--quiet", "--out", str(tmp_path / "b")])
    assert (code, text) == (2, f"uavsim: error: <command line>: --tls-cert: '{both}': {why}\n")
    env = {"DASK_DISTRIBUTED__COMM__TLS__CA_FILE": str(cert), "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": str(cert),
           "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": str(key), "DASK_SCHEDULER_ADDRESS": "tls://127.0.0.1:9"}
    r = subprocess.run([str(BIN / "uavsim"), "sweep", *TINY, "--quiet", "--out", str(tmp_path / "c")],
                       env={**os.environ, **env}, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                       timeout=300, start_new_session=True)  # no terminal at all, not even the developer's
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: <Dask configuration>: distributed.comm.tls.client.key: "
                                           f"'{key}': {why}\n")
    assert not any((tmp_path / d).exists() for d in "abc")


@pytest.mark.slow
def test_a_tls_scheduler_with_the_certificate_options(tls_cluster, tmp_path):
    address, ca, cert, key = tls_cluster
    out = tmp_path / "out"
    r = run_cli("sweep", *TINY, "--scheduler", address, "--tls-ca-file", ca, "--tls-cert", cert, "--tls-key", key,
                "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert pq.read_table(out / "episodes.parquet").num_rows == 2 * 5
    assert json.loads((out / "manifest.json").read_text())["cluster"]["scheduler"] == address


@pytest.mark.slow
def test_a_tls_scheduler_with_dasks_own_configuration(tls_cluster, tmp_path):
    address, ca, cert, key = tls_cluster
    env = {"DASK_DISTRIBUTED__COMM__TLS__CA_FILE": str(ca), "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": str(cert),
           "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": str(key), "DASK_SCHEDULER_ADDRESS": address}
    r = run_cli("sweep", *TINY, "--out", tmp_path / "out", "--quiet", env_extra=env)
    assert r.returncode == 0, r.stderr
    assert pq.read_table(tmp_path / "out" / "episodes.parquet").num_rows == 2 * 5


@pytest.mark.slow
def test_a_tls_scheduler_refuses_a_client_without_credentials(tls_cluster, tmp_path):
    address, ca, cert, key = tls_cluster
    out = tmp_path / "out"
    r = run_cli("sweep", *TINY, "--scheduler", address, "--out", out)
    assert r.returncode == 2
    assert r.stderr == (f"uavsim: error: <command line>: --scheduler: '{address}' needs TLS credentials: give "
                        "--tls-ca-file and --tls-cert (and --tls-key unless the certificate holds it), or set Dask's "
                        "distributed.comm.tls.ca-file, distributed.comm.tls.client.cert and "
                        "distributed.comm.tls.client.key\n")
    plain = address.replace("tls://", "tcp://")
    r = run_cli("sweep", *TINY, "--scheduler", plain, "--out", out)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"uavsim: error: <command line>: --scheduler: cannot reach the Dask scheduler "
                               f"'{plain}' within 5 s ("), r.stderr  # the TLS server drops a plain handshake
    r = run_cli("sweep", *TINY, "--scheduler", address, "--tls-ca-file", tmp_path / "nope.pem", "--tls-cert", cert,
                "--out", out)
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: <command line>: --tls-ca-file: "
                                           f"'{tmp_path / 'nope.pem'}': no such file\n")
    r = run_cli("sweep", *TINY, "--tls-cert", cert, "--out", out)
    assert (r.returncode, r.stderr) == (2, "uavsim: error: <command line>: --tls-cert: is for a tls:// --scheduler; "
                                           "the LocalCluster makes its own credentials\n")
    assert not out.exists()


# -- budgets: a peer that accepts and never answers ---------------------------------------------------

@contextlib.contextmanager
def _silent_listener():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(16)
    held = []
    stop = threading.Event()

    def accept():
        s.settimeout(0.2)
        while not stop.is_set():
            with contextlib.suppress(OSError):
                held.append(s.accept()[0])  # accepted, read from never, answered never

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    try:
        yield s.getsockname()[1]
    finally:
        stop.set()
        t.join()
        for c in held:
            c.close()
        s.close()


class _Quiet(BaseHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def do_GET(self):
        self.send_response(200)
        self.end_headers()
        self.wfile.write(b"hello")


@contextlib.contextmanager
def _http_server():
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Quiet)
    server.daemon_threads = True
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    try:
        yield server.server_address[1]
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["tcp", "tls"])
def test_a_silent_listener_is_one_line(tmp_path, scheme):
    with _silent_listener() as port:
        address = f"{scheme}://127.0.0.1:{port}"
        extra = []
        if scheme == "tls":  # credentials of its own: the TLS handshake is what never ends
            from distributed.security import Security

            sec = Security.temporary()
            for name, text in (("ca.pem", sec.tls_ca_file), ("c.pem", sec.tls_client_cert), ("k.pem", sec.tls_client_key)):
                (tmp_path / name).write_text(text)
            extra = ["--tls-ca-file", tmp_path / "ca.pem", "--tls-cert", tmp_path / "c.pem", "--tls-key",
                     tmp_path / "k.pem"]
        r = run_cli("sweep", *TINY, "--scheduler", address, *extra, "--out", tmp_path / "out")
    assert (r.returncode, r.stderr) == (2, f"uavsim: error: <command line>: --scheduler: '{address}' did not answer "
                                           "as a Dask scheduler within 5 s (it accepts connections, but says "
                                           "nothing)\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_an_http_server_is_one_line(tmp_path):
    with _http_server() as port:
        address = f"tcp://127.0.0.1:{port}"
        r = run_cli("run", "--runs", "1", "--episodes", "1", "--steps", "5", "--scheduler", address,
                    "--out", tmp_path / "out")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr in (f"uavsim: error: <command line>: --scheduler: '{address}' did not answer as a Dask scheduler "
                        "within 5 s (it accepts connections, but says nothing)\n",
                        f"uavsim: error: <command line>: --scheduler: '{address}' answered, but not as a Dask "
                        "scheduler (OSError)\n"), r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_environment_variable_is_blamed_for_its_address(tmp_path):
    r = run_cli("sweep", *TINY, "--out", tmp_path / "out", env_extra={"DASK_SCHEDULER_ADDRESS": "garbage"})
    assert r.returncode == 2
    assert r.stderr.startswith("uavsim: error: <environment>: DASK_SCHEDULER_ADDRESS: 'garbage' is not a scheduler "
                               "address like tcp://HOST:PORT or tls://HOST:PORT ("), r.stderr
    assert r.stderr.count("\n") == 1
