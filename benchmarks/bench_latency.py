"""Per-trajectory latency of HNN rollout (the paper's Figure 4 baseline).

    python benchmarks/bench_latency.py [--checkpoint hnn.pt | --preset cpu] [--length 1000]
        [--batches 1,4,16,64,256] [--integrator symplectic-euler] [--repeats 3]
        [--device cpu] [--threads N] [--out latency.json]

Without a checkpoint, a freshly initialised HNN of the preset's architecture is timed
(latency depends on the architecture, not on the weights). One warm-up rollout runs before
timing, as in the paper ("only start to record ... when running is stable"). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hamcheck.generators.hnn_rollout import rollout
from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN, load_hnn
from hamcheck.train.presets import get_preset


def _model(args) -> tuple[SeparableHNN, str]:
    if args.checkpoint:
        model, _ = load_hnn(args.checkpoint)
        return model, f"checkpoint {args.checkpoint}"
    preset = get_preset("hnn", args.preset)
    torch.manual_seed(0)
    arch = HNNArchitecture(dof=args.dof, width=preset.width, depth=preset.depth)
    return SeparableHNN(arch).eval(), f"untrained {args.preset} architecture"


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def time_rollout(model, batch, length, integrator, device, repeats) -> list[float]:
    dof = model.arch.dof
    g = torch.Generator().manual_seed(batch)
    q0 = torch.rand(batch, dof, generator=g, dtype=torch.float64).to(device) - 0.5
    p0 = torch.rand(batch, dof, generator=g, dtype=torch.float64).to(device) - 0.5
    tau = torch.zeros(batch, length, dof, dtype=torch.float64, device=device)
    rollout(model, q0, p0, tau[:, : min(length, 20)], 2e-4, integrator)  # warm-up
    times = []
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        rollout(model, q0, p0, tau, 2e-4, integrator)
        _sync(device)
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--dof", type=int, default=2)
    ap.add_argument("--length", type=int, default=1000)
    ap.add_argument("--batches", default="1,4,16,64,256")
    ap.add_argument("--integrator", default="symplectic-euler")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    model, what = _model(args)
    model = model.to(args.device)
    rows = []
    for batch in (int(b) for b in args.batches.split(",")):
        times = time_rollout(model, batch, args.length, args.integrator, args.device, args.repeats)
        best = min(times)
        rows.append(
            {
                "batch": batch,
                "seconds_best": best,
                "seconds_all": times,
                "ms_per_trajectory": 1e3 * best / batch,
                "steps_per_second": batch * (args.length - 1) / best,
            }
        )
        print(f"batch {batch}: {1e3 * best / batch:.2f} ms/trajectory", file=sys.stderr)
    device_name = (
        torch.cuda.get_device_name(args.device)
        if args.device.startswith("cuda")
        else platform.processor() or platform.machine()
    )
    result = {
        "benchmark": "hnn-rollout latency",
        "model": what,
        "architecture": model.arch.to_dict(),
        "model_dtype": str(model.dtype),
        "integrator": args.integrator,
        "length": args.length,
        "repeats": args.repeats,
        "device": args.device,
        "device_name": device_name,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "rows": rows,
    }
    text = json.dumps(result, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
