"""``--device`` checking: one clear :class:`InputError` before any work, not torch's traceback
halfway through a run (torch only notices a missing GPU when the first tensor moves there).

Under ``torchrun`` (WORLD_SIZE > 1) each process trains on its own device: :func:`rank_device`
picks it from ``--device`` and the launcher's environment, :func:`check_rank_device` also
checks that it exists here."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager

from hamcheck.errors import InputError

NAMES = "cpu, cuda, cuda:N or mps"


@contextmanager
def torch_threads_kept() -> Iterator[None]:
    """Put torch's thread count back after the block, where torch is loaded: Pinocchio's
    ``*InParallel`` functions set OpenMP's thread count, which torch shares, so a simulation
    would otherwise change the speed of the training or sampling that follows it. Imports no
    torch."""
    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    try:
        yield
    finally:
        if before is not None and torch.get_num_threads() != before:
            torch.set_num_threads(before)


def available_devices() -> list[str]:
    """The device names this torch can use here: cpu, then cuda:0..., then mps."""
    import torch

    names = ["cpu"]
    if torch.cuda.is_available():
        names += [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    if torch.backends.mps.is_available():
        names.append("mps")
    return names


def _why_not(dev) -> str | None:
    """Why ``dev`` (a torch.device) cannot be used here, after "is"; None if it can."""
    import torch

    if dev.type == "cpu":
        return None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            built = torch.version.cuda or getattr(torch.version, "hip", None)
            return "not available: " + (
                "no CUDA GPU is visible" if built else "this torch has no CUDA"
            )
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            return f"not available: this machine has {count} CUDA GPU{'s' if count != 1 else ''}"
        return None
    if dev.type == "mps":
        if not torch.backends.mps.is_available():
            built = torch.backends.mps.is_built()
            return "not available: " + ("no MPS device here" if built else "this torch has no MPS")
        return None if dev.index in (None, 0) else "not available: the one MPS device is mps:0"
    return f"not a device hamcheck runs on ({NAMES})"


def check_device(name: str) -> str:
    """Return ``name`` if torch can run on it here; otherwise an InputError naming what can."""
    import torch

    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        reason = f"not a device name ({NAMES})"
    else:
        reason = _why_not(dev)
        if reason is None:
            return name
    shown = name or repr(name)
    raise InputError(f"--device {shown} is {reason}; available: {', '.join(available_devices())}")


def _env_int(env: Mapping[str, str], name: str, default: int | None = None) -> int | None:
    """``env[name]`` as a whole number (``default`` when unset); an InputError if it is not one."""
    value = env.get(name)
    if value is None:
        return default
    try:
        return int(value)
    except ValueError:
        raise InputError(f"{name}={value!r} is not a whole number (torchrun sets it)") from None


def world_size(env: Mapping[str, str]) -> int:
    """The number of processes of a ``torchrun`` launch (its WORLD_SIZE); 1 without one."""
    world = _env_int(env, "WORLD_SIZE", 1)
    if world < 1:
        raise InputError(f"WORLD_SIZE={world} is not a number of processes (at least 1)")
    return world


def rank_device(requested: str, env: Mapping[str, str]) -> str:
    """The device this process trains on, from ``--device`` and the environment ``env``.

    One process (WORLD_SIZE unset or 1): ``requested`` as given. Under ``torchrun``
    (WORLD_SIZE > 1): ``cpu`` as given (gloo); ``cuda`` becomes ``cuda:LOCAL_RANK``, one GPU
    per process of a node (nccl). ``cuda:N`` is kept only when this node runs one process
    (LOCAL_WORLD_SIZE 1): with more, every process of the node would share GPU N, which NCCL
    refuses. MPS has no torch.distributed backend. A name torch does not parse is returned
    as given, for :func:`check_device` to report. Reads ``env`` only: no GPU is touched."""
    world = world_size(env)
    if world == 1:
        return requested
    import torch

    try:
        dev = torch.device(requested)
    except (RuntimeError, TypeError):
        return requested
    if dev.type == "mps":
        raise InputError(
            f"--device {requested} cannot train under torchrun (WORLD_SIZE={world}): "
            "torch.distributed has no backend for MPS; use --device cpu (gloo) or cuda (nccl)"
        )
    if dev.type != "cuda":
        return requested
    if dev.index is not None:
        local_world = _env_int(env, "LOCAL_WORLD_SIZE")
        if local_world == 1:
            return requested
        shared = (
            f"all {local_world} processes of this node on one GPU"
            if local_world is not None
            else "every process of this node on one GPU unless it runs only one, and "
            "LOCAL_WORLD_SIZE (how many it runs) is not set"
        )
        raise InputError(
            f"--device {requested} under torchrun (WORLD_SIZE={world}) would put {shared}; "
            "pass --device cuda: each process then uses cuda:LOCAL_RANK"
        )
    local_rank = _env_int(env, "LOCAL_RANK")
    if local_rank is None:
        raise InputError(
            f"WORLD_SIZE is {world} but LOCAL_RANK is not set: --device {requested} needs it to "
            "pick this process's GPU (cuda:LOCAL_RANK); launch with torchrun, which sets both"
        )
    if local_rank < 0:
        raise InputError(f"LOCAL_RANK={local_rank} is not a GPU index (0, 1, ...)")
    return f"cuda:{local_rank}"


def check_rank_device(requested: str, env: Mapping[str, str] | None = None) -> str:
    """:func:`check_device`, then :func:`rank_device` (``env`` defaults to ``os.environ``),
    then that this machine has the GPU picked for this process. Returns that device."""
    check_device(requested)
    chosen = rank_device(requested, os.environ if env is None else env)
    if chosen != requested:  # cuda:LOCAL_RANK under torchrun
        import torch

        index, count = torch.device(chosen).index, torch.cuda.device_count()
        if index >= count:
            gpus, processes = ("GPU", "process") if count == 1 else ("GPUs", "processes")
            raise InputError(
                f"--device {requested}: this process (LOCAL_RANK {index}) would use {chosen}, "
                f"but this machine has {count} CUDA {gpus}; start at most {count} {processes} "
                f"per node (torchrun --nproc_per_node {count})"
            )
    return chosen
