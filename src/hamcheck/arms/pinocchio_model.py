"""Build a Pinocchio model from a compiled MuJoCo model of hinge/slide joints.

We build from the compiled ``MjModel`` rather than ``pin.buildModelFromMJCF`` because the MJCF
parser silently gives bodies whose inertia comes from geoms zero mass and ignores
``<option gravity>``; the compiled model already holds MuJoCo's own masses and inertias, so
both engines describe exactly the same arm.

MuJoCo moves a body through its joints in order, each hinge turning about its axis through
its anchor: X_body = X_parent · X_bodypos · Π_j [T(a_j) · R(u_j, q_j) · T(-a_j)]. Each MuJoCo
joint becomes one Pinocchio joint placed at T(a_j) after the previous one; the body's inertia
is appended to its last joint at T(-a_last). Joint-less bodies are welded to the joint above.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.arms.mechanics import quat_matrix


def build_pinocchio_model(m: Any) -> Any:
    """A ``pinocchio.Model`` equivalent to the MuJoCo model ``m`` (q offset by ``m.qpos0``)."""
    import mujoco
    import pinocchio as pin

    model = pin.Model()
    model.name = "hamcheck"
    # Per MuJoCo body: (Pinocchio joint it rides on, placement of the body frame in that joint).
    frame_of_body: dict[int, tuple[int, Any]] = {0: (0, pin.SE3.Identity())}
    armature = []
    for b in range(1, m.nbody):
        parent_joint, parent_in_joint = frame_of_body[int(m.body_parentid[b])]
        body_in_parent = pin.SE3(quat_matrix(m.body_quat[b]), m.body_pos[b].copy())
        placement = parent_in_joint * body_in_parent  # joint-frame -> this body's frame
        joint_id = parent_joint
        first = int(m.body_jntadr[b])
        for j in range(first, first + int(m.body_jntnum[b])):
            anchor = m.jnt_pos[j].copy()
            axis = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
            if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
                joint_model = pin.JointModelRevoluteUnaligned(axis)
            else:
                joint_model = pin.JointModelPrismaticUnaligned(axis)
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            joint_placement = placement * pin.SE3(np.eye(3), anchor)
            joint_id = model.addJoint(joint_id, joint_model, joint_placement, name)
            armature.append(float(m.dof_armature[int(m.jnt_dofadr[j])]))
            placement = pin.SE3(np.eye(3), -anchor)
        frame_of_body[b] = (joint_id, placement)
        mass = float(m.body_mass[b])
        if mass > 0 and joint_id != 0:
            r_inertial = quat_matrix(m.body_iquat[b])
            inertia_body = r_inertial @ np.diag(m.body_inertia[b]) @ r_inertial.T
            inertia = pin.Inertia(mass, m.body_ipos[b].copy(), inertia_body)
            model.appendBodyToJoint(joint_id, inertia, placement)
    model.gravity = pin.Motion(np.concatenate([m.opt.gravity, np.zeros(3)]))
    model.armature = np.asarray(armature)
    return model
