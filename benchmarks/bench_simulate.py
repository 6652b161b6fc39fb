"""Simulation throughput: batched native rollout vs a Python mj_step loop (same run).

Run ``python benchmarks/bench_simulate.py`` from the repository root; the same as ``hamcheck bench simulate --json``.
"""

import json

from hamcheck.bench.simulate import run

if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
