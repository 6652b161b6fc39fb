"""The metrics benchmark (`hamcheck bench metrics` and its script) runs at tiny sizes and
computes the same numbers in all three ways. No timing assertions."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--n", "3", "--length", "30", "--per-state", "2", "--repeat", "1", "--width", "8"]


def _check(out: dict) -> None:
    assert out["n"] == 3 and out["length"] == 30 and out["dof"] == 3
    for block in ("pinocchio", "torch_mlp"):
        r = out[block]
        assert r["vectorised_traj_per_s"] > 0 and r["per_state_loop_trajectories"] == 2
        assert set(r["meets_10x"]) == {"vs_per_trajectory_loop", "vs_per_state_loop"}
        tol = 1e-12 if block == "pinocchio" else 1e-4  # the MLP runs in float32
        assert r["max_rel_diff_per_trajectory_loop"] < tol
        assert r["max_rel_diff_per_state_loop"] < tol


def test_bench_metrics_cli(cli):
    pytest.importorskip("torch")
    res = cli("bench", "metrics", *TINY, "--json")
    assert res.returncode == 0, res.stderr
    _check(json.loads(res.stdout))


def test_bench_metrics_script():
    pytest.importorskip("torch")
    res = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_metrics.py"), *TINY],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    _check(json.loads(res.stdout))
