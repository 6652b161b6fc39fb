"""Analytic ∂H (Pinocchio) on 100 x 1000 states: batched vs a naive per-state loop.

Run ``python benchmarks/bench_oracle.py`` from the repository root; the same as ``hamcheck bench oracle --json``.
"""

import json

from hamcheck.bench.oracle import run

if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
