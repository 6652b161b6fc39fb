"""The metrics benchmark script runs and reports consistent vectorised and loop results."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_bench_metrics_smoke():
    pytest.importorskip("torch")
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "bench_metrics.py"),
            "--n",
            "6",
            "--length",
            "30",
            "--repeat",
            "1",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    for block in ("numpy_quadratic", "torch_mlp"):
        assert out[block]["vectorised_traj_per_s"] > 0
        # the vectorised call and the loop compute the same numbers
        assert out[block]["max_rel_diff_vectorised_vs_loop"] < 1e-5
