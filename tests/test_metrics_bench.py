"""The metrics benchmark (`hamcheck bench metrics` and its script) runs at tiny sizes and
computes the same numbers in all three ways. No timing assertions."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--n", "3", "--length", "30", "--per-state", "2", "--repeat", "1", "--width", "8",
        "--matmul-n", "64"]  # fmt: skip


def _check(out: dict) -> None:
    assert out["n"] == 3 and out["length"] == 30 and out["dof"] == 3
    for block in ("pinocchio", "torch_mlp"):
        r = out[block]
        assert r["vectorised_traj_per_s"] > 0 and r["per_state_loop_trajectories"] == 2
        assert set(r["meets_10x"]) == {"vs_per_trajectory_loop", "vs_per_state_loop"}
        tol = 1e-12 if block == "pinocchio" else 1e-4  # the MLP runs in float32
        assert r["max_rel_diff_per_trajectory_loop"] < tol
        assert r["max_rel_diff_per_state_loop"] < tol
        assert r["vectorised_states_per_s"] == pytest.approx(30 * r["vectorised_traj_per_s"])
    # The torch MLP's efficiency against the same run's matmul; Pinocchio has no torch FLOPs.
    r, ref = out["torch_mlp"], out["matmul_reference"]
    assert isinstance(r["flops"], int) and r["flops"] > 0
    assert r["flop_per_s"] == pytest.approx(r["flops"] / r["vectorised_s"])
    assert r["fraction_of_matmul"] == pytest.approx(r["flop_per_s"] / ref["flop_per_s"])
    assert ref["n"] == 64 and ref["threads"] == r["torch_threads"] and ref["dtype"] == "float32"
    assert "elementwise ops not counted" in out["flop_counter"]
    assert "flops" not in out["pinocchio"]


@pytest.mark.slow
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


def test_torch_mlp_flops_are_exactly_linear_in_the_trajectories():
    """What lets the benchmark count the vectorised call on one trajectory and scale it."""
    torch = pytest.importorskip("torch")
    import numpy as np

    import hamcheck.metrics.torch_backend as mt
    from hamcheck.bench.metrics import separable_mlp
    from hamcheck.flops import count_flops

    rng = np.random.default_rng(0)
    q, p, tau = (torch.tensor(rng.normal(size=(3, 30, 3)), dtype=torch.float32) for _ in "qpt")
    H = mt.AutogradHamiltonian(separable_mlp(3, width=8, depth=2, dtype=torch.float32))
    batch = mt.TensorTrajectories(q, p, tau, 2e-4)
    one = mt.TensorTrajectories(q[:1], p[:1], tau[:1], 2e-4)
    with torch.no_grad():
        single = count_flops(lambda: mt.hamres_robust(one, H))
        assert single > 0
        assert count_flops(lambda: mt.hamres_robust(batch, H)) == 3 * single
