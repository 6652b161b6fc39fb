"""Vectorised vs per-trajectory-loop timing of hamres_robust; prints one JSON object.

Two Hamiltonians on N trajectories x T steps x d dof (defaults 1000 x 1000 x 3):
  * numpy_quadratic: the numpy core with QuadraticHamiltonian (a random SPD M and K);
  * torch_mlp: hamcheck.metrics.torch with a small tanh MLP H(q, p) (2d -> 64 -> 64 -> 1,
    float32, ∂H by autograd, evaluated under torch.no_grad()).
"Loop" is the straightforward alternative: one metric call per trajectory, each call itself
vectorised over time (the arrays are split beforehand, so only metric work is timed). Both
paths are timed in the same run, best of ``--repeat``; their results are compared.

    PYTHONPATH=src python benchmarks/bench_metrics.py [--n 1000 --length 1000 --dof 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from hamcheck import Trajectories
from hamcheck.metrics import QuadraticHamiltonian, hamres_robust


def _best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def _report(n, vec_s, loop_s, vec, loop):
    vec, loop = np.asarray(vec, dtype=np.float64), np.asarray(loop, dtype=np.float64)
    return {
        "vectorised_s": vec_s,
        "loop_s": loop_s,
        "vectorised_traj_per_s": n / vec_s,
        "loop_traj_per_s": n / loop_s,
        "speedup_vs_loop": loop_s / vec_s,
        "max_rel_diff_vectorised_vs_loop": float(np.max(np.abs(vec - loop) / np.abs(loop))),
    }


def bench_numpy(traj: Trajectories, repeat: int) -> dict:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, traj.dof, traj.dof))
    H = QuadraticHamiltonian(a @ a.T + traj.dof * np.eye(traj.dof), b @ b.T)
    singles = [traj.select([i]) for i in range(traj.n)]
    vec_s, vec = _best_of(lambda: hamres_robust(traj, H), repeat)
    loop_s, loop = _best_of(lambda: np.concatenate([hamres_robust(t, H) for t in singles]), repeat)
    return _report(traj.n, vec_s, loop_s, vec, loop)


def bench_torch(traj: Trajectories, repeat: int) -> dict:
    import torch

    import hamcheck.metrics.torch as mt

    torch.manual_seed(0)
    d = traj.dof
    mlp = torch.nn.Sequential(
        torch.nn.Linear(2 * d, 64),
        torch.nn.Tanh(),
        torch.nn.Linear(64, 64),
        torch.nn.Tanh(),
        torch.nn.Linear(64, 1),
    )

    def hamiltonian(q, p):
        return mlp(torch.cat([q, p], dim=-1)).squeeze(-1)

    q, p, tau = (torch.tensor(x, dtype=torch.float32) for x in (traj.q, traj.p, traj.tau))
    batch = mt.TensorTrajectories(q, p, tau, traj.dt)
    singles = [
        mt.TensorTrajectories(q[i : i + 1], p[i : i + 1], tau[i : i + 1], traj.dt)
        for i in range(traj.n)
    ]
    with torch.no_grad():
        vec_s, vec = _best_of(lambda: mt.hamres_robust(batch, hamiltonian), repeat)
        loop_s, loop = _best_of(
            lambda: torch.cat([mt.hamres_robust(s, hamiltonian) for s in singles]), repeat
        )
    out = _report(traj.n, vec_s, loop_s, vec.numpy(), loop.numpy())
    out["torch_threads"] = torch.get_num_threads()
    out["torch_version"] = torch.__version__
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--length", type=int, default=1000)
    ap.add_argument("--dof", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-torch", action="store_true")
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    shape = (args.n, args.length, args.dof)
    q = np.cumsum(rng.normal(scale=0.01, size=shape), axis=1)
    p = np.cumsum(rng.normal(scale=0.01, size=shape), axis=1)
    traj = Trajectories(q, p, rng.normal(size=shape), 2e-4)

    result = {
        "metric": "hamres_robust",
        "n": args.n,
        "length": args.length,
        "dof": args.dof,
        "repeat": args.repeat,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy_quadratic": bench_numpy(traj, args.repeat),
    }
    if not args.skip_torch:
        result["torch_mlp"] = bench_torch(traj, args.repeat)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
