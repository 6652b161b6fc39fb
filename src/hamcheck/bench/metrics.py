"""``hamcheck bench metrics``: robust HamRes, vectorised vs two loops, measured in one run.

Data: simulated trajectories of the 3dof arm (sinusoidal torques, RK4, seed 0), N x T x 3.
Two Hamiltonians:

* ``pinocchio``: the analytic oracle (:class:`~hamcheck.oracles.PinocchioHamiltonian`) through
  the numpy core :func:`hamcheck.metrics.hamres_robust`;
* ``torch_mlp``: a stand-in for the HNN with its shapes, H(q, p) = K([p, q]) + V(q) with two
  CELU MLPs (``depth`` hidden layers of ``width``), ∂H by autograd, through
  :func:`hamcheck.metrics.torch_backend.hamres_robust` under ``torch.no_grad``.

Three ways to compute the same [N] numbers, each timed in the same run:

* **vectorised**: one call on the whole batch (best of ``repeat``);
* **per-trajectory loop**: one metric call per trajectory, each vectorised over time (the
  trajectories are split beforehand, so only metric work is timed; best of ``repeat``);
* **per-state loop**: the naive implementation: per trajectory, smoothing and differences
  with numpy/scipy, then ∂H one state at a time (one ``grad`` call per state), pseudo-Huber and
  median. It is slow, so it is timed once on the first ``per_state`` trajectories only and
  reported per trajectory (the JSON says how many).

Every figure is wall-clock on whatever the machine is doing; the ratios are what carries over.

Efficiency of the vectorised call: ``vectorised_states_per_s`` (N x T / seconds) for both
Hamiltonians; for ``torch_mlp`` also its ``flops``, counted by
``torch.utils.flop_counter.FlopCounterMode`` on one untimed call on the first trajectory and
multiplied by N (each trajectory's work is independent: the count is exactly linear in N,
tests/test_metrics_bench.py), the achieved ``flop_per_s`` and its ``fraction_of_matmul``,
the share of a dense float32 matmul's FLOP/s (``matmul_reference``) timed in the same run at
the same torch threads, before and after the torch block (the better of the two). Elementwise
ops are not counted, so both are lower bounds. The Pinocchio oracle runs in C++ and numpy,
outside torch: the counter sees none of its operations, so it has no FLOP figure.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hamcheck.bench.timing import FLOP_COUNTER, count_flops, machine, matmul_reference
from hamcheck.metrics.residuals import DELTA, FLOOR, SMOOTH_SIGMA

TARGET_SPEEDUP = 10.0  # the target: vectorised vs loop


def _timed(fn, repeat: int) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def _max_rel(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def naive_per_state(
    traj: Any, grad_one, *, smooth_sigma=SMOOTH_SIGMA, delta=DELTA, floor=FLOOR
) -> np.ndarray:
    """Robust HamRes (scales 1) the straightforward way: ``grad_one(q_t, p_t)`` per state."""
    from scipy.ndimage import gaussian_filter1d

    scale = max(1.0, floor)
    out = np.empty(traj.n)
    for i in range(traj.n):
        q = gaussian_filter1d(traj.q[i], smooth_sigma, axis=0, mode="nearest")
        p = gaussian_filter1d(traj.p[i], smooth_sigma, axis=0, mode="nearest")
        qdot, pdot = np.gradient(q, traj.dt, axis=0), np.gradient(p, traj.dt, axis=0)
        e = np.empty(traj.length)
        for t in range(traj.length):
            dh_dq, dh_dp = grad_one(q[t], p[t])
            r_q = (np.asarray(dh_dp) - qdot[t]) / scale
            r_p = (np.asarray(dh_dq) - (traj.tau[i, t] - pdot[t])) / scale
            phi_q = r_q**2 / (np.sqrt(1 + (r_q / delta) ** 2) + 1)
            phi_p = r_p**2 / (np.sqrt(1 + (r_p / delta) ** 2) + 1)
            e[t] = phi_q.mean() + phi_p.mean()
        out[i] = np.median(e)
    return out


def _figures(
    n: int, k: int, vec_s: float, loop_s: float, state_s: float, length: int
) -> dict[str, Any]:
    vec_tps, loop_tps, state_tps = n / vec_s, n / loop_s, k / state_s
    res = {
        "vectorised_s": vec_s,
        "vectorised_traj_per_s": vec_tps,
        "vectorised_states_per_s": n * length / vec_s,
        "per_trajectory_loop_s": loop_s,
        "per_trajectory_loop_traj_per_s": loop_tps,
        "speedup_vs_per_trajectory_loop": vec_tps / loop_tps,
        "per_state_loop_s": state_s,
        "per_state_loop_trajectories": k,
        "per_state_loop_traj_per_s": state_tps,
        "speedup_vs_per_state_loop": vec_tps / state_tps,
    }
    res["meets_10x"] = {
        "vs_per_trajectory_loop": res["speedup_vs_per_trajectory_loop"] >= TARGET_SPEEDUP,
        "vs_per_state_loop": res["speedup_vs_per_state_loop"] >= TARGET_SPEEDUP,
    }
    return res


def bench_pinocchio(traj: Any, arm: str, repeat: int, per_state: int) -> dict[str, Any]:
    from hamcheck.metrics import hamres_robust
    from hamcheck.oracles import PinocchioHamiltonian

    H = PinocchioHamiltonian(arm)
    singles = [traj.select([i]) for i in range(traj.n)]
    subset = traj.select(np.arange(per_state))
    hamres_robust(singles[0], H)  # warm-up (imports, first-call costs), not timed
    vec_s, vec = _timed(lambda: hamres_robust(traj, H), repeat)
    loop_s, loop = _timed(lambda: np.concatenate([hamres_robust(s, H) for s in singles]), repeat)
    state_s, state = _timed(lambda: naive_per_state(subset, H.grad), 1)
    res = _figures(traj.n, per_state, vec_s, loop_s, state_s, traj.length)
    res["max_rel_diff_per_trajectory_loop"] = _max_rel(loop, vec)
    res["max_rel_diff_per_state_loop"] = _max_rel(state, vec[:per_state])
    return res


def separable_mlp(dof: int, width: int = 64, depth: int = 2, seed: int = 0, dtype=None):
    """H(q, p) = K([p, q]) + V(q): two CELU MLPs, the HNN's shapes (random weights)."""
    import torch

    torch.manual_seed(seed)

    def mlp(n_in: int) -> torch.nn.Sequential:
        layers: list[torch.nn.Module] = []
        for i in range(depth):
            layers += [torch.nn.Linear(n_in if i == 0 else width, width), torch.nn.CELU()]
        return torch.nn.Sequential(*layers, torch.nn.Linear(width, 1))

    kinetic, potential = mlp(2 * dof), mlp(dof)
    if dtype is not None:
        kinetic, potential = kinetic.to(dtype), potential.to(dtype)

    def hamiltonian(q, p):
        return (kinetic(torch.cat([p, q], dim=-1)) + potential(q)).squeeze(-1)

    return hamiltonian


