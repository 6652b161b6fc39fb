"""The batched simulator: bit-identical to a plain mj_step loop, and physically right."""

import mujoco
import numpy as np
import pytest

from hamcheck import arms
from hamcheck.data.rollout import rollout, step_torques
from hamcheck.errors import InputError
from hamcheck.oracles import MujocoOracle, PinocchioHamiltonian

DT = 2e-4


def sinusoidal(n, length, dof, seed=0):
    """Appendix B sinusoids, written out independently of hamcheck.data.policies."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) * DT
    a = rng.uniform(0, 0.5, (n, 1, dof, 5))
    w = rng.uniform(0, 6 * np.pi, (n, 1, dof, 5))
    phase = rng.uniform(0, 2 * np.pi, (n, 1, dof, 5))
    return (a * np.sin(w * t[None, :, None, None] + phase)).sum(-1)


def initial_states(n, dof, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (n, dof)), rng.uniform(-1, 1, (n, dof))


@pytest.mark.parametrize("integrator", ["rk4", "euler", "implicit"])
def test_batched_rollout_is_bit_identical_to_a_python_loop_through_the_motors(integrator):
    arm = arms.load("3dof")
    n, length = 6, 120
    q0, v0 = initial_states(n, 3)
    tau = sinusoidal(n, length, 3)
    qpos, qvel = rollout(arm, q0, v0, tau, DT, integrator=integrator, hold="zoh", nthread=2)
    m = arm.model
    m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    d = mujoco.MjData(m)
    for i in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = q0[i], v0[i]
        assert np.array_equal(qpos[i, 0], d.qpos)
        for k in range(length - 1):
            d.ctrl[:] = tau[i, k]  # through the gear-1 motors, not qfrc_applied
            mujoco.mj_step(m, d)
            assert np.array_equal(qpos[i, k + 1], d.qpos) and np.array_equal(qvel[i, k + 1], d.qvel)


def test_step_torques_holds():
    tau = np.array([[[0.0], [1.0], [3.0]]])
    assert step_torques(tau, 1, "zoh")[0, :, 0].tolist() == [0.0, 1.0]
    assert step_torques(tau, 1, "linear")[0, :, 0].tolist() == [0.5, 2.0]
    assert step_torques(tau, 2, "linear")[0, :, 0].tolist() == [0.25, 0.75, 1.5, 2.5]
    assert step_torques(tau, 2, "zoh")[0, :, 0].tolist() == [0.0, 0.0, 1.0, 1.0]
    with pytest.raises(InputError, match="unknown torque hold"):
        step_torques(tau, 1, "cubic")


def hamilton_residuals(traj, H):
    """Max relative residuals of q̇ = ∂H/∂p and ṗ = −∂H/∂q + τ, 3-point central differences."""
    dh_dq, dh_dp = H.grad(traj.q, traj.p)
    qdot = np.gradient(traj.q, traj.dt, axis=1)[:, 1:-1]
    pdot = np.gradient(traj.p, traj.dt, axis=1)[:, 1:-1]
    force = (traj.tau - dh_dq)[:, 1:-1]
    rel_q = np.abs(dh_dp[:, 1:-1] - qdot).max() / np.abs(qdot).max()
    rel_p = np.abs(force - pdot).max() / np.abs(force).max()
    return rel_q, rel_p


@pytest.mark.parametrize("name", arms.BUILTIN)
def test_rk4_data_satisfy_hamiltons_equations(name):
    arm = arms.load(name)
    H = PinocchioHamiltonian(arm)
    q0, v0 = initial_states(8, arm.dof)
    p0 = H.momentum(q0, v0)
    tau = sinusoidal(8, 1000, arm.dof)
    traj = MujocoOracle(arm).rollout(q0, p0, tau, DT)
    rel_q, rel_p = hamilton_residuals(traj, H)
    assert rel_q < 1e-5 and rel_p < 1e-5
    # a zero-order hold makes ṗ lag τ by half a step: only O(dt) consistency
    zoh = MujocoOracle(arm, hold="zoh").rollout(q0, p0, tau, DT)
    assert hamilton_residuals(zoh, H)[1] > 10 * rel_p


def test_energy_is_conserved_with_rk4_and_drifts_with_euler():
    H = PinocchioHamiltonian("2dof-vertical")
    q0, v0 = initial_states(8, 2)
    p0 = H.momentum(q0, v0)
    zero = np.zeros((8, 1000, 2))
    rk4 = MujocoOracle("2dof-vertical").rollout(q0, p0, zero, DT)
    energy = H.energy(rk4.q, rk4.p)
    assert np.abs(energy - energy[:, :1]).max() < 1e-10
    euler = MujocoOracle("2dof-vertical", integrator="euler").rollout(q0, p0, zero, DT)
    drift = H.energy(euler.q, euler.p)
    assert np.abs(drift - drift[:, :1]).max() > 1e-6  # first order in dt, secular


def test_oracle_starts_at_the_given_state_and_converts_momenta():
    H = PinocchioHamiltonian("3dof")
    q0, v0 = initial_states(5, 3)
    p0 = H.momentum(q0, v0)
    traj = MujocoOracle("3dof").rollout(q0, p0, np.zeros((5, 50, 3)), DT)
    assert np.array_equal(traj.q[:, 0], q0) and np.array_equal(traj.p[:, 0], p0)
    assert np.allclose(traj.qdot[:, 0], v0, atol=1e-12)
    assert np.allclose(traj.p, H.momentum(traj.q, traj.qdot), atol=1e-12)


def test_substeps_record_every_kth_step():
    arm = arms.load("2dof")
    q0, v0 = initial_states(3, 2)
    tau = sinusoidal(3, 40, 2)
    fine, _ = rollout(arm, q0, v0, np.repeat(tau, 2, axis=1)[:, :79], DT / 2, hold="zoh")
    coarse, _ = rollout(arm, q0, v0, tau, DT, substeps=2, hold="zoh")
    assert np.array_equal(coarse, fine[:, ::2])


def test_rollout_rejects_mismatched_shapes_and_unknown_integrators():
    arm = arms.load("2dof")
    with pytest.raises(InputError, match="shapes disagree"):
        rollout(arm, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 10, 3)), DT)
    with pytest.raises(InputError, match="unknown integrator 'rk5'"):
        rollout(arm, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 10, 2)), DT, integrator="rk5")
