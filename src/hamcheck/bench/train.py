"""``hamcheck bench train``: training throughput of the HNN, DPF and Transformer recipes.

Each model kind trains with a preset's recipe (``cpu`` by default: architecture, batch size,
optimiser) on a small synthetic dataset, through the training code itself
(:func:`~hamcheck.train.hnn.train_hnn`, :func:`~hamcheck.train.diffusion_training.train_diffusion`;
no checkpoint is written). The first ``warmup`` optimiser steps are not timed; the next
``steps`` are, each by the training loop's own per-step clock (batch draw, forward, backward,
clipping, AdamW and, for the diffusion models, the EMA update; not the HNN's per-epoch
validation). The data are smooth random sinusoids: a step's cost depends on the shapes, not on
the values, so no simulator is needed.

Per kind: ``steps_per_s``; ``samples_per_s`` (states for the HNN, trajectories for the
diffusion models); ``flops_per_step``, the mean over the timed steps of each step's FLOPs,
counted by ``torch.utils.flop_counter.FlopCounterMode`` after the loop on copies of the model
(:mod:`hamcheck.train.throughput`; a DPF step's count depends on its N_q and N_c); the
achieved ``flop_per_s``; and ``fraction_of_matmul``, its share of a dense float32 matmul's
FLOP/s (``matmul_reference``) timed in the same run at the same torch threads, before and
after the kinds (the better of the two is the reference). Elementwise ops are not counted, so
``flop_per_s`` and the fraction are lower bounds.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np

from hamcheck.bench.timing import FLOP_COUNTER, load_average, machine, matmul_reference
from hamcheck.flops import add_fractions, combined_reference

KINDS = ("hnn", "dpf", "transformer")
DT = 2e-4  # the arms' time step


def synthetic(n: int, length: int, dof: int, seed: int = 0) -> Any:
    """``n`` smooth trajectories of ``length`` rows: random sinusoids in q, p and τ."""
    from hamcheck.types import Trajectories

    rng = np.random.default_rng(seed)
    t = np.arange(length) * DT

    def waves(scale: float) -> np.ndarray:
        amp = rng.uniform(0.2, 1.0, (n, 1, dof)) * scale
        freq = rng.uniform(1.0, 5.0, (n, 1, dof))  # Hz: a fraction of a cycle to a few
        phase = rng.uniform(0, 2 * np.pi, (n, 1, dof))
        return amp * np.sin(2 * np.pi * freq * t[None, :, None] + phase)

    return Trajectories(q=waves(1.0), p=waves(0.5), tau=waves(2.0), dt=DT)


def _hnn_trajectories(preset: Any, length: int, timed: int) -> int:
    """Trajectories whose training split fills ``timed`` full batches in the first epoch."""
    per_trajectory = math.ceil((length - 2) / preset.time_stride)
    n_train = math.ceil(timed * preset.batch_size / per_trajectory)
    n = n_train + 1
    while n - min(n - 1, max(1, round(n * preset.val_fraction))) < n_train:
        n += 1
    return n


def _train(kind: str, preset_name: str, steps: int, warmup: int, length: int, dof: int,
           flops: bool) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """(the training's StepLog, facts about the run) for ``warmup + steps`` optimiser steps."""
    from hamcheck.train.presets import get_preset

    preset = get_preset(kind, preset_name)
    timed = warmup + steps
    if kind == "hnn":
        from hamcheck.train.hnn import train_hnn

        traj = synthetic(_hnn_trajectories(preset, length, timed), length, dof)
        result = train_hnn(traj, preset, seed=0, epochs=1, flops=flops, matmul_reference=False)
        batch, samples = preset.batch_size, "states"
        parameters = sum(p.numel() for p in result.model.parameters())
    else:
        from hamcheck.train.diffusion_training import train_diffusion

        length = max(length, getattr(preset, "length", 0))
        traj = synthetic(16, length, dof)
        result = train_diffusion(
            traj, preset, steps=timed, progress=False, flops=flops, matmul_reference=False
        )
        batch, samples = preset.training.batch_size, "trajectories"
        parameters = result.config["parameters"]
    facts = {
        "batch_size": batch,
        "samples": samples,
        "parameters": parameters,
        "data": {"n": traj.n, "length": traj.length, "dof": dof, "kind": "synthetic"},
    }
    return result.steps, facts


def run(
    kinds: tuple[str, ...] = KINDS,
    preset: str = "cpu",
    steps: int = 20,
    warmup: int = 2,
    length: int = 1000,
    dof: int = 2,
    threads: int | None = None,
    flops: bool = True,
    matmul_n: int = 1024,
    progress: bool = True,
) -> dict[str, Any]:
    """All figures as one JSON-ready dict (see the module docstring)."""
    import torch

    from hamcheck.train.throughput import summarise

    unknown = set(kinds) - set(KINDS)
    if unknown:
        from hamcheck.errors import InputError

        raise InputError(f"unknown kinds {sorted(unknown)}; choose from {', '.join(KINDS)}")
    if threads:
        torch.set_num_threads(threads)
    load_start = load_average()
    reference_before = matmul_reference(matmul_n)
    rows = []
    for kind in kinds:
        start = time.perf_counter()
        log, facts = _train(kind, preset, steps, warmup, length, dof, flops)
        if len(log) < warmup + steps:  # not expected: the data are sized for it
            raise RuntimeError(f"{kind}: {len(log)} steps trained, {warmup + steps} asked for")
        record = summarise(log, None, start=warmup, stop=warmup + steps)
        row = {
            "kind": kind,
            "preset": preset,
            **facts,
            "warmup": warmup,
            **{k: record[k] for k in ("steps", "seconds", "steps_per_s", "samples_per_s",
                                      "samples_per_step", "flops_per_step", "flop_per_s")},
            "wall_s": time.perf_counter() - start,
        }  # fmt: skip
        rows.append(row)
        if progress:
            gflops = f" {row['flop_per_s'] / 1e9:8.3f} GFLOP/s" if flops else ""
            print(
                f"{kind:>11} {row['steps_per_s']:8.2f} steps/s "
                f"{row['samples_per_s']:10.0f} {row['samples']}/s{gflops}",
                file=sys.stderr,
            )
    reference_after = matmul_reference(matmul_n)
    reference = combined_reference(reference_before, reference_after)
    add_fractions(rows, reference)
    return {
        "benchmark": "training throughput per model kind",
        "preset": preset,
        "steps": steps,
        "warmup": warmup,
        "dof": dof,
        "torch_threads": torch.get_num_threads(),
        "machine": machine(),
        "flop_counter": FLOP_COUNTER if flops else None,
        "matmul_reference": reference,
        "load_average_1min_start": load_start,
        "load_average_1min_end": load_average(),
        "rows": rows,
    }