def bench_torch(
    traj: Any,
    repeat: int,
    per_state: int,
    width: int,
    depth: int,
    dtype_name: str,
    flops: bool = True,
) -> dict[str, Any]:
    import torch

    import hamcheck.metrics.torch_backend as mt

    dtype = {"float32": torch.float32, "float64": torch.float64}[dtype_name]
    fn = separable_mlp(traj.dof, width, depth, dtype=dtype)
    H = mt.AutogradHamiltonian(fn)
    q, p, tau = (torch.tensor(x, dtype=dtype) for x in (traj.q, traj.p, traj.tau))
    batch = mt.TensorTrajectories(q, p, tau, traj.dt)
    singles = [
        mt.TensorTrajectories(q[i : i + 1], p[i : i + 1], tau[i : i + 1], traj.dt)
        for i in range(traj.n)
    ]

    def grad_one(q_t, p_t):
        qt = torch.tensor(q_t, dtype=dtype).unsqueeze(0)
        pt = torch.tensor(p_t, dtype=dtype).unsqueeze(0)
        dq, dp = H.grad(qt, pt)
        return dq[0].double().numpy(), dp[0].double().numpy()

    subset = traj.select(np.arange(per_state))
    with torch.no_grad():
        mt.hamres_robust(singles[0], H)  # warm-up (imports, first-call costs), not timed
        grad_one(traj.q[0, 0], traj.p[0, 0])
        vec_s, vec = _timed(lambda: mt.hamres_robust(batch, H), repeat)
        loop_s, loop = _timed(lambda: torch.cat([mt.hamres_robust(s, H) for s in singles]), repeat)
        state_s, state = _timed(lambda: naive_per_state(subset, grad_one), 1)
        # Counted on its own untimed call on one trajectory, then times N (linear in N).
        per_trajectory = count_flops(lambda: mt.hamres_robust(singles[0], H)) if flops else None
    vec = vec.double().numpy()
    res = _figures(traj.n, per_state, vec_s, loop_s, state_s, traj.length)
    count = per_trajectory * traj.n if flops else None
    res["flops"] = count
    res["flop_per_s"] = count / vec_s if flops else None
    res["max_rel_diff_per_trajectory_loop"] = _max_rel(loop.double().numpy(), vec)
    res["max_rel_diff_per_state_loop"] = _max_rel(state, vec[:per_state])
    res.update(
        architecture=f"K([p,q]) + V(q), CELU MLPs, {depth} hidden layers of {width}",
        dtype=dtype_name,
        torch_threads=torch.get_num_threads(),
        torch_version=torch.__version__,
    )
    return res


