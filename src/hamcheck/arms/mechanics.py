"""Mechanics of an arm at given states: mass matrix, momenta, velocities, potential energy.

MuJoCo has no batched API for these, so its functions loop over states in Python with one
reused MjData (about 2-6 µs per state). The inertia is recomputed from ``qpos`` for every state:
after ``mj_step`` under RK4 it belongs to the last RK stage, not the recorded state.

:func:`momentum_and_potential`, which the simulation runs on every recorded state, takes the
batched route instead: p = M(q) q̇ is Pinocchio's recursive Newton-Euler at zero velocity with
q̇ as the acceleration, on the same arm without gravity (``rneaInParallel``, C++ threads over
the states), and V(q) is MuJoCo's forward kinematics and ``mj_energyPos`` written in numpy over
all states at once (chains of hinges and slides; other joints take the per-state loop). Both
agree with MuJoCo's ``mj_mulM`` and ``mj_energyPos`` to 1e-12 (tests/test_mechanics.py).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from hamcheck.devices import torch_threads_kept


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
    model: Any, q: np.ndarray, qdot: np.ndarray, nthread: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """p = M(q) q̇ [..., nv] and the potential energy V(q) [...] (gravity + springs), batched.

    ``nthread``: Pinocchio threads for the momenta (default: one per core)."""
    lead, (qf, vf) = _states(model, q, qdot)
    p = _batched_momentum(model, qf, vf, nthread or os.cpu_count() or 1)
    chain = _chain_of_hinges_and_slides(model)
    v = _batched_potential(model, qf) if chain else _potential_loop(model, qf)
    return p.reshape(*lead, model.nv), v.reshape(lead)


def _batched_momentum(model: Any, qf: np.ndarray, vf: np.ndarray, nthread: int) -> np.ndarray:
    """M(q) q̇ for [S, nv] states: RNEA(q, v = 0, a = q̇) on the arm without gravity."""
    import pinocchio as pin

    from hamcheck.arms.pinocchio_model import build_pinocchio_model

    pin_model = build_pinocchio_model(model)
    pin_model.gravity = pin.Motion.Zero()
    if qf.shape[0] == 0:
        return np.empty_like(vf)
    pool = pin.ModelPool(pin_model, nthread)
    q_pin = np.asfortranarray((qf - np.asarray(model.qpos0)).T)  # Pinocchio's zero is qpos0
    zero = np.zeros_like(q_pin)
    with torch_threads_kept():
        tau = pin.rneaInParallel(nthread, pool, q_pin, zero, np.asfortranarray(vf.T))
    return np.ascontiguousarray(tau.T)


def _batched_potential(model: Any, qf: np.ndarray) -> np.ndarray:
    """V(q) for [S, nv] states of a chain of hinges and slides, as ``mj_energyPos`` computes
    it (gravity on every body's centre of mass, joint springs), over all states at once.

    Gravity's potential needs only each body's height along g, so ``mj_kinematics`` is carried
    out on two quantities per body instead of its full pose: ``w = Rᵀg``, gravity in the body's
    frame (three [S] arrays: one contiguous array per component is the fast layout for numpy),
    and ``h = g·x``, the height of its origin along g ([S])."""
    import mujoco

    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    s = qf.shape[0]
    qpos0 = np.asarray(model.qpos0, dtype=np.float64)
    gravity = np.asarray(model.opt.gravity, dtype=np.float64)
    frame: dict[int, tuple[list[np.ndarray], np.ndarray]] = {
        0: ([np.full(s, g) for g in gravity], np.zeros(s))
    }
    energy = np.zeros(s)
    for b in range(1, model.nbody):
        w, h = frame[int(model.body_parentid[b])]
        h = h + _dot(w, model.body_pos[b])
        quat = quat_matrix(model.body_quat[b])
        w = [_dot(w, quat[:, i]) for i in range(3)]  # (R_parent Q)ᵀ g = Qᵀ w
        for j in range(int(model.body_jntadr[b]), int(model.body_jntadr[b] + model.body_jntnum[b])):
            adr = int(model.jnt_qposadr[j])
            angle = qf[:, adr] - qpos0[adr]
            axis = np.asarray(model.jnt_axis[j], dtype=np.float64)
            axis = axis / np.linalg.norm(axis)
            if int(model.jnt_type[j]) == hinge:  # turn about the axis through the anchor
                h = h + _dot(w, model.jnt_pos[j])
                w = _rotate_back(w, axis, angle)
                h = h - _dot(w, model.jnt_pos[j])
            else:  # a slide moves the body along its axis
                h = h + _dot(w, axis) * angle
            stiffness = float(model.jnt_stiffness[j])
            if stiffness:
                energy += 0.5 * stiffness * (qf[:, adr] - float(model.qpos_spring[adr])) ** 2
        frame[b] = (w, h)
        energy -= float(model.body_mass[b]) * (h + _dot(w, model.body_ipos[b]))
    return energy


def _dot(w: list[np.ndarray], vector: Any) -> np.ndarray:
    x, y, z = (float(c) for c in vector)
    return w[0] * x + w[1] * y + w[2] * z


def quat_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """The 3 x 3 rotation of a MuJoCo quaternion (w, x, y, z), by MuJoCo's own conversion."""
    import mujoco

    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=np.float64))
    return mat.reshape(3, 3)


def _rotate_back(w: list[np.ndarray], axis: np.ndarray, angle: np.ndarray) -> list[np.ndarray]:
    """Rᵀw for the rotations R by ``angle`` [S] about the unit ``axis`` (Rodrigues:
    Rᵀw = w cos θ − (a × w) sin θ + a (a·w)(1 − cos θ))."""
    cos, sin = np.cos(angle), np.sin(angle)
    along = _dot(w, axis) * (1 - cos)
    a0, a1, a2 = (float(c) for c in axis)
    cross = (a1 * w[2] - a2 * w[1], a2 * w[0] - a0 * w[2], a0 * w[1] - a1 * w[0])
    return [w[i] * cos - cross[i] * sin + along * float(axis[i]) for i in range(3)]


def _chain_of_hinges_and_slides(model: Any) -> bool:
    import mujoco

    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
    return all(int(t) in kinds for t in model.jnt_type) and model.nq == model.nv


def _potential_loop(model: Any, qf: np.ndarray) -> np.ndarray:
    import mujoco

    data = mujoco.MjData(model)
    v = np.empty(qf.shape[0])
    for i in range(qf.shape[0]):
        data.qpos[:] = qf[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_energyPos(model, data)
        v[i] = data.energy[0]
    return v


def momentum_and_potential_mujoco(
    model: Any, q: np.ndarray, qdot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The same from MuJoCo alone, one state at a time (mj_mulM, mj_energyPos): the reference
    the batched route is tested against."""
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
