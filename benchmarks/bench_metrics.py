"""Robust HamRes: vectorised vs per-trajectory and per-state loops; prints one JSON object.

The implementation is :mod:`hamcheck.bench.metrics` (the same as `hamcheck bench metrics
--json`); this script only forwards its options.

    PYTHONPATH=src python benchmarks/bench_metrics.py [--n 1000 --length 1000 --per-state 10]
"""

from __future__ import annotations

import argparse
import json

from hamcheck.bench.metrics import run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--length", type=int, default=1000)
    ap.add_argument("--arm", default="3dof")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--per-state", type=int, default=10)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--depth", type=int, default=2)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--skip-torch", action="store_true")
    ap.add_argument("--no-flops", action="store_true")
    ap.add_argument("--matmul-n", type=int, default=1024)
    args = ap.parse_args()
    backends = ("pinocchio",) if args.skip_torch else ("pinocchio", "torch_mlp")
    result = run(
        n=args.n, length=args.length, arm=args.arm, repeat=args.repeat,
        per_state=args.per_state, width=args.width, depth=args.depth, dtype=args.dtype,
        backends=backends, flops=not args.no_flops, matmul_n=args.matmul_n,
    )  # fmt: skip
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