def run(
    n: int = 1000,
    length: int = 1000,
    arm: str = "3dof",
    repeat: int = 3,
    per_state: int = 10,
    width: int = 64,
    depth: int = 2,
    dtype: str = "float32",
    backends: tuple[str, ...] = ("pinocchio", "torch_mlp"),
    flops: bool = True,
    matmul_n: int = 1024,
) -> dict[str, Any]:
    """All figures as one JSON-ready dict (see the module docstring)."""
    import hamcheck.data

    per_state = max(1, min(per_state, n))
    start = time.perf_counter()
    traj = hamcheck.data.simulate(arm, "sinusoidal", n=n, length=length, seed=0)
    results: dict[str, Any] = {
        "metric": "hamres_robust",
        "arm": arm,
        "n": n,
        "length": length,
        "dof": traj.dof,
        "repeat": repeat,
        "machine": machine(),
        "data": f"{arm} sinusoidal torques, RK4, seed 0 (simulated in "
        f"{time.perf_counter() - start:.1f} s, not timed)",
        "note": (
            "vectorised and per-trajectory loop: best of `repeat`; per-state loop: once, on "
            f"the first {per_state} of {n} trajectories only (per_state_loop_trajectories), "
            "compared per trajectory"
        ),
        "target_speedup": TARGET_SPEEDUP,
        "load_average_1min_start": _load(),
    }
    if "pinocchio" in backends:
        results["pinocchio"] = bench_pinocchio(traj, arm, repeat, per_state)
    if "torch_mlp" in backends:
        before = matmul_reference(matmul_n)
        res = bench_torch(traj, repeat, per_state, width, depth, dtype, flops)
        after = matmul_reference(matmul_n)
        reference = {
            **max(before, after, key=lambda r: r["flop_per_s"]),
            "flop_per_s_before": before["flop_per_s"],
            "flop_per_s_after": after["flop_per_s"],
        }
        res["fraction_of_matmul"] = (
            res["flop_per_s"] / reference["flop_per_s"] if res["flop_per_s"] is not None else None
        )
        results["torch_mlp"] = res
        results["matmul_reference"] = reference
        results["flop_counter"] = FLOP_COUNTER if flops else None
    results["load_average_1min_end"] = _load()
    return results


def _load() -> float | None:
    """The 1-minute load average (other work on the machine disturbs the timings)."""
    import os

    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None
