"""``hamcheck bench latency``: per-trajectory latency vs batch size (the paper's Figure 4).

DPF with none / gradient / SNIS guidance, the Transformer baseline and HNN rollout, timed in
one run on one machine. Networks are freshly initialised at a preset's architecture: latency
depends on the architecture, not on the weights. The guidance energy is an HNN of the
``hnn_preset`` architecture, as in the paper. Each cell gets one untimed warm-up call ("only
start to record ... when running is stable") and the best of ``repeat`` timed calls.

Throughput, to read a CPU figure against the machine's limit: per cell ``trajectories_per_s``
(batch / best seconds); the ``flops`` of one call, counted by
``torch.utils.flop_counter.FlopCounterMode`` on one extra untimed batch-1 call of the same code
path (the guidance's autograd backward included) and multiplied by the batch; the achieved
``flop_per_s``; and its ``fraction_of_matmul``, the share of a dense float32 matmul's FLOP/s
(``matmul_reference``) measured in the same run at the same torch threads, before and after
the cells (the better of the two is the reference). The counter omits elementwise ops, so
``flop_per_s`` and the fraction are lower bounds; CPU attention is counted
(:func:`hamcheck.bench.timing.count_flops`; before 2026-12-15 it counted 0). What limits the
fraction, op by op: ``benchmarks/bench_sampler_ceiling.py`` and docs/benchmarks.md.
"""

from __future__ import annotations

import resource
import sys
from functools import partial
from typing import Any

import numpy as np

from hamcheck.bench.timing import (
    FLOP_COUNTER,
    best_of,
    count_flops,
    machine,
    matmul_reference,
)
from hamcheck.flops import add_fractions, combined_reference

METHODS = ("dpf-none", "dpf-gradient", "dpf-snis", "transformer", "hnn-rollout")


def _peak_rss_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def _build(preset: str, hnn_preset: str, dof: int, m: int, device: str) -> dict[str, Any]:
    import torch

    from hamcheck.generators.dpf import DPF
    from hamcheck.generators.hnn_rollout import rollout
    from hamcheck.generators.transformer import TransformerDiffusion
    from hamcheck.guidance.gradient import GradientGuidance
    from hamcheck.guidance.snis import SNISGuidance
    from hamcheck.nn.diffusion_model import DiffusionModel
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN
    from hamcheck.train.presets import get_preset
    from hamcheck.types import SampleRequest

    torch.manual_seed(0)
    hp = get_preset("hnn", hnn_preset)
    hnn = (
        SeparableHNN(HNNArchitecture(dof=dof, width=hp.width, depth=hp.depth, kinetic=hp.kinetic))
        .eval()
        .to(device)
    )
    nets = {
        kind: DiffusionModel(kind, get_preset(kind, preset).architecture(dof, dof), dof, 2e-4)
        for kind in ("dpf", "transformer")
    }
    dpf = DPF(nets["dpf"], device=device)
    transformer = TransformerDiffusion(nets["transformer"], device=device)
    guidance = {
        "dpf-none": None,
        "dpf-gradient": GradientGuidance(hnn),
        "dpf-snis": SNISGuidance(hnn, m=m),
    }

    def request(batch: int, length: int) -> SampleRequest:
        rng = np.random.default_rng(batch)
        q0 = rng.uniform(-1, 1, (batch, dof))
        return SampleRequest(None, q0, 0 * q0, np.zeros((batch, length, dof)), 2e-4, seed=0)

    def call(method: str, batch: int, length: int) -> None:
        if method == "hnn-rollout":
            q0 = torch.zeros(batch, dof, dtype=torch.float64, device=device)
            tau = torch.zeros(batch, length, dof, dtype=torch.float64, device=device)
            rollout(hnn, q0, q0.clone(), tau, 2e-4)
        elif method == "transformer":
            transformer.sample(request(batch, length), None)
        else:
            dpf.sample(request(batch, length), guidance[method])
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    return {"call": call, "transformer_length": nets["transformer"].arch.length}


def run(
    batches: tuple[int, ...] = (1, 4, 16, 64, 256),
    lengths: tuple[int, ...] = (100, 1000),
    methods: tuple[str, ...] = METHODS,
    preset: str = "cpu",
    hnn_preset: str = "cpu",
    dof: int = 2,
    m: int = 4,
    repeat: int = 1,
    device: str = "cpu",
    threads: int | None = None,
    progress: bool = True,
    flops: bool = True,
    matmul_n: int = 1024,
) -> dict[str, Any]:
    import torch

    if threads:
        torch.set_num_threads(threads)
    unknown = set(methods) - set(METHODS)
    if unknown:
        from hamcheck.errors import InputError

        raise InputError(f"unknown methods {sorted(unknown)}; choose from {', '.join(METHODS)}")
    built = _build(preset, hnn_preset, dof, m, device)
    reference_before = matmul_reference(matmul_n, device=device)
    rows = []
    per_trajectory: dict[tuple[str, int], int] = {}  # counted FLOPs of one trajectory
    for length in lengths:
        for method in methods:
            if method == "transformer" and length > built["transformer_length"]:
                continue
            built["call"](method, 1, length)  # warm-up
            for batch in batches:
                best = best_of(partial(built["call"], method, batch, length), repeat)
                row = {
                    "method": method, "length": length, "batch": batch, "seconds": best,
                    "ms_per_trajectory": 1e3 * best / batch, "peak_rss_gib": _peak_rss_gib(),
                    "trajectories_per_s": batch / best,
                }  # fmt: skip
                # Counted on its own untimed call of the same path at batch 1, then times the
                # batch (each trajectory's work is independent: the count is exactly linear in
                # the batch, tests/test_bench_throughput.py): no counting overhead in
                # ``seconds``, and one counted call per (method, length), not per cell.
                if flops and (method, length) not in per_trajectory:
                    per_trajectory[method, length] = count_flops(
                        partial(built["call"], method, 1, length)
                    )
                count = per_trajectory[method, length] * batch if flops else None
                row["flops"] = count
                row["flop_per_s"] = count / best if count is not None else None
                rows.append(row)
                if progress:
                    gflops = f"{row['flop_per_s'] / 1e9:8.3f} GFLOP/s" if flops else ""
                    print(
                        f"{method:>13} T={length:<5} B={batch:<4} "
                        f"{row['ms_per_trajectory']:9.2f} ms/traj "
                        f"{row['trajectories_per_s']:10.2f} traj/s {gflops}",
                        file=sys.stderr,
                    )
    reference_after = matmul_reference(matmul_n, device=device)
    reference = combined_reference(reference_before, reference_after)
    add_fractions(rows, reference)
    return {
        "benchmark": "latency per trajectory vs batch size",
        "preset": preset,
        "hnn_preset": hnn_preset,
        "dof": dof,
        "snis_m": m,
        "ddim_steps": 20,
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "machine": machine(),
        "flop_counter": FLOP_COUNTER if flops else None,
        "matmul_reference": reference,
        "rows": rows,
        "snis_vs_rollout": compare(rows, "dpf-snis", "hnn-rollout"),
    }


def compare(rows: list[dict], method: str, baseline: str) -> list[dict[str, Any]]:
    """Per (length, batch): ``method``'s latency over ``baseline``'s (< 1: method is faster)."""
    index = {(r["method"], r["length"], r["batch"]): r["ms_per_trajectory"] for r in rows}
    out = []
    for (name, length, batch), ms in index.items():
        base = index.get((baseline, length, batch))
        if name == method and base:
            out.append({"length": length, "batch": batch, "ratio": ms / base, "faster": ms < base})
    return out
