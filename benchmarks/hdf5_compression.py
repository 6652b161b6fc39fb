"""Size and speed of dataset files with and without gzip, on simulated data.

    python benchmarks/hdf5_compression.py [--n 100] [--length 1000] [--repeats 9]

Simulates ``n`` 2dof trajectories (the arm's RK4, dt = 2e-4 s, sinusoidal torques, states
uniform in (-π/3, π/3)) with a plain ``mj_step`` loop, then times ``hamcheck.data.save`` and
``load`` with ``compress=True`` (gzip 4 + shuffle) and ``compress=False``. Medians are printed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def simulate(n: int, length: int, dt: float = 2e-4):
    import mujoco

    from hamcheck import Trajectories, arms
    from hamcheck.data.policies import sample_policy

    model = arms.load("2dof").model
    data = mujoco.MjData(model)
    tau, _ = sample_policy("sinusoidal", model.nv, n, length, dt, 0)
    rng = np.random.default_rng(0)
    q, qdot, p = (np.empty((n, length, model.nv)) for _ in range(3))
    mass = np.zeros((model.nv, model.nv))
    for i in range(n):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = rng.uniform(-np.pi / 3, np.pi / 3, model.nv)
        data.qvel[:] = rng.uniform(-np.pi / 3, np.pi / 3, model.nv)
        for t in range(length):
            mujoco.mj_forward(model, data)  # M of the recorded state, not of the last RK stage
            mujoco.mj_fullM(model, data, mass)
            q[i, t], qdot[i, t], p[i, t] = data.qpos, data.qvel, mass @ data.qvel
            data.qfrc_applied[:] = tau[i, t]
            mujoco.mj_step(model, data)
    return Trajectories(q=q, p=p, tau=tau, dt=dt, qdot=qdot)


def main() -> None:
    from hamcheck.data import load, save

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--length", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    traj = simulate(args.n, args.length)
    raw = sum(a.nbytes for a in (traj.q, traj.p, traj.tau, traj.qdot))
    print(f"{args.n} x {args.length} x 2, arrays q, p, tau, qdot: {raw / 1e6:.2f} MB raw")
    with tempfile.TemporaryDirectory() as tmp:
        for compress in (True, False):
            path = Path(tmp) / f"d{compress}.h5"
            writes, reads = [], []
            for _ in range(args.repeats):
                start = time.perf_counter()
                save(traj, path, compress=compress)
                writes.append(time.perf_counter() - start)
                start = time.perf_counter()
                load(path)
                reads.append(time.perf_counter() - start)
            size = path.stat().st_size
            label = "gzip 4 + shuffle" if compress else "uncompressed"
            print(
                f"{label:17s} {size / 1e6:6.2f} MB ({size / raw:.2f} x raw)  "
                f"save {np.median(writes) * 1e3:6.1f} ms  load {np.median(reads) * 1e3:6.1f} ms"
            )


if __name__ == "__main__":
    main()
