"""Who can use ``hamcheck eval --launcher dask``'s cluster: the local cluster talks TLS with
certificates only the eval's process holds, so another client on the machine can neither
connect to its scheduler nor run code on its workers and nannies; nothing in it answers HTTP;
a ``tls://`` scheduler of one's own is reached with ``--security FILE``; the files a worker
sends back are written only under their own names, in the shard's folder."""

from __future__ import annotations

import asyncio
import os
import socket
import ssl
from pathlib import Path

import pytest

from conftest import run_main
from hamcheck.errors import InputError
from hamcheck.evaluate import cluster

distributed = pytest.importorskip("distributed")
pytest.importorskip("cryptography")  # Security.temporary()

MARK = "hamcheck-foreign-client-ran"


def _mark(folder):
    """What a foreign client sends: it leaves a file where the test looks."""
    Path(folder, MARK).write_text("ran\n")


@pytest.fixture(scope="module")
def local():
    """A local cluster as eval starts it (two workers) and its client."""
    client = cluster.connect(workers=2)
    try:
        yield client
    finally:
        client.close()
        client.cluster.close()


def _addresses(client):
    info = client.scheduler_info()
    workers = list(info["workers"])
    nannies = [w["nanny"] for w in info["workers"].values() if w.get("nanny")]
    return [client.scheduler.address, *workers, *nannies]


async def _run_there(address, function, *args, connection_args=None):
    """Ask the server at ``address`` (a scheduler, worker or nanny) to run ``function``, as
    ``Client.run`` makes its workers do: Dask's "run" handler."""
    from distributed.core import rpc
    from distributed.protocol.pickle import dumps

    async with rpc(address, timeout=3, connection_args=connection_args or {}) as server:
        return await server.run(function=dumps(function), args=dumps(args))


def _refused(coroutine) -> bool:
    try:
        asyncio.run(asyncio.wait_for(coroutine, 15))
    except (TimeoutError, OSError):  # CommClosedError is an OSError
        return True
    return False


def test_only_the_eval_client_can_run_code_on_the_local_cluster(local, tmp_path):
    from distributed import Client, Security

    assert local.submit(sum, [1, 2], pure=False).result(timeout=30) == 3  # hamcheck's own
    assert len(local.run(os.getpid)) == 2
    addresses = _addresses(local)
    assert len(addresses) == 5  # the scheduler, two workers, their two nannies
    plain = ssl.create_default_context()  # TLS that checks nothing and shows no certificate
    plain.check_hostname, plain.verify_mode = False, ssl.CERT_NONE
    for address in addresses:
        tcp = "tcp://" + address.split("://", 1)[1]
        assert _refused(_run_there(tcp, _mark, str(tmp_path))), tcp
        assert _refused(_run_there(address, _mark, str(tmp_path), connection_args={
            "ssl_context": plain, "require_encryption": True})), address  # fmt: skip
        # A client with a key and certificate of its own, signed by another CA.
        other = Security.temporary().get_connection_args("client")
        assert _refused(_run_there(address, _mark, str(tmp_path), connection_args=other))
    for address, security in (("tcp://" + local.scheduler.address.split("://", 1)[1], None),
                              (local.scheduler.address, Security.temporary())):  # fmt: skip
        with pytest.raises((OSError, TimeoutError)):
            foreign = Client(address, security=security, timeout=5)
            try:
                foreign.run(_mark, str(tmp_path))
            finally:
                foreign.close()
    assert not (tmp_path / MARK).exists()
    assert local.submit(sum, [3, 4], pure=False).result(timeout=30) == 7  # still serving
    assert local.scheduler.address.startswith("tls://127.0.0.1:")


def test_without_cryptography_the_local_cluster_is_one_line(monkeypatch):
    from distributed import Security

    def missing():
        raise ImportError("Using `Security.temporary` requires `cryptography`")

    monkeypatch.setattr(Security, "temporary", staticmethod(missing))
    with pytest.raises(InputError, match=r"need cryptography, .*hamcheck\[cluster\]"):
        cluster.connect(workers=1)


def _listening_ports(pids):
    import psutil

    ports = set()
    for pid in pids:
        process = psutil.Process(pid)
        connections = getattr(process, "net_connections", process.connections)("tcp")
        ports |= {c.laddr.port for c in connections if c.status == psutil.CONN_LISTEN}
    return ports


