"""FLOP counting and the matmul FLOP/s reference: what training and the benchmarks report as
achieved FLOP/s and as a share of the machine's practical limit.

A low-level module (torch is imported inside the functions only): training imports it, and
:mod:`hamcheck.bench.timing` re-exports it for the benchmarks.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

#: What ``torch.utils.flop_counter.FlopCounterMode`` counts (and what it does not).
FLOP_COUNTER = "torch.utils.flop_counter (matmul, conv, attention; elementwise ops not counted)"


def timed_calls(fn: Callable[[], Any], repeat: int = 3) -> list[float]:
    """Wall-clock seconds of each of ``repeat`` calls of ``fn()``, in order (their spread
    says how much other load disturbed them)."""
    seconds = []
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        fn()
        seconds.append(time.perf_counter() - start)
    return seconds


def best_of(fn: Callable[[], Any], repeat: int = 3) -> float:
    """Best wall-clock seconds of ``repeat`` calls (the least disturbed by other load)."""
    return min(timed_calls(fn, repeat))


def _cpu_attention_formulas() -> dict[Any, Any]:
    """Formulas for the CPU flash-attention ops, which ``FlopCounterMode`` has none for.

    ``scaled_dot_product_attention`` on CPU dispatches to
    ``aten._scaled_dot_product_flash_attention_for_cpu``, which torch's registry (2.13) lacks,
    so without these every attention of a CPU run counts as 0 FLOPs. The counts are torch's
    own formulas for the other SDPA backends (``sdpa_flop_count``: 2·B·H·Nq·Nk·(Dqk + Dv),
    the two batched matmuls), the same as an explicit ``q @ kᵀ``, ``softmax``, ``@ v`` counts.
    """
    import torch
    from torch.utils import flop_counter

    aten = torch.ops.aten
    formulas: dict[Any, Any] = {}
    forward = getattr(aten, "_scaled_dot_product_flash_attention_for_cpu", None)
    if forward is not None and forward not in flop_counter.flop_registry:

        def sdpa_cpu(query, key, value, *args: Any, out_shape: Any = None, **kw: Any) -> int:
            return flop_counter.sdpa_flop_count(query, key, value)

        formulas[forward] = sdpa_cpu
    backward = getattr(aten, "_scaled_dot_product_flash_attention_for_cpu_backward", None)
    if backward is not None and backward not in flop_counter.flop_registry:

        def sdpa_cpu_backward(grad_out, query, key, value, *args: Any, **kw: Any) -> int:
            return flop_counter.sdpa_backward_flop_count(grad_out, query, key, value)

        formulas[backward] = sdpa_cpu_backward
    return formulas


def count_flops(fn: Callable[[], Any]) -> int:
    """Floating-point operations of one ``fn()`` call, counted by ``FlopCounterMode``.

    Only the ops the counter has formulas for (matmul, conv, attention and their backward
    passes, run inside the call through autograd) are counted; elementwise ops are not, so the
    figure is a lower bound. CPU attention is counted too (:func:`_cpu_attention_formulas`).
    Counting slows the call: run it on its own, never timed.
    """
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False, custom_mapping=_cpu_attention_formulas())
    if hasattr(counter, "mod_tracker"):
        # The counter's per-module breakdown (torch's ModuleTracker) hooks every module's
        # inputs that require grad, which fails on a no-grad view of a parameter (the DPF's
        # latents) and around autograd.grad (pytorch/pytorch#131753). Only the total is needed:
        # count everything under "Global" alone. The counted ops are unchanged.
        counter.mod_tracker = _GlobalOnly()
    with counter:
        fn()
    return int(counter.get_total_flops())


class _GlobalOnly:
    """Stand-in for ``FlopCounterMode``'s module tracker: no hooks, one parent, "Global"."""

    parents = frozenset({"Global"})

    def __enter__(self) -> _GlobalOnly:
        return self

    def __exit__(self, *args: Any) -> None:
        return None


def matmul_flops(n: int) -> int:
    """FLOPs of one dense ``n x n`` by ``n x n`` matmul: ``n^3`` multiply-adds = ``2 n^3``."""
    return 2 * n**3


def matmul_reference(
    n: int = 1024, repeat: int = 5, warmup: int = 2, device: str = "cpu"
) -> dict[str, Any]:
    """Achieved FLOP/s of a dense float32 ``n x n`` matmul at ``torch.get_num_threads()``.

    The machine's practical compute limit, measured in the caller's run: best of ``repeat``
    timed calls after ``warmup`` untimed ones.
    """
    import torch

    gen = torch.Generator().manual_seed(0)
    a = torch.randn(n, n, generator=gen).to(device)
    b = torch.randn(n, n, generator=gen).to(device)
    out = torch.empty(n, n, device=device)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)

    def call() -> None:
        torch.mm(a, b, out=out)
        sync()

    for _ in range(warmup):
        call()
    seconds = best_of(call, repeat)
    flops = matmul_flops(n)
    return {
        "n": n,
        "dtype": "float32",
        "device": device,
        "threads": torch.get_num_threads(),
        "flops": flops,
        "seconds": seconds,
        "flop_per_s": flops / seconds,
    }


def fraction_of_matmul(flop_per_s: float | None, reference: dict[str, Any] | None) -> float | None:
    """``flop_per_s`` as a share of ``reference["flop_per_s"]`` (None when either is missing)."""
    if flop_per_s is None or not reference:
        return None
    return flop_per_s / reference["flop_per_s"]


def combined_reference(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """The better of two matmul references timed before and after a benchmark's work, with
    both rates kept (``flop_per_s_before``, ``flop_per_s_after``) to show a change of load."""
    best = max(before, after, key=lambda r: r["flop_per_s"])
    return {
        **best,
        "flop_per_s_before": before["flop_per_s"],
        "flop_per_s_after": after["flop_per_s"],
    }


def add_fractions(rows: list[dict[str, Any]], reference: dict[str, Any]) -> None:
    """Set each row's ``fraction_of_matmul`` from its ``flop_per_s`` (None stays None)."""
    for row in rows:
        row["fraction_of_matmul"] = fraction_of_matmul(row["flop_per_s"], reference)
