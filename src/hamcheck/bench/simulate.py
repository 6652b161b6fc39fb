"""``hamcheck bench simulate``: batched native rollout vs a plain Python ``mj_step`` loop, and
the projected cost of the paper's 40,000 x 1000-step 2dof training set."""

from __future__ import annotations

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
    return {
        "python_loop_steps_per_s": steps / float(np.median(loop_times)),
        "batched_rollout_steps_per_s": steps / float(np.median(batched_times)),
        "speedup": float(np.median(ratios)),
        "speedup_per_trial": ratios.round(3).tolist(),
        "pipeline_seconds_per_trajectory": pipe_s / pipeline_n,
    }


def run(n: int = 128, length: int = 1000, pipeline_n: int = 512, repeat: int = 5) -> dict:
    """Steps/s of both rollouts on the same work per arm, and the dataset pipeline's cost."""
    results: dict[str, Any] = {"machine": machine(), "n": n, "length": length, "arms": {}}
    for name in ("2dof", "3dof"):
        results["arms"][name] = _one_arm(name, n, length, pipeline_n, repeat)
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
