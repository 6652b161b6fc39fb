"""A split eval run on a Dask cluster: ``hamcheck eval ... --launcher dask --shards N``.

Each shard (``--shard K/N``, :mod:`hamcheck.evaluate.units`) is one Dask task that runs the
pipeline into a temporary folder on its worker and sends the folder's files back; the client
writes them to ``OUT/shards/K-of-N`` and merges the shards into ``OUT``
(:mod:`hamcheck.evaluate.merge`). The workers need hamcheck and the checkpoints, not a shared
file system. The cluster is the caller's (a ``distributed.Client``: a scheduler address, a
scheduler file, or a dask-jobqueue ``SLURMCluster``) or, by default, a local one with one
single-threaded worker process per core.

Dask rather than Ray or submitit: it is pure Python and small to install, the same client code
runs on a laptop (``LocalCluster``), on a scheduler started by hand on a few machines, and on
Slurm, PBS, SGE or LSF through dask-jobqueue; its local cluster is a real scheduler with worker
processes, so CI runs the same path a cluster does.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.files import atomic_write_bytes
from hamcheck.outfile import check_writable_folder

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
        evaluate.run(replace(config, figures=False, progress=False), tmp)
        return {name: (Path(tmp) / name).read_bytes() for name in SHARD_FILES
                if (Path(tmp) / name).is_file()}  # fmt: skip


def check_scheduler(scheduler: str | None) -> None:
    """Refuse a ``--scheduler`` that is neither an address (``tcp://host:8786``,
    ``host:8786``) nor an existing scheduler file, before anything starts."""
    if scheduler is None or "://" in scheduler or re.fullmatch(r"[\w.\-]+:\d+", scheduler):
        return
    path = Path(scheduler)
    if path.is_dir():
        raise InputError(f"--scheduler {scheduler} is a directory, not a scheduler file")
    if not path.is_file():
        raise InputError(
            f"--scheduler {scheduler}: the scheduler file does not exist (an address reads "
            "tcp://host:8786)"
        )


def connect(scheduler: str | None = None, workers: int | None = None) -> Any:
    """A Dask client: the scheduler at an address (tcp://host:8786) or in a scheduler file
    (a path to the JSON ``dask scheduler --scheduler-file`` writes), else a local cluster of
    ``workers`` single-threaded processes (default: one per core)."""
    from distributed import Client, LocalCluster  # the cluster extra; the CLI names it if missing

    if scheduler is None:
        import dask

        n = workers or os.cpu_count() or 1
        # Dask's nannies start workers with MALLOC_TRIM_THRESHOLD_ set, which turns off glibc's
        # adaptive mmap threshold: every large tensor is then a fresh mmap, and the shipped
        # DPF samples 1.47x slower (docs/scaling.md). OMP_NUM_THREADS=1 stays.
        with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None)  # fmt: skip
        return Client(cluster)
    if workers is not None:
        raise InputError("--workers sizes a local cluster; with --scheduler the cluster is sized")
    check_scheduler(scheduler)
    try:
        if Path(scheduler).is_file():
            return Client(scheduler_file=scheduler, timeout="30s")
        return Client(scheduler, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {scheduler}: cannot reach a Dask scheduler: {exc}") from None


def run_sharded(
    config: Any,
    out: str | os.PathLike,
    shards: int,
    *,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    threads: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    on_shard: Callable[[int, int], None] | None = None,
    on_note: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run ``config`` as ``shards`` Dask tasks and merge them into ``out``; the results.

    ``client``: a ``distributed.Client`` of the caller's (it stays open); else one from
    :func:`connect`, closed at the end. ``resume`` keeps the shard folders that finished;
    ``on_shard(done, total)`` is called as shards come back, ``on_note(line)`` with each
    note of the checked plan (what the run leaves out and why). ``threads``: torch threads per
    shard (a local cluster's workers run one thread each already).
    """
    from hamcheck import evaluate
    from hamcheck.evaluate import merge as eval_merge
    from hamcheck.evaluate import runs as eval_runs
    from hamcheck.evaluate.testsets import with_defaults

    if shards < 1:
        raise InputError(f"--shards must be at least 1, got {shards}")
    if config.shard is not None:
        raise InputError("--shard runs one shard by hand; --launcher runs them all: pick one")
    check_scheduler(scheduler if client is None else None)
    config = with_defaults(config)  # the shards, and a resumed run's check, name one arm
    plan = evaluate.Plan(config)  # every input checked before a worker starts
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
        client = client or connect(scheduler, workers)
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
                    files = future.result()
                except InputError as exc:
                    raise InputError(f"shard {k}/{shards}: {exc}") from None
                _write_shard(shard_folder(out, k, shards), files)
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
    """A shard's files, results.json last: a folder with results.json is whole."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "results.json").unlink(missing_ok=True)
    for name in sorted(files, key=lambda n: n == "results.json"):
        atomic_write_bytes(folder / name, files[name])
