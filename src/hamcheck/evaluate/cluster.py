"""A split eval run on a Dask cluster: ``hamcheck eval ... --launcher dask --shards N``.

Each shard (``--shard K/N``, :mod:`hamcheck.evaluate.calls`) is one Dask task that runs the
pipeline into a temporary folder on its worker and sends the folder's files back; the client
writes them to ``OUT/shards/K-of-N`` and merges the shards into ``OUT``
(:mod:`hamcheck.evaluate.merge`). The workers need hamcheck and the checkpoints, not a shared
file system. The cluster is the caller's (a ``distributed.Client``: a scheduler address, a
scheduler file, or a dask-jobqueue ``SLURMCluster``) or, by default, a local one with one
single-threaded worker process per core, which talks TLS with certificates made for the run
(only this process holds them) and starts no HTTP server. docs/scaling.md, "Trust", says what a
cluster and the client can do to each other.

Dask rather than Ray or submitit: it is pure Python and small to install, the same client code
runs on a laptop (``LocalCluster``), on a scheduler started by hand on a few machines, and on
Slurm, PBS, SGE or LSF through dask-jobqueue; its local cluster is a real scheduler with worker
processes, so CI runs the same path a cluster does.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import ssl
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.files import atomic_write_bytes, check_writable_folder

#: A shard's files sent back to the client (figures are drawn once, after the merge).
SHARD_FILES = ("config.json", "metrics.csv", "results.json", "samples.npz")


def shard_folder(out: Path, k: int, n: int) -> Path:
    return Path(out) / "shards" / f"{k}-of-{n}"


def run_shard(config: Any, threads: int | None = None) -> dict[str, bytes]:
    """Run one shard of ``config`` (an EvalConfig with ``shard`` set) in a temporary folder and
    return its files. Runs on a Dask worker."""
    from hamcheck import evaluate

    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory(prefix="hamcheck-shard-") as tmp:
        evaluate.run(evaluate.Plan(replace(config, figures=False, progress=False)), tmp)
        return {name: (Path(tmp) / name).read_bytes() for name in SHARD_FILES
                if (Path(tmp) / name).is_file()}  # fmt: skip


def check_scheduler(scheduler: str | None, security: Any = None) -> Any:
    """Refuse a ``--scheduler`` that is neither an address (``tcp://host:8786``,
    ``tls://host:8786``, ``host:8786``) nor an existing scheduler file, and a ``--security``
    that does not go with it, before anything starts. The client's ``distributed.Security``
    for it: ``security`` (a :func:`load_security` file, or a ``Security``), else Dask's
    configuration (``distributed.comm.tls.*``); None for the local cluster."""
    if scheduler is None:
        if security is not None:
            raise InputError(
                "--security goes with --scheduler: the local cluster makes its own certificates"
            )
        return None
    if not ("://" in scheduler or re.fullmatch(r"[\w.\-]+:\d+", scheduler)):
        path = Path(scheduler)
        if path.is_dir():
            raise InputError(f"--scheduler {scheduler} is a directory, not a scheduler file")
        if not path.is_file():
            raise InputError(
                f"--scheduler {scheduler}: the scheduler file does not exist (an address reads "
                "tcp://host:8786)"
            )
    from distributed import Security

    if isinstance(security, (str, os.PathLike)):
        security = load_security(security)
    address = _address(scheduler)
    tls = address.startswith("tls://")
    if security is None:
        security = Security()  # Dask's configuration: distributed.comm.tls.*
        if tls and not (security.tls_ca_file and security.tls_client_cert):
            raise InputError(
                f"--scheduler {scheduler} is a TLS scheduler: --security FILE names the CA, "
                "this client's certificate and its key (docs/scaling.md, Trust)"
            )
    elif address and not tls and security.require_encryption:
        raise InputError(
            f"--security goes with a tls:// scheduler; --scheduler {scheduler} is not one"
        )
    return security


def _address(scheduler: str) -> str:
    """The address a --scheduler names: itself, or the one in its scheduler file ("" when the
    file does not say; connecting then tells)."""
    if "://" in scheduler or not Path(scheduler).is_file():
        return scheduler
    try:
        address = json.loads(Path(scheduler).read_text(encoding="utf-8")).get("address")
    except (OSError, ValueError, AttributeError):
        return ""
    return address if isinstance(address, str) else ""


#: A --security file's keys: the certificates a client presents to a TLS scheduler.
SECURITY_KEYS = ("ca", "cert", "key")


def load_security(path: str | os.PathLike) -> Any:
    """The client's TLS credentials for a ``tls://`` scheduler, named in a TOML file
    (``--security FILE``); relative paths are read from the file's folder::

        ca = "ca.pem"         # the certificate of the CA that signed the cluster's
        cert = "client.pem"   # this client's certificate, signed by that CA
        key = "client.key"    # its private key (left out when cert holds it too)

    Every file is read here: a missing one or a key that does not fit its certificate is one
    line before anything connects."""
    from distributed import Security

    path = Path(path)
    where = f"--security {path}"
    if path.is_dir():
        raise InputError(f"{where} is a directory, not a TOML file naming ca, cert and key")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{where}: cannot read it: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not TOML: {exc}") from None
    unknown = sorted(set(data) - set(SECURITY_KEYS))
    if unknown:
        raise InputError(f"{where}: unknown key {unknown[0]!r} (it names ca, cert and key)")
    missing = [k for k in ("ca", "cert") if k not in data]
    if missing:
        raise InputError(f"{where}: {' and '.join(missing)} missing (it names ca, cert and key)")
    files = {}
    for key in SECURITY_KEYS:
        if key in data:
            if not isinstance(data[key], str) or not data[key]:
                raise InputError(f"{where}: {key} must be a file path (a string)")
            files[key] = path.parent / Path(data[key]).expanduser()
            if not files[key].is_file():
                raise InputError(f"{where}: {key} {files[key]} does not exist")
    key = files.get("key")

    def passphrase():  # asked for an encrypted key: Dask loads keys without one
        raise InputError(
            f"{where}: key {key or files['cert']} is encrypted (Dask reads no passphrase)"
        )

    try:
        context = ssl.create_default_context(cafile=files["ca"])
    except (ssl.SSLError, OSError, ValueError) as exc:
        raise InputError(f"{where}: ca {files['ca']} is not a PEM certificate: {exc}") from None
    try:
        context.load_cert_chain(files["cert"], key, password=passphrase)
    except (ssl.SSLError, OSError, ValueError) as exc:
        raise InputError(
            f"{where}: cannot load cert {files['cert']}"
            + (f" with key {key}" if key else "")
            + f": {exc}"
        ) from None
    return Security(
        tls_ca_file=str(files["ca"]), tls_client_cert=str(files["cert"]),
        tls_client_key=None if key is None else str(key), require_encryption=True,
    )  # fmt: skip


def connect(scheduler: str | None = None, workers: int | None = None, security: Any = None) -> Any:
    """A Dask client: the scheduler at an address (tcp://host:8786, tls://host:8786 with
    ``security``, see :func:`check_scheduler`) or in a scheduler file (a path to the JSON
    ``dask scheduler --scheduler-file`` writes), else a local cluster of ``workers``
    single-threaded processes (default: one per core)."""
    from distributed import Client  # the cluster extra; the CLI names it if missing

    security = check_scheduler(scheduler, security)
    if scheduler is None:
        return Client(_local_cluster(workers or os.cpu_count() or 1))
    if workers is not None:
        raise InputError("--workers sizes a local cluster; with --scheduler the cluster is sized")
    try:
        if Path(scheduler).is_file():
            return Client(scheduler_file=scheduler, security=security, timeout="30s")
        return Client(scheduler, security=security, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {scheduler}: cannot reach a Dask scheduler: {exc}") from None


def _local_cluster(n: int) -> Any:
    """``n`` single-threaded worker processes and a scheduler on 127.0.0.1, as Dask's
    ``LocalCluster`` makes them, except: TLS with a key and certificate made for this run (a
    port on 127.0.0.1 is open to every user of the machine, and Dask's plain TCP runs any
    code it is sent), and no HTTP server (:mod:`hamcheck.evaluate.cluster_nodes`)."""
    import dask
    from distributed import Nanny, Security, SpecCluster
    from distributed.worker_memory import parse_memory_limit

    from hamcheck.evaluate.cluster_nodes import QuietScheduler, QuietWorker

    try:
        security = Security.temporary()  # in memory; the nannies hand it to their workers
    except ImportError:
        raise InputError(
            "the local cluster's TLS certificates need cryptography, which is not installed: "
            "pip install 'hamcheck[cluster]'"
        ) from None
    listen = {"host": "127.0.0.1", "protocol": "tls://", "security": security}
    scheduler = {"cls": QuietScheduler, "options": {**listen, "port": 0, "dashboard": False}}
    memory = parse_memory_limit("auto", 1, n, logger=logging.getLogger(__name__))  # 1/n each
    worker = {"cls": Nanny, "options": {**listen, "nthreads": 1, "worker_class": QuietWorker,
                                        "memory_limit": memory, "silence_logs": logging.WARNING}}  # fmt: skip
    # Dask's nannies start workers with MALLOC_TRIM_THRESHOLD_ set, which turns off glibc's
    # adaptive mmap threshold: every large tensor is then a fresh mmap, and the shipped
    # DPF samples 1.47x slower (docs/scaling.md). OMP_NUM_THREADS=1 stays.
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        return SpecCluster(scheduler=scheduler, workers=dict.fromkeys(range(n), worker),
                           worker=worker, security=security, silence_logs=logging.WARNING)  # fmt: skip


def run_sharded(
    config: Any,
    out: str | os.PathLike,
    shards: int,
    *,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    security: Any = None,
    threads: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    on_shard: Callable[[int, int], None] | None = None,
    on_note: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run ``config`` as ``shards`` Dask tasks and merge them into ``out``; the results.

    ``client``: a ``distributed.Client`` of the caller's (it stays open); else one from
    :func:`connect` (``scheduler``, ``workers``, ``security``), closed at the end. ``resume``
    keeps the shard folders that finished; ``on_shard(done, total)`` is called as shards come
    back, ``on_note(line)`` with each note of the checked plan (what the run leaves out and why). ``threads``: torch threads per
    shard (a local cluster's workers run one thread each already).
    """
    from hamcheck import evaluate
    from hamcheck.evaluate import merge as eval_merge
    from hamcheck.evaluate import runs as eval_runs

    if shards < 1:
        raise InputError(f"--shards must be at least 1, got {shards}")
    if config.shard is not None:
        raise InputError("--shard runs one shard by hand; --launcher runs them all: pick one")
    if client is None:
        security = check_scheduler(scheduler, security)  # a --security file read once, here
    plan = evaluate.Plan(config)  # every input checked before a worker starts
    # Its defaults filled in: the shards, and a resumed run's check, name one arm.
    config = plan.config
    # The first test set made here too: filters that refuse the arm are one line before any
    # worker starts.
    plan.test_set(plan.seeds[0], plan.config.policies[0])
    for note in plan.notes if on_note is not None else ():
        on_note(note)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    check_writable_folder(out / "shards")
    eval_runs.check_out(out, resume, overwrite)
    held = out / "shards"
    if held.is_dir() and any(held.iterdir()) and not (resume or overwrite):
        raise InputError(
            f"--out {out} holds the shards of an unfinished split run ({held}): pass --resume to "
            "keep the finished shards and run the rest, or --overwrite to start again"
        )
    pending, done = [], 0
    for k in range(1, shards + 1):
        if resume and _finished(shard_folder(out, k, shards), replace(config, shard=(k, shards))):
            done += 1
        else:
            pending.append(k)
    if on_shard is not None:
        on_shard(done, shards)
    own = client is None
    if pending:
        client = client or connect(scheduler, workers, security)
    try:
        evaluate.prepare_out(out)  # once the cluster answers: a refused run leaves no folder
        if overwrite:
            shutil.rmtree(held, ignore_errors=True)
        if pending:
            from distributed import as_completed

            futures = {
                client.submit(run_shard, replace(config, shard=(k, shards)), threads,
                              pure=False): k
                for k in pending
            }  # fmt: skip
            for future in as_completed(futures):
                k = futures[future]
                try:
                    _write_shard(shard_folder(out, k, shards), future.result())
                except InputError as exc:
                    raise InputError(f"shard {k}/{shards}: {exc}") from None
                done += 1
                if on_shard is not None:
                    on_shard(done, shards)
    finally:
        if own and client is not None:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None:
                cluster.close()
    folders = [shard_folder(out, k, shards) for k in range(1, shards + 1)]
    return eval_merge.merge(out, folders, overwrite=True, figures=config.figures)


def _finished(folder: Path, config: Any) -> bool:
    """``folder`` holds that shard of this very config, finished: --resume keeps it."""
    from hamcheck.evaluate import check_baselines
    from hamcheck.evaluate import merge as eval_merge
    from hamcheck.evaluate.runs import FREE_CONFIG_KEYS

    try:
        resolved, _ = eval_merge.read_shard(folder)
    except InputError:
        return False
    free = FREE_CONFIG_KEYS  # what changes no row
    before = {k: v for k, v in resolved.get("config", {}).items() if k not in free}
    now = json.loads(json.dumps(config.as_dict()))
    now = {k: v for k, v in now.items() if k not in free}
    now["baselines"] = list(check_baselines(config.baselines))  # as the run resolves them
    return before == now


def _write_shard(folder: Path, files: dict[str, bytes]) -> None:
    """A shard's files, results.json last: a folder with results.json is whole.

    The names come from a worker: only a shard's own file names (:data:`SHARD_FILES`, plain
    names) are written, so none lands outside ``folder``; anything else writes nothing."""
    if not isinstance(files, dict):
        raise InputError(f"its worker sent a {type(files).__name__}, not a shard's files")
    for name, data in files.items():
        if name not in SHARD_FILES:
            shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
            raise InputError(
                f"its worker sent a file named {shown}, not one of a shard's "
                f"({', '.join(SHARD_FILES)}): nothing written"
            )
        if not isinstance(data, bytes):
            raise InputError(f"its worker sent {name} as a {type(data).__name__}, not bytes")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "results.json").unlink(missing_ok=True)
    for name in sorted(files, key=lambda n: n == "results.json"):
        atomic_write_bytes(folder / name, files[name])
