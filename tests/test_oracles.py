"""Both oracles against each other and against hand-derived mechanics."""

import math
import warnings

import mujoco
import numpy as np
import pytest

from hamcheck import arms
from hamcheck.arms import mechanics
from hamcheck.oracles import IllConditionedMassMatrix, PinocchioHamiltonian


def body_frame_inertia(m, b):
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[b])
    rot = rot.reshape(3, 3)
    return rot @ np.diag(m.body_inertia[b]) @ rot.T


def random_states(dof, n=25, seed=0):
    rng = np.random.default_rng(seed)
    # keep the 3dof away from gimbal lock (|q2| = π/2)
    return rng.uniform(-1.2, 1.2, (n, dof)), rng.uniform(-2, 2, (n, dof))


@pytest.mark.parametrize("name", arms.BUILTIN)
def test_mujoco_and_pinocchio_agree(name):
    arm = arms.load(name)
    H = PinocchioHamiltonian(arm)
    q, qdot = random_states(arm.dof)
    m = arm.model
    d = mujoco.MjData(m)
    M_mj = mechanics.mass_matrix(m, q)
    assert np.allclose(H.mass_matrix(q), M_mj, rtol=0, atol=1e-10)
    p, potential = mechanics.momentum_and_potential(m, q, qdot)
    assert np.allclose(H.momentum(q, qdot), p, atol=1e-10)
    assert np.allclose(H.velocity(q, p), qdot, atol=1e-10)
    assert np.allclose(H.potential(q), potential, atol=1e-10)
    kinetic = 0.5 * np.einsum("ni,ni->n", qdot, p)
    assert np.allclose(H.energy(q, p), kinetic + potential, atol=1e-10)
    for i in range(len(q)):  # gravity torque: MuJoCo's bias force at rest is g(q)
        d.qpos[:], d.qvel[:] = q[i], 0.0
        mujoco.mj_forward(m, d)
        dh_dq, _ = H.grad(q[i], np.zeros(arm.dof))
        assert np.allclose(dh_dq, d.qfrc_bias, atol=1e-10)
    # MuJoCo's own energy bookkeeping agrees too
    flag = int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    m.opt.enableflags |= flag
    try:
        d.qpos[:], d.qvel[:] = q[0], qdot[0]
        mujoco.mj_forward(m, d)
        assert d.energy[0] == pytest.approx(potential[0], abs=1e-10)
        assert d.energy[1] == pytest.approx(kinetic[0], abs=1e-10)
    finally:
        m.opt.enableflags &= ~flag


def test_2dof_mass_matrix_matches_hand_derivation():
    """Planar two-link arm: M11 = I1 + I2 + m1c1² + m2(l1² + c2² + 2l1c2 cos q2), ..."""
    m = arms.load("2dof").model
    m1, m2 = m.body_mass[1:3]
    # the capsules' principal frames are rotated (long axis = body x): take I_zz in body axes
    i1, i2 = (body_frame_inertia(m, b)[2, 2] for b in (1, 2))
    l1, c1, c2 = 0.5, 0.25, 0.25
    H = PinocchioHamiltonian("2dof")
    q, _ = random_states(2)
    c = np.cos(q[:, 1])
    m11 = i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * c)
    m12 = i2 + m2 * (c2**2 + l1 * c2 * c)
    m22 = np.full_like(c, i2 + m2 * c2**2)
    hand = np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)
    assert np.allclose(H.mass_matrix(q), hand, rtol=1e-12)
    assert np.allclose(H.potential(q), 0.0, atol=1e-12)  # z hinges: gravity does no work


def test_2dof_vertical_potential_matches_hand_derivation():
    m = arms.load("2dof-vertical").model
    m1, m2 = m.body_mass[1:3]
    q, _ = random_states(2)
    # hinges about y turn the +x links downwards: z = −sin(angle) · distance
    z1 = -0.25 * np.sin(q[:, 0])
    z2 = -(0.5 * np.sin(q[:, 0]) + 0.25 * np.sin(q[:, 0] + q[:, 1]))
    hand = 9.81 * (m1 * z1 + m2 * z2)
    assert np.allclose(PinocchioHamiltonian("2dof-vertical").potential(q), hand, atol=1e-12)


