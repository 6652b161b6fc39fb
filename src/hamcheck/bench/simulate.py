"""``hamcheck bench simulate``: batched native rollout vs a plain Python ``mj_step`` loop, the
dataset pipeline against the native rollout alone (its efficiency: how much of the pipeline's
time is the simulation itself), the batched momenta against MuJoCo's per-state loop, the HDF5
write, whole processes, and the projected cost of the paper's 40,000 x 1000-step 2dof set."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.bench.timing import best_of, machine

PAPER_TRAINING_SET = (40_000, 1000)  # trajectories x steps (paper §4)


def python_loop(arm: Any, q0: np.ndarray, qdot0: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The baseline: one MjData, ctrl set by hand before every ``mj_step``."""
    import mujoco

    m = arm.model
    d = mujoco.MjData(m)
    n, length, dof = tau.shape
    out = np.empty((n, length, 2 * dof))
    for i in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = q0[i], qdot0[i]
        out[i, 0, :dof], out[i, 0, dof:] = d.qpos, d.qvel
        for k in range(length - 1):
            d.ctrl[:] = tau[i, k]
            mujoco.mj_step(m, d)
            out[i, k + 1, :dof], out[i, k + 1, dof:] = d.qpos, d.qvel
    return out


def _one_arm(name: str, n: int, length: int, pipeline_n: int, repeat: int) -> dict:
    from hamcheck.arms import load
    from hamcheck.data import simulate
    from hamcheck.data.policies import torques
    from hamcheck.data.rollout import rollout

    arm = load(name)
    rng = np.random.default_rng(0)
    q0 = rng.uniform(-1, 1, (n, arm.dof))
    qdot0 = rng.uniform(-1, 1, (n, arm.dof))
    tau = torques("sinusoidal", arm, n, length, 2e-4, seed=0)
    steps = n * (length - 1)
    # Zero-order hold in both: the loop sets ctrl once per step, exactly the same work.
    # Trials alternate between the two so both see the same machine; a shared (virtual)
    # machine's speed drifts, so the median of the per-trial ratios is the figure to trust.
    loop_times, batched_times = [], []
    for _ in range(repeat):
        loop_times.append(best_of(lambda: python_loop(arm, q0, qdot0, tau), 1))
        batched_times.append(best_of(lambda: rollout(arm, q0, qdot0, tau, 2e-4, hold="zoh"), 1))
    ratios = np.array(loop_times) / np.array(batched_times)
    pipe_s = best_of(lambda: simulate(arm, "sinusoidal", pipeline_n, length, seed=1), 1)
    pipe_steps = pipeline_n * (length - 1)
    loop_rate = steps / float(np.median(loop_times))
    native_rate = steps / float(np.median(batched_times))
    return {
        "python_loop_steps_per_s": loop_rate,
        "batched_rollout_steps_per_s": native_rate,
        "speedup": float(np.median(ratios)),
        "speedup_per_trial": ratios.round(3).tolist(),
        "pipeline_seconds_per_trajectory": pipe_s / pipeline_n,
        "pipeline_steps_per_s": pipe_steps / pipe_s,
        # The efficiency figure: the pipeline's steps/s as a share of the rollout alone's.
        "pipeline_fraction_of_native_rollout": pipe_steps / pipe_s / native_rate,
        "pipeline_speedup_vs_python_loop": pipe_steps / pipe_s / loop_rate,
        "momenta": _momenta(arm, n, length, repeat),
        "write": _write(arm, min(n, 64), length),
    }


def _momenta(arm: Any, n: int, length: int, repeat: int) -> dict:
    """p = M(q)q̇ and V(q) at n x length states: batched route vs MuJoCo one state at a time."""
    from hamcheck.arms import mechanics

    rng = np.random.default_rng(1)
    q = rng.uniform(-1.2, 1.2, (n, length, arm.dof))
    qdot = rng.uniform(-2, 2, q.shape)
    batched = best_of(lambda: mechanics.momentum_and_potential(arm.model, q, qdot), repeat)
    loop = best_of(lambda: mechanics.momentum_and_potential_mujoco(arm.model, q, qdot), 1)
    states = n * length
    return {
        "batched_us_per_state": batched / states * 1e6,
        "mujoco_loop_us_per_state": loop / states * 1e6,
        "speedup": loop / batched,
    }


