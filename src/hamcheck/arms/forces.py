"""The arm's own generalized force f_arm: what MuJoCo's model of the arm exerts on itself.

An arm with damping, friction loss, joint limits, springs, contacts or actuators of its own is
not described by H = T + V alone. Its motion is the port-Hamiltonian system

    q̇ = ∂H/∂p,        ṗ = −∂H/∂q + τ + f_arm(q, q̇, τ),

with H = ½pᵀM⁻¹p + V (M with armature, V from gravity: the Pinocchio oracle) and f_arm the sum
of MuJoCo's ``qfrc_passive`` (joint damping and springs, gravity compensation, fluid forces),
``qfrc_actuator`` (the model's own actuators, at ``ctrl`` = 0: hamcheck drives the arm through
``qfrc_applied`` only) and ``qfrc_constraint`` (joint limits, friction loss, contacts), computed
by ``mj_forward`` at the state with the applied torque τ (constraint forces depend on it).
Springs are in f_arm, not in V: the oracle's potential is gravity's alone.

:func:`features` names what of this an arm has; an arm with none of them is *conservative*,
f_arm ≡ 0, and hamcheck records and uses no f_arm for it (every number as before, bit for bit).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: What f_arm is, in words (recorded beside it in datasets and score settings).
DEFINITION = (
    "f_arm = qfrc_passive + qfrc_actuator + qfrc_constraint of MuJoCo's mj_forward at the "
    "state (qpos = q, qvel = qdot, qfrc_applied = tau, ctrl = 0)"
)


def features(model: Any) -> list[str]:
    """What makes the compiled MjModel ``model`` not dissipation-free, in words; [] if none.

    Only what is switched on counts: a disabled constraint solver (``<flag
    constraint="disable"/>``) leaves no limit, friction-loss or contact force, and a model
    with contacts off (``<flag contact="disable"/>``, or no pair of geoms that can collide)
    has no contact force."""
    import mujoco

    disabled = int(model.opt.disableflags)
    flag = mujoco.mjtDisableBit
    constraints = not disabled & int(flag.mjDSBL_CONSTRAINT)
    out = []
    if not disabled & int(flag.mjDSBL_DAMPER) and (model.dof_damping != 0).any():
        out.append("joint damping")
    if not disabled & int(flag.mjDSBL_SPRING) and (model.jnt_stiffness != 0).any():
        out.append("joint springs")
    if constraints and not disabled & int(flag.mjDSBL_FRICTIONLOSS):
        if (model.dof_frictionloss != 0).any():
            out.append("friction loss")
    if constraints and not disabled & int(flag.mjDSBL_LIMIT) and model.jnt_limited.any():
        out.append("joint limits")
    if constraints and not disabled & int(flag.mjDSBL_CONTACT) and _can_collide(model):
        out.append("contacts")
    if not disabled & int(flag.mjDSBL_ACTUATION) and model.nu:
        if (model.actuator_biastype != 0).any():
            out.append("actuators with bias forces (position/velocity servos)")
    if (np.asarray(model.body_gravcomp) != 0).any():
        out.append("gravity compensation")
    if float(model.opt.density) or float(model.opt.viscosity):
        out.append("fluid forces")
    return out


def _can_collide(model: Any) -> bool:
    """Whether two geoms on different bodies can collide (contype/conaffinity filter)."""
    if model.npair:
        return True
    if model.ngeom < 2:
        return False
    contype = np.asarray(model.geom_contype)
    affinity = np.asarray(model.geom_conaffinity)
    body = np.asarray(model.geom_bodyid)
    compatible = (contype[:, None] & affinity[None, :]) | (affinity[:, None] & contype[None, :])
    other_body = body[:, None] != body[None, :]
    return bool((compatible.astype(bool) & other_body).any())


def is_conservative(model: Any) -> bool:
    """True when :func:`features` finds nothing: f_arm ≡ 0 and H = T + V is the whole story."""
    return not features(model)


def arm_forces(model: Any, q: Any, qdot: Any, tau: Any) -> np.ndarray:
    """f_arm [..., nv] at the states (q, q̇) [..., nv] under the applied torques τ [..., nv].

    One ``mj_forward`` per state (MuJoCo has no batched forward), each starting from the
    previous state's solution (MuJoCo's warm start), as in a rollout; ``ctrl`` stays 0.
    """
    import mujoco

    q, qdot, tau = (np.asarray(a, dtype=np.float64) for a in (q, qdot, tau))
    lead = q.shape[:-1]
    qf, vf, tf = (np.ascontiguousarray(a.reshape(-1, model.nv)) for a in (q, qdot, tau))
    data = mujoco.MjData(model)
    out = np.empty_like(qf)
    for i in range(qf.shape[0]):
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = qf[i], vf[i], tf[i]
        mujoco.mj_forward(model, data)
        out[i] = data.qfrc_passive + data.qfrc_actuator + data.qfrc_constraint
    return out.reshape(*lead, model.nv)


def arm_forces_of_momenta(model: Any, q: Any, p: Any, tau: Any) -> np.ndarray:
    """f_arm at states given by momenta: q̇ = M(q)⁻¹p by MuJoCo's factorisation, then
    :func:`arm_forces` (a generated trajectory has states (q, p), no velocities)."""
    from hamcheck.arms.mechanics import velocity

    return arm_forces(model, q, velocity(model, q, p), tau)
