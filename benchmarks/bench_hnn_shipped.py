"""The shipped HNNs' rollouts, timed per step at batch 1, fused against autograd.

    python benchmarks/bench_hnn_shipped.py [--length 500] [--repeats 7] [--threads 1]
        [--integrator symplectic-euler] [--out shipped.json]

The 2dof HNN (kinetic "mlp", features ẑ_q) and the 3dof one (kinetic "quadratic", features
"trig") from src/hamcheck/assets, float32 models with float64 states, the torques linear
between rows (the generator's default), in the same run: each route's rollout once per
repeat, interleaved, after an untimed warm-up; the best repeat counts, by the wall clock and
by the process's CPU time (which a shared machine disturbs less). Each fused trajectory is
compared with its autograd reference (``max_abs_diff``: 0 means bit for bit). Prints JSON.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hamcheck.files import atomic_write_json, json_text
from hamcheck.generators.hnn_rollout import fused_applies, rollout
from hamcheck.nn.hnn import load_hnn
from hamcheck.nn.hnn_fused import available_route

ASSETS = Path(__file__).resolve().parents[1] / "src" / "hamcheck" / "assets"
CLOCKS = ("wall", "cpu")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--integrator", default="symplectic-euler")
    ap.add_argument("--out")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_start = os.getloadavg()
    runs, info = {}, {}
    for arm in ("2dof", "3dof"):
        model, _ = load_hnn(ASSETS / arm / "hnn.pt", arm=arm)
        d = model.arch.dof
        g = torch.Generator().manual_seed(1)
        q0 = torch.rand(1, d, generator=g, dtype=torch.float64) - 0.5
        p0 = 0.1 * (torch.rand(1, d, generator=g, dtype=torch.float64) - 0.5)
        tau = 0.1 * torch.randn(1, args.length, d, generator=g, dtype=torch.float64)
        info[arm] = {
            "architecture": model.arch.to_dict(),
            "fused": fused_applies(model, q0, p0, tau),
        }
        for backend in ("auto", "autograd"):
            runs[arm, backend] = lambda m=model, x=(q0, p0, tau), b=backend: rollout(
                m, *x, 2e-4, args.integrator, "linear", backend=b
            )
    outputs = {key: fn() for key, fn in runs.items()}  # warm-up (and TorchScript's compile)
    # wall time, and the process's CPU time: on a shared machine the time this process waits
    # for a core counts in the first only
    best = {clock: dict.fromkeys(runs, float("inf")) for clock in CLOCKS}
    for _ in range(args.repeats):
        for key, fn in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            t1, c1 = time.perf_counter(), time.process_time()
            best["wall"][key] = min(best["wall"][key], t1 - t0)
            best["cpu"][key] = min(best["cpu"][key], c1 - c0)
    steps = args.length - 1
    ms = {clock: {key: 1e3 * t / steps for key, t in b.items()} for clock, b in best.items()}
    for arm in info:
        ref, got = outputs[arm, "autograd"], outputs[arm, "auto"]
        info[arm]["max_abs_diff"] = max(
            float((a - b).abs().max()) for a, b in zip(ref, got, strict=True)
        )
        info[arm]["ms_per_step"] = {
            clock: {"fused": ms[clock][arm, "auto"], "autograd": ms[clock][arm, "autograd"]}
            for clock in CLOCKS
        }
    ratio = {clock: ms[clock]["3dof", "auto"] / ms[clock]["2dof", "auto"] for clock in CLOCKS}
    result = {
        "benchmark": "shipped hnn-rollout per step",
        "integrator": args.integrator,
        "batch": 1,
        "length": args.length,
        "repeats": args.repeats,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "fused_route": available_route(),
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "arms": info,
        "fused_3dof_over_2dof": ratio,
    }
    for clock in CLOCKS:
        cells = ", ".join(
            f"{arm} fused {ms[clock][arm, 'auto']:.4f} autograd {ms[clock][arm, 'autograd']:.4f}"
            for arm in info
        )
        print(f"{clock} ms/step: {cells}; fused 3dof/2dof x{ratio[clock]:.2f}", file=sys.stderr)
    print(f"max |diff| vs autograd: {[info[a]['max_abs_diff'] for a in info]}", file=sys.stderr)
    if args.out:
        atomic_write_json(args.out, result)
    print(json_text(result), end="")


if __name__ == "__main__":
    main()
