"""MuJoCo-side mechanics of an arm at given states: mass matrix, momenta, velocities, energy.

MuJoCo has no batched API for these, so each function loops over states in Python with one
reused MjData (about 5-7 µs per state). The inertia is recomputed from ``qpos`` for every state:
after ``mj_step`` under RK4 it belongs to the last RK stage, not the recorded state.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _states(model: Any, *arrays: np.ndarray) -> tuple[tuple[int, ...], list[np.ndarray]]:
    lead = np.shape(arrays[0])[:-1]
    flat = [
        np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, model.nv)) for a in arrays
    ]
    return lead, flat


def _update_inertia(mujoco: Any, model: Any, data: Any, qpos: np.ndarray) -> None:
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_crb(model, data)


def mass_matrix(model: Any, q: np.ndarray) -> np.ndarray:
    """M(q) [..., nv, nv] from ``mj_fullM``."""
    import mujoco

    lead, (qf,) = _states(model, q)
    data = mujoco.MjData(model)
    out = np.empty((qf.shape[0], model.nv, model.nv))
    for i in range(qf.shape[0]):
        _update_inertia(mujoco, model, data, qf[i])
        mujoco.mj_fullM(model, data, out[i])
    return out.reshape(*lead, model.nv, model.nv)


def momentum_and_potential(
    model: Any, q: np.ndarray, qdot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """p = M(q) q̇ [..., nv] and the potential energy V(q) [...] (gravity + springs)."""
    import mujoco

    lead, (qf, vf) = _states(model, q, qdot)
    data = mujoco.MjData(model)
    p = np.empty_like(vf)
    v = np.empty(qf.shape[0])
    for i in range(qf.shape[0]):
        _update_inertia(mujoco, model, data, qf[i])
        mujoco.mj_mulM(model, data, p[i], vf[i])
        mujoco.mj_energyPos(model, data)
        v[i] = data.energy[0]
    return p.reshape(*lead, model.nv), v.reshape(lead)


def momentum(model: Any, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """p = M(q) q̇ [..., nv]."""
    return momentum_and_potential(model, q, qdot)[0]


def velocity(model: Any, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """q̇ = M(q)⁻¹ p [..., nv] through MuJoCo's sparse LDLᵀ factorisation."""
    import mujoco

    lead, (qf, pf) = _states(model, q, p)
    data = mujoco.MjData(model)
    out = np.empty_like(pf)
    for i in range(qf.shape[0]):
        _update_inertia(mujoco, model, data, qf[i])
        mujoco.mj_factorM(model, data)
        mujoco.mj_solveM(model, data, out[i : i + 1], pf[i : i + 1])
    return out.reshape(*lead, model.nv)


def energy(model: Any, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Total mechanical energy T + V [...] at the given states, in joules."""
    p, v = momentum_and_potential(model, q, qdot)
    return 0.5 * np.einsum("...i,...i->...", np.asarray(qdot, dtype=np.float64), p) + v
