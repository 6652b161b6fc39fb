"""Per-trajectory latency of HNN rollout (the paper's Figure 4 baseline).

    python benchmarks/bench_latency.py [--checkpoint hnn.pt | --preset cpu] [--length 1000]
        [--batches 1,4,16,64,256] [--integrator symplectic-euler] [--repeats 3]
        [--backends auto] [--kinetic mlp] [--dof 2] [--per-step-length 200 | --no-per-step]
        [--device cpu] [--threads N] [--out latency.json]

Without a checkpoint, a freshly initialised HNN of the preset's architecture is timed
(latency depends on the architecture, not on the weights). One warm-up rollout runs before
timing, as in the paper ("only start to record ... when running is stable"). ``rows`` time
``rollout(..., backend=B)`` for each B of ``--backends`` (default "auto": the fused path for
an HNN; "autograd,auto" times the reference too, batch by batch in the same run, and names
each row's series by its ``method``).

``per_step``: the per-step cost at batch 1, where it is all overhead (Python, dispatch,
autograd), for the autograd reference and the fused path (its TorchScript route and the same
code run by Python), every integrator, measured in the same run (interleaved, best of
``--per-step-repeats``), with the ratios, the FLOPs counted per step
(``torch.utils.flop_counter``: matmuls only) and the FLOP/s they reach against a dense
float32 matmul timed in the same run at the same threads. The load average at the start and
the end is recorded: the ratios carry over between machines, the absolute times only between
equally loaded ones. Prints JSON.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from functools import partial
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hamcheck.bench.timing import FLOP_COUNTER, count_flops, matmul_reference
from hamcheck.files import atomic_write_json, json_text
from hamcheck.generators.hnn_rollout import BACKENDS, INTEGRATORS, fused_applies, rollout
from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN, load_hnn
from hamcheck.nn.hnn_fused import available_route
from hamcheck.train.presets import get_preset

PER_STEP_BACKENDS = ("autograd", "fused", "fused-eager")


def _model(args) -> tuple[SeparableHNN, str]:
    if args.checkpoint:
        model, _ = load_hnn(args.checkpoint)
        return model, f"checkpoint {args.checkpoint}"
    preset = get_preset("hnn", args.preset)
    torch.manual_seed(0)
    kinetic = args.kinetic or preset.kinetic
    arch = HNNArchitecture(dof=args.dof, width=preset.width, depth=preset.depth, kinetic=kinetic)
    return SeparableHNN(arch).eval(), f"untrained {args.preset} architecture"


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _inputs(model, batch, length, device):
    dof = model.arch.dof
    g = torch.Generator().manual_seed(batch)
    q0 = torch.rand(batch, dof, generator=g, dtype=torch.float64).to(device) - 0.5
    p0 = torch.rand(batch, dof, generator=g, dtype=torch.float64).to(device) - 0.5
    tau = torch.zeros(batch, length, dof, dtype=torch.float64, device=device)
    return q0, p0, tau


def _timed(fn, device) -> float:
    _sync(device)
    t0 = time.perf_counter()
    fn()
    _sync(device)
    return time.perf_counter() - t0


def time_rollout(model, batch, length, integrator, device, repeats, backend="auto") -> list[float]:
    q0, p0, tau = _inputs(model, batch, length, device)
    rollout(model, q0, p0, tau[:, : min(length, 20)], 2e-4, integrator, backend=backend)  # warm-up
    return [
        _timed(lambda: rollout(model, q0, p0, tau, 2e-4, integrator, backend=backend), device)
        for _ in range(repeats)
    ]


def per_step(model, length, repeats, device) -> dict:
    """ms per step at batch 1 for each backend and integrator, same run, interleaved."""
    q0, p0, tau = _inputs(model, 1, length, device)
    reference = matmul_reference(device=device)
    out: dict = {
        "batch": 1,
        "length": length,
        "repeats": repeats,
        "fused_route": available_route(),
        "flop_counter": FLOP_COUNTER,
        "matmul_reference": reference,
        "integrators": {},
    }
    for integrator in INTEGRATORS:
        best = {}
        for backend in PER_STEP_BACKENDS:  # warm-up (and the one-off TorchScript compile)
            rollout(model, q0, p0, tau[:, :20], 2e-4, integrator, backend=backend)
            best[backend] = float("inf")
        for _ in range(repeats):
            for backend in PER_STEP_BACKENDS:
                call = partial(rollout, model, q0, p0, tau, 2e-4, integrator, backend=backend)
                best[backend] = min(best[backend], _timed(call, device))
        steps = length - 1
        short = tau[:, :11]  # counting slows the call: 10 steps, never timed
        row: dict = {"ms_per_step": {b: 1e3 * t / steps for b, t in best.items()}}
        row["autograd_over_fused"] = best["autograd"] / best["fused"]
        row["autograd_over_fused_eager"] = best["autograd"] / best["fused-eager"]
        row["fused_eager_over_fused"] = best["fused-eager"] / best["fused"]
        row["flops_per_step"] = {}
        row["flop_per_s"] = {}
        row["share_of_matmul"] = {}
        for backend in ("autograd", "fused"):
            call = partial(rollout, model, q0, p0, short, 2e-4, integrator, backend=backend)
            flops = count_flops(call) / 10
            rate = flops / (best[backend] / steps)
            row["flops_per_step"][backend] = flops
            row["flop_per_s"][backend] = rate
            row["share_of_matmul"][backend] = rate / reference["flop_per_s"]
        out["integrators"][integrator] = row
        ms = row["ms_per_step"]
        print(
            f"per step, batch 1, {integrator}: autograd {ms['autograd']:.4f} ms, fused "
            f"{ms['fused']:.4f} ms ({out['fused_route']}), fused-eager {ms['fused-eager']:.4f}"
            f" ms; autograd / fused = {row['autograd_over_fused']:.1f}",
            file=sys.stderr,
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--dof", type=int, default=2)
    ap.add_argument("--length", type=int, default=1000)
    ap.add_argument("--batches", default="1,4,16,64,256")
    ap.add_argument("--integrator", default="symplectic-euler")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backends", default="auto", help=f"what the rows time: {', '.join(BACKENDS)}")
    ap.add_argument("--kinetic", help="kinetic form of the untrained model (default: preset's)")
    ap.add_argument("--per-step-length", type=int, default=200)
    ap.add_argument("--per-step-repeats", type=int, default=5)
    ap.add_argument("--no-per-step", action="store_true", help="skip the batch-1 comparison")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    load_start = os.getloadavg()
    model, what = _model(args)
    model = model.to(args.device)
    one = _inputs(model, 1, 2, args.device)
    backends = args.backends.split(",")
    if not set(backends) <= set(BACKENDS):
        ap.error(f"--backends: choose from {', '.join(BACKENDS)}")
    fused = fused_applies(model, *one)
    gradient = {
        b: f"fused ({available_route() if b != 'fused-eager' else 'eager'})"
        if b != "autograd" and fused
        else "autograd"
        for b in backends
    }
    rows = []
    for batch in (int(b) for b in args.batches.split(",")):
        for backend in backends:
            times = time_rollout(
                model, batch, args.length, args.integrator, args.device, args.repeats, backend
            )
            best = min(times)
            row = {
                "batch": batch,
                "backend": backend,
                "gradient": gradient[backend],
                "seconds_best": best,
                "seconds_all": times,
                "ms_per_trajectory": 1e3 * best / batch,
                "ms_per_step": 1e3 * best / (args.length - 1),
                "steps_per_second": batch * (args.length - 1) / best,
            }
            if len(backends) > 1:  # one series per backend in the latency figure
                row["method"] = f"hnn-rollout ({gradient[backend]})"
            rows.append(row)
            print(
                f"batch {batch}, {gradient[backend]}: {1e3 * best / batch:.2f} ms/trajectory",
                file=sys.stderr,
            )
    device_name = (
        torch.cuda.get_device_name(args.device)
        if args.device.startswith("cuda")
        else platform.processor() or platform.machine()
    )
    steps = None
    if not args.no_per_step and fused:
        steps = per_step(model, args.per_step_length, args.per_step_repeats, args.device)
    result = {
        "benchmark": "hnn-rollout latency",
        "model": what,
        "architecture": model.arch.to_dict(),
        "model_dtype": str(model.dtype),
        "integrator": args.integrator,
        "backends": backends,
        "length": args.length,
        "repeats": args.repeats,
        "device": args.device,
        "device_name": device_name,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "rows": rows,
        "per_step": steps,
    }
    if args.out:
        atomic_write_json(args.out, result)
    print(json_text(result), end="")


if __name__ == "__main__":
    main()
