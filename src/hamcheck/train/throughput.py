"""Training throughput: optimiser steps per second, samples per second, and the FLOP/s the
steps achieved as a share of a dense float32 matmul timed in the same process.

The training loops time each optimiser step (the batch draw, forward, backward, clipping, the
optimizer and, for the diffusion models, the EMA update; not validation, progress bars or
checkpoint writes) into a :class:`StepLog`. After the loop, the FLOPs of the steps are counted
with ``torch.utils.flop_counter.FlopCounterMode`` on copies of the model and optimizer, once per
distinct step shape, never in the timed loop and without touching the training's state or
random streams. The counter has no formulas for elementwise ops (activations, norms, the
optimizer's update), so the FLOP figures are lower bounds. :func:`summarise` turns a log (or a
slice of one: ``hamcheck bench train``) into the reported record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hamcheck.flops import FLOP_COUNTER, fraction_of_matmul, matmul_reference

#: The matmul reference training runs at its end: small, so it costs well under a second.
REFERENCE_N, REFERENCE_REPEAT, REFERENCE_WARMUP = 512, 3, 1


@dataclass
class StepLog:
    """Per optimiser step of one training call: wall seconds, samples, counted FLOPs."""

    seconds: list[float] = field(default_factory=list)
    samples: list[int] = field(default_factory=list)
    flops: list[int] | None = None  # filled after the loop; None: not counted

    def add(self, seconds: float, samples: int) -> None:
        self.seconds.append(seconds)
        self.samples.append(samples)

    def __len__(self) -> int:
        return len(self.seconds)


def reference(device: str = "cpu") -> dict[str, Any]:
    """The float32 matmul FLOP/s at this process's torch threads (n = 512, best of 3)."""
    return matmul_reference(
        REFERENCE_N, repeat=REFERENCE_REPEAT, warmup=REFERENCE_WARMUP, device=device
    )


def summarise(
    log: StepLog, ref: dict[str, Any] | None, start: int = 0, stop: int | None = None
) -> dict[str, Any]:
    """The throughput record of steps ``start:stop`` of ``log``.

    ``flop_per_s`` = counted FLOPs of those steps / their seconds, ``flops_per_step`` their
    mean, ``fraction_of_matmul`` = ``flop_per_s / ref["flop_per_s"]`` (None without FLOPs or
    reference). With no steps (a resumed run that was already finished) the rates are None.
    """
    import torch

    seconds = log.seconds[start:stop]
    samples = log.samples[start:stop]
    total_s = sum(seconds)
    steps = len(seconds)
    rate = (lambda x: x / total_s) if steps and total_s > 0 else (lambda x: None)
    flops = sum(log.flops[start:stop]) if log.flops is not None and steps else None
    flop_per_s = rate(flops) if flops is not None else None
    return {
        "steps": steps,
        "seconds": total_s,
        "steps_per_s": rate(steps),
        "samples_per_s": rate(sum(samples)),
        "samples_per_step": sum(samples) / steps if steps else None,
        "flops_per_step": flops / steps if flops is not None else None,
        "flop_per_s": flop_per_s,
        "fraction_of_matmul": fraction_of_matmul(flop_per_s, ref),
        "flop_counter": FLOP_COUNTER if flops is not None else None,
        "matmul_reference": ref,
        "torch_threads": torch.get_num_threads(),
    }


def describe(record: dict[str, Any] | None, samples: str = "samples") -> str:
    """One phrase for a command's final line, e.g. ``3.1 epochs/s, 12.30 steps/s, 590
    trajectories/s, 0.456 GFLOP/s (1.20% of matmul)``."""
    if not record or record.get("steps_per_s") is None:
        return "no steps trained in this call"
    text = f"{record['epochs_per_s']:,.2f} epochs/s, " if record.get("epochs_per_s") else ""
    text += f"{record['steps_per_s']:,.2f} steps/s, {record['samples_per_s']:,.0f} {samples}/s"
    if record.get("flop_per_s") is not None:
        text += f", {record['flop_per_s'] / 1e9:.3f} GFLOP/s"
        if record.get("fraction_of_matmul") is not None:
            text += f" ({record['fraction_of_matmul']:.2%} of matmul)"
    return text