def _write(arm: Any, n: int, length: int) -> dict:
    """Seconds per trajectory to write a simulated set, gzip (the default) and raw."""
    from hamcheck.data import save, simulate

    traj = simulate(arm, "sinusoidal", n, length, seed=2)
    out: dict[str, Any] = {"n": n}
    with tempfile.TemporaryDirectory() as tmp:
        for label, compress in (("gzip", True), ("raw", False)):
            path = Path(tmp) / f"{label}.h5"
            seconds = best_of(lambda p=path, c=compress: save(traj, p, compress=c), 2)
            out[f"{label}_seconds_per_trajectory"] = seconds / n
            out[f"{label}_bytes_per_trajectory"] = path.stat().st_size / n
    return out


#: A whole process of the baseline (``loop``) or of the native rollout alone (``rollout``) on
#: n x length 2dof steps: the same torques and initial states as ``hamcheck.data`` draws them.
_PROCESS = """
import sys, numpy as np
from hamcheck.arms import load
from hamcheck.bench.simulate import python_loop
from hamcheck.data.policies import torques
from hamcheck.data.rollout import rollout
mode, n, length = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
arm = load("2dof")
rng = np.random.default_rng(0)
tau = torques("sinusoidal", arm, n, length, 2e-4, seed=0)
q0, qdot0 = rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 2))
python_loop(arm, q0, qdot0, tau) if mode == "loop" else rollout(arm, q0, qdot0, tau, 2e-4)
"""


def whole_processes(n: int = 400, length: int = 1000, repeat: int = 3) -> dict:
    """Wall seconds of whole processes on the same 2dof work (n x length steps, RK4): a Python
    ``mj_step`` loop, the native rollout alone, and ``hamcheck simulate`` with and without gzip
    (each imports what it needs; the simulate ones also filter and write the file). ``repeat``
    rounds of the four, one after the other; the medians are reported, and the ratios are the
    medians of each round's ratios (the machine's speed drifts between rounds)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}

    def timed(args: list[str]) -> float:
        start = time.perf_counter()
        subprocess.run(args, check=True, env=env, stdout=subprocess.DEVNULL)
        return time.perf_counter() - start

    py = sys.executable
    rounds: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        simulate_args = [py, "-m", "hamcheck", "simulate", "--arm", "2dof", "--n", str(n),
                         "--length", str(length), "--seed", "0", "--quiet", "--overwrite"]  # fmt: skip
        for _ in range(repeat):
            rounds.append({
                "python_loop_s": timed([py, "-c", _PROCESS, "loop", str(n), str(length)]),
                "native_rollout_s": timed([py, "-c", _PROCESS, "rollout", str(n), str(length)]),
                "simulate_s": timed([*simulate_args, "--out", f"{tmp}/a.h5"]),
                "simulate_no_compress_s": timed(
                    [*simulate_args, "--no-compress", "--out", f"{tmp}/b.h5"]
                ),
            })  # fmt: skip
    out: dict[str, Any] = {"n": n, "length": length, "repeat": repeat}
    for key in rounds[0]:
        out[key] = float(np.median([r[key] for r in rounds]))
    for key in ("simulate_s", "simulate_no_compress_s"):
        speedup = [r["python_loop_s"] / r[key] for r in rounds]
        fraction = [r["native_rollout_s"] / r[key] for r in rounds]
        out[f"{key[:-2]}_speedup_vs_python_loop"] = float(np.median(speedup))
        out[f"{key[:-2]}_fraction_of_native_rollout"] = float(np.median(fraction))
        # Unrounded, so the median above lies between them (a rounded list could exclude it).
        out[f"{key[:-2]}_fraction_per_round"] = [float(f) for f in fraction]
    return out


def run(
    n: int = 128, length: int = 1000, pipeline_n: int = 512, repeat: int = 5, process_n: int = 400
) -> dict:
    """Steps/s of both rollouts on the same work per arm, the dataset pipeline's cost and
    efficiency, and (``process_n`` > 0) whole processes on process_n x length 2dof steps."""
    results: dict[str, Any] = {"machine": machine(), "n": n, "length": length, "arms": {}}
    for name in ("2dof", "3dof"):
        results["arms"][name] = _one_arm(name, n, length, pipeline_n, repeat)
    if process_n > 0:
        results["whole_process"] = whole_processes(process_n, length)
    per_traj = results["arms"]["2dof"]["pipeline_seconds_per_trajectory"]
    scale = PAPER_TRAINING_SET[1] / length
    results["paper_training_set_2dof_projected_minutes"] = (
        per_traj * scale * PAPER_TRAINING_SET[0] / 60
    )
    results["note"] = (
        "integrator RK4, dt 2e-4 s; pipeline = torques + rollout + momenta p = M(q)q̇ + "
        f"filters, timed on {pipeline_n} trajectories and projected to 40,000 x 1000"
    )
    return results
