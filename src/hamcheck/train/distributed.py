"""The process group of a data-parallel (torchrun) training run: set up for the run, taken
down at its end, without hanging on ranks that may still sit in a collective."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

import torch

from hamcheck.devices import world_size


@contextlib.contextmanager
def process_group(device: str) -> Iterator[tuple[int, int]]:
    """(rank, world size) of this process, for the duration of the ``with``.

    Under torchrun (WORLD_SIZE > 1) this pins a CUDA ``device`` (``cuda:LOCAL_RANK``) as the
    process's current GPU and initialises the default process group (nccl on CUDA, gloo
    otherwise) unless the caller already has. A group initialised here is taken down at the
    end: ``destroy_process_group`` when the body returns; on an error or Ctrl-C an abort
    instead, which does not wait on ranks that may still sit in a collective (NCCL's destroy
    flushes pending collectives first, and would hang there)."""
    if world_size(os.environ) == 1:
        yield 0, 1
        return
    import torch.distributed as dist

    dev = torch.device(device)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    owned = not dist.is_initialized()
    if owned:
        dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo")
    try:
        yield dist.get_rank(), dist.get_world_size()
    except BaseException:
        if owned:
            abort_process_group(dist)
        raise
    if owned:
        dist.destroy_process_group()


def abort_process_group(dist: Any) -> None:
    """Take down the default process group after a failure, without raising over it."""
    abort = getattr(dist.distributed_c10d, "_abort_process_group", None)  # not in older torch
    with contextlib.suppress(Exception):  # the error that got us here is the one to report
        (abort or dist.destroy_process_group)()