def _answers_http(port) -> bool:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.settimeout(5)
        sock.sendall(b"GET / HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
        try:
            return sock.recv(5) == b"HTTP/"
        except OSError:  # reset or timed out: a TLS listener refusing plain text
            return False


def test_no_port_of_the_local_cluster_answers_http(local):
    assert not local.dashboard_link and not local.cluster.dashboard_link
    assert local.scheduler_info()["services"] == {}
    assert list(local.run(lambda dask_worker: sorted(dask_worker.services)).values()) == [[], []]
    pids = [os.getpid(), *local.run(os.getpid).values()]
    ports = _listening_ports(pids)
    comm_ports = {int(a.rsplit(":", 1)[1]) for a in _addresses(local)}
    assert comm_ports <= ports
    assert not [port for port in sorted(ports) if _answers_http(port)]


# --- a TLS scheduler of one's own, reached with --security FILE ---


def _credentials(folder: Path, security) -> Path:
    """``security``'s self-signed certificate and key as files, and a --security file."""
    (folder / "ca.pem").write_text(security.tls_ca_file)
    (folder / "client.pem").write_text(security.tls_client_cert)
    (folder / "client.key").write_text(security.tls_client_key)
    path = folder / "security.toml"
    path.write_text('ca = "ca.pem"\ncert = "client.pem"\nkey = "client.key"\n')
    return path


@pytest.fixture(scope="module")
def tls_scheduler():
    """A scheduler of one's own, TLS only, with one in-process worker; its credentials."""
    from distributed import LocalCluster, Security

    security = Security.temporary()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, security=security,
                      dashboard_address=None) as own:  # fmt: skip
        yield own.scheduler_address, security


def test_a_tls_scheduler_is_reached_with_a_security_file(tls_scheduler, tmp_path):
    address, security = tls_scheduler
    assert address.startswith("tls://")
    client = cluster.connect(address, security=_credentials(tmp_path, security))
    try:
        assert client.submit(sum, [1, 2], pure=False).result(timeout=30) == 3
    finally:
        client.close()
    with pytest.raises(InputError, match=r"is a TLS scheduler: --security FILE"):
        cluster.connect(address)
    other = tmp_path / "other"
    other.mkdir()
    from distributed import Security

    with pytest.raises(InputError, match=r"cannot reach a Dask scheduler"):
        client = cluster.connect(address, security=_credentials(other, Security.temporary()))
        client.close()


RUN = ["eval", "--generator", "hold", "--n", "2", "--lengths", "20", "--policies", "zero",
       "--baselines", "none", "--no-hnn-rollout", "--no-figures", "--quiet"]  # fmt: skip


def _launch(capsys, tmp_path, *args):
    out = tmp_path / "run"
    code, _, err = run_main(capsys, *RUN, "--launcher", "dask", "--shards", "2", *args,
                            "--out", out)  # fmt: skip
    assert not out.exists()
    return code, err


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no such file"),
        ("ca = ", "not TOML"),
        ('ca = "ca.pem"\ncert = "client.pem"\ncertificate = "x"\n', "unknown key 'certificate'"),
        ('cert = "client.pem"\n', "ca missing"),
        ('ca = "ca.pem"\ncert = 3\n', "cert must be a file path"),
        ('ca = "ca.pem"\ncert = "nowhere.pem"\n', "cert {dir}/nowhere.pem does not exist"),
        ('ca = "ca.pem"\ncert = "client.pem"\nkey = "client.key"\n', "cannot load cert"),
        ('ca = "client.key"\ncert = "client.pem"\n', "is not a PEM certificate"),
    ],
)
def test_a_bad_security_file_is_one_line_and_exit_2(capsys, tmp_path, content, message):
    (tmp_path / "ca.pem").write_text(distributed.Security.temporary().tls_ca_file)
    (tmp_path / "client.pem").write_text("not a certificate\n")
    (tmp_path / "client.key").write_text("not a key\n")
    path = tmp_path / "security.toml"
    if content is not None:
        path.write_text(content)
    code, err = _launch(capsys, tmp_path, "--scheduler", "tls://127.0.0.1:1", "--security", path)
    assert code == 2, err
    assert err.count("\n") == 1 and f"--security {path}" in err, err
    assert message.format(dir=tmp_path) in err, err