@pytest.mark.parametrize("name", arms.BUILTIN)
def test_grad_matches_central_differences(name):
    H = PinocchioHamiltonian(name)
    q, p = random_states(H.dof, n=10, seed=3)
    dh_dq, dh_dp = H.grad(q, p)
    eps = 1e-6
    for j in range(H.dof):
        e = np.zeros(H.dof)
        e[j] = eps
        fd_q = (H.energy(q + e, p) - H.energy(q - e, p)) / (2 * eps)
        fd_p = (H.energy(q, p + e) - H.energy(q, p - e)) / (2 * eps)
        assert np.allclose(dh_dq[:, j], fd_q, rtol=1e-6, atol=1e-7)
        assert np.allclose(dh_dp[:, j], fd_p, rtol=1e-6, atol=1e-7)


def test_batched_over_leading_axes():
    H = PinocchioHamiltonian("3dof")
    q, p = random_states(3, n=12)
    q3, p3 = q.reshape(3, 4, 3), p.reshape(3, 4, 3)
    assert H.energy(q3, p3).shape == (3, 4)
    assert np.allclose(H.energy(q3, p3).ravel(), H.energy(q, p))
    g3 = H.grad(q3, p3)
    assert g3[0].shape == (3, 4, 3) and np.allclose(g3[0].reshape(12, 3), H.grad(q, p)[0])
    assert H.mass_matrix(q3).shape == (3, 4, 3, 3)
    with pytest.raises(ValueError, match=r"\[\.\.\., 3\]"):
        H.energy(np.zeros((2, 2)), np.zeros((2, 2)))


def test_gimbal_lock_is_reported_not_hidden():
    H = PinocchioHamiltonian("3dof")
    q = np.array([[0.1, math.pi / 2, 0.2], [0.1, 0.3, 0.2]])
    with pytest.warns(IllConditionedMassMatrix, match="1 of 2 states"):
        H.grad(q, np.ones((2, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        H.grad(q[1:], np.ones((1, 3)))  # a well-conditioned state warns nothing


def test_user_arm_with_reference_angles_and_slides(tmp_path):
    """A user chain with a slide, an offset anchor, a tilted axis and a non-zero hinge ref."""
    path = tmp_path / "user.xml"
    path.write_text(
        """<mujoco><option gravity='0 -3 -9.81'/>
        <default><geom contype='0' conaffinity='0'/></default>
        <worldbody><body pos='0.1 0 0.2' quat='0.9 0.1 0.3 0'>
          <joint type='slide' axis='1 1 0'/><geom type='box' size='0.1 0.05 0.02' density='900'/>
          <body pos='0.2 0 0'><joint type='hinge' axis='0 1 1' pos='0.05 0 0' ref='0.4'/>
            <geom type='capsule' fromto='0 0 0 0 0 -0.4' size='0.03'/>
            <body pos='0 0 -0.4'><geom type='sphere' size='0.05'/></body>
          </body></body></worldbody></mujoco>"""
    )
    arm = arms.load(path)
    H = PinocchioHamiltonian(arm)
    q, qdot = random_states(2, n=10, seed=5)
    _, potential = mechanics.momentum_and_potential(arm.model, q, qdot)
    assert np.allclose(H.mass_matrix(q), mechanics.mass_matrix(arm.model, q), atol=1e-12)
    assert np.allclose(H.potential(q) - potential, (H.potential(q) - potential)[0], atol=1e-10)
    m, d = arm.model, mujoco.MjData(arm.model)
    d.qpos[:], d.qvel[:] = q[0], 0
    mujoco.mj_forward(m, d)
    assert np.allclose(H.grad(q[0], np.zeros(2))[0], d.qfrc_bias, atol=1e-10)