def test_an_encrypted_key_is_one_line_not_a_passphrase_prompt(tmp_path):
    from cryptography.hazmat.primitives import serialization

    path = _credentials(tmp_path, distributed.Security.temporary())
    key = serialization.load_pem_private_key((tmp_path / "client.key").read_bytes(), None)
    (tmp_path / "client.key").write_bytes(key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.BestAvailableEncryption(b"secret")))  # fmt: skip
    with pytest.raises(InputError, match=r"client\.key is encrypted \(Dask reads no passphrase\)"):
        cluster.load_security(path)


def test_security_goes_with_a_tls_scheduler(capsys, tmp_path, tls_scheduler):
    path = _credentials(tmp_path, tls_scheduler[1])
    cases = [
        (["--security", path], "--security goes with --scheduler"),
        (["--scheduler", "tcp://127.0.0.1:1", "--security", path],
         "--security goes with a tls:// scheduler"),
        (["--scheduler", "tls://127.0.0.1:1"], "is a TLS scheduler: --security FILE"),
    ]  # fmt: skip
    for args, message in cases:
        code, err = _launch(capsys, tmp_path, *args)
        assert code == 2 and err.count("\n") == 1 and message in err, err
    code, _, err = run_main(capsys, *RUN, "--security", path, "--out", tmp_path / "run")
    assert code == 2 and "--security goes with --launcher dask" in err, err


# --- what a worker sends back ---


@pytest.mark.parametrize(
    "name",
    ["../../../ESCAPED.txt", "../metrics.csv", "sub/metrics.csv", "ABSOLUTE", "..", "",
     "metrics.csv/..", "notes.txt", "results.json\n", 3],
)  # fmt: skip
def test_a_file_name_from_a_worker_that_is_not_a_shards_is_refused(tmp_path, name):
    folder = tmp_path / "out" / "shards" / "1-of-2"
    if name == "ABSOLUTE":
        name = str(tmp_path / "ESCAPED.txt")
    files = {"results.json": b"{}", "metrics.csv": b"a\n"}
    files[name] = b"escaped\n"
    with pytest.raises(InputError, match=r"its worker sent a file named .*nothing written"
                       ) as caught:  # fmt: skip
        cluster._write_shard(folder, files)
    assert "\n" not in str(caught.value)
    assert list(tmp_path.rglob("*")) == []  # nothing written, not even the good files


def test_a_hostile_worker_fails_its_shard_and_writes_nothing_outside(local, tmp_path):
    """The worker's run_shard swapped for one that sends a path: the run stops at that shard."""
    import importlib

    from hamcheck import evaluate

    config = evaluate.EvalConfig(generator="hold", n=2, lengths=(20,), policies=("zero",),
                                 baselines=(), hnn_rollout=False, figures=False,
                                 progress=False)  # fmt: skip

    def swap(hostile):
        module = importlib.import_module("hamcheck.evaluate.cluster")
        if hostile:
            module.kept_run_shard = module.run_shard
            module.run_shard = lambda config, threads=None: {"../../../ESCAPED.txt": b"x\n"}
        else:
            module.run_shard = module.kept_run_shard

    local.run(swap, True)
    try:
        with pytest.raises(InputError, match=r"^shard 1/1: its worker sent a file named "
                           r"'\.\./\.\./\.\./ESCAPED\.txt'"):  # fmt: skip
            cluster.run_sharded(config, tmp_path / "run", 1, client=local)
    finally:
        local.run(swap, False)
    assert [p.name for p in tmp_path.rglob("*")] == ["run"]  # the run's folder, empty


def test_a_worker_that_sends_no_bytes_writes_nothing(tmp_path):
    folder = tmp_path / "shards" / "1-of-1"
    with pytest.raises(InputError, match=r"metrics\.csv as a str, not bytes"):
        cluster._write_shard(folder, {"metrics.csv": "a\n"})
    with pytest.raises(InputError, match="sent a list, not a shard's files"):
        cluster._write_shard(folder, ["metrics.csv"])
    assert not folder.exists()
    cluster._write_shard(folder, {"metrics.csv": b"a\n", "results.json": b"{}"})
    assert sorted(p.name for p in folder.iterdir()) == ["metrics.csv", "results.json"]
