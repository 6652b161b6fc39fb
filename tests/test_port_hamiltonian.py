"""The port-Hamiltonian residual: ṗ = −∂H/∂q + τ + f_arm with the arm's own force f_arm.

f_arm is checked against closed forms (damping, springs, servos), against MuJoCo's own
equation of motion (M q̈ + bias − τ) with limits and friction loss, and the metrics against the
exact solution of a damped oscillator; MuJoCo's data of a damped user arm score at the
integrator floor, and the conservative shipped arms carry no f_arm at all.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hamcheck import Trajectories
from hamcheck.arms import forces, from_xml, load
from hamcheck.metrics import QuadraticHamiltonian, hamres, hamres_robust, power_residual

DAMPED = """<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"><flag constraint="{constraint}"/></option>
  <worldbody><body name="a">
    <joint name="j1" type="hinge" axis="0 1 0" damping="0.3" stiffness="2" springref="0.2"
           armature="0.1" frictionloss="{friction}" limited="{limited}" range="-0.5 0.5"/>
    <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" mass="1" contype="0"
          conaffinity="0"/>
    <body pos="0 0 -0.5"><joint name="j2" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="0.5" contype="0"
            conaffinity="0"/>
    </body></body></worldbody>
  <actuator><position joint="j2" kp="3"/></actuator>
</mujoco>"""


def damped_arm(constraint="disable", friction=0.0, limited="false"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        xml = DAMPED.format(constraint=constraint, friction=friction, limited=limited)
        return from_xml(xml, name="damped")


def test_f_arm_closed_form_damping_springs_servo():
    arm = damped_arm()
    rng = np.random.default_rng(0)
    q, qdot, tau = (rng.uniform(-1, 1, size=(7, 2)) for _ in range(3))
    f = forces.arm_forces(arm.model, q, qdot, tau)
    expected = np.stack(
        [-0.3 * qdot[:, 0] - 2.0 * (q[:, 0] - 0.2), -0.1 * qdot[:, 1] - 3.0 * q[:, 1]], axis=1
    )  # damping b q̇, spring k (q - q_ref), position servo kp (ctrl - q) at ctrl 0
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-12)


def test_f_arm_closes_mujocos_equation_of_motion_with_limits_and_friction():
    import mujoco

    arm = damped_arm(constraint="enable", friction=0.4, limited="true")
    assert {"friction loss", "joint limits"} <= set(forces.features(arm.model))
    rng = np.random.default_rng(1)
    q = rng.uniform(-0.7, 0.7, size=(20, 2))  # some beyond the ±0.5 limit of j1
    qdot, tau = rng.uniform(-1, 1, size=(20, 2)), rng.uniform(-1, 1, size=(20, 2))
    f = forces.arm_forces(arm.model, q, qdot, tau)
    data = mujoco.MjData(arm.model)
    for i in range(q.shape[0]):  # M q̈ + C q̇ + g = τ + f_arm, MuJoCo's q̈ and bias
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q[i], qdot[i], tau[i]
        mujoco.mj_forward(arm.model, data)
        mass = np.zeros((2, 2))
        mujoco.mj_fullM(arm.model, data, mass)
        np.testing.assert_allclose(
            f[i], mass @ data.qacc + data.qfrc_bias - tau[i], rtol=1e-9, atol=1e-9
        )
    assert np.abs(f[:, 0] + 0.3 * qdot[:, 0] + 2 * (q[:, 0] - 0.2)).max() > 0.1  # constraints act


def test_features_lists_only_what_is_on():
    assert forces.features(damped_arm().model) == [
        "joint damping",
        "joint springs",
        "actuators with bias forces (position/velocity servos)",
    ]  # friction loss 0, limits off, constraint solver disabled, no colliding geoms
    for name in ("2dof", "3dof", "2dof-vertical"):
        assert forces.features(load(name).model) == [] and load(name).conservative


def damped_oscillator(m=2.0, k=8.0, c=0.4, dt=1e-3, steps=2001):
    """The exact solution x = e^{-γt} cos(ω t) of m ẍ + c ẋ + k x = 0, its f_arm = −c ẋ."""
    t = np.arange(steps) * dt
    gamma = c / (2 * m)
    omega = np.sqrt(k / m - gamma**2)
    x = np.exp(-gamma * t) * np.cos(omega * t)
    v = -np.exp(-gamma * t) * (gamma * np.cos(omega * t) + omega * np.sin(omega * t))
    shape = (1, steps, 1)
    zero = np.zeros(shape)
    traj = Trajectories(x.reshape(shape), (m * v).reshape(shape), zero, dt)
    return traj, Trajectories(traj.q, traj.p, zero, dt, f_arm=(-c * v).reshape(shape))


def test_damped_oscillator_scores_at_the_stencil_floor_only_with_f_arm():
    without, with_f = damped_oscillator()
    H = QuadraticHamiltonian(2.0, 8.0)
    raw_without, raw_with = hamres(without, H)[0], hamres(with_f, H)[0]
    assert raw_with < 1e-5 and raw_without > 1e-2  # mean (c ẋ)² without the damping force
    assert hamres_robust(with_f, H)[0] < 1e-9 < hamres_robust(without, H)[0]
    # dH/dt = q̇·f_arm = −c q̇²: the balance holds with f_arm to the stencil's O(dt²)
    assert power_residual(with_f, H)[0] < 1e-4
    np.testing.assert_array_equal(with_f.force, with_f.f_arm)


def test_conservative_arm_records_no_f_arm():
    from hamcheck.data import simulate

    traj = simulate("2dof", "sinusoidal", n=2, length=20, seed=0)
    assert traj.f_arm is None and "f_arm" not in traj.meta
    assert traj.force is traj.tau  # the residuals see exactly the torques, as before


def test_damped_arm_data_carry_f_arm_and_score_at_the_floor(tmp_path):
    from hamcheck.data import load as load_data
    from hamcheck.data import save, simulate
    from hamcheck.scoring import score

    path = tmp_path / "damped.xml"
    path.write_text(DAMPED.format(constraint="enable", friction=0.05, limited="true"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load(path)
        traj = simulate(arm, "gp", n=3, length=120, seed=0)
    assert traj.f_arm is not None and traj.meta["f_arm"] == forces.DEFINITION
    save(traj, tmp_path / "d.h5")
    back = load_data(tmp_path / "d.h5")
    np.testing.assert_array_equal(back.f_arm, traj.f_arm)
    np.testing.assert_array_equal(back.window(50).f_arm, traj.f_arm[:, :50])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = score(back, arm, scale_q=1.0, scale_p=1.0)
    assert result.settings["f_arm"].startswith("computed at every judged state")
    assert np.median(result.values["hamres_oracle_robust"]) < 1e-7
    assert np.median(result.values["power_residual"]) < 1e-3
    stripped = Trajectories(back.q, back.p, back.tau, back.dt)  # f_arm = 0: the old residual
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        old = hamres_robust(stripped, load_oracle(arm), scale_q=1.0, scale_p=1.0)
    assert np.median(old) > 100 * np.median(result.values["hamres_oracle_robust"])


def load_oracle(arm):
    from hamcheck.oracles import PinocchioHamiltonian

    return PinocchioHamiltonian(arm)


def test_file_without_f_arm_reads_as_zero(tmp_path):
    from hamcheck.data import load as load_data
    from hamcheck.data import save

    traj = Trajectories(np.zeros((1, 3, 2)), np.zeros((1, 3, 2)), np.ones((1, 3, 2)), 0.1)
    save(traj, tmp_path / "old.h5")
    back = load_data(tmp_path / "old.h5")
    assert back.f_arm is None
    np.testing.assert_array_equal(back.force, back.tau)


def test_f_arm_shape_is_checked():
    from hamcheck.errors import InputError

    with pytest.raises(InputError, match="f_arm has shape"):
        Trajectories(np.zeros((1, 3, 2)), np.zeros((1, 3, 2)), np.zeros((1, 3, 2)), 0.1,
                     f_arm=np.zeros((1, 3, 1)))  # fmt: skip


def test_torch_backend_adds_f_arm_like_numpy():
    torch = pytest.importorskip("torch")
    import hamcheck.metrics.torch_backend as mt

    _, with_f = damped_oscillator(steps=301)
    H = QuadraticHamiltonian(2.0, 8.0)
    got = mt.hamres(with_f, H)
    assert isinstance(got, torch.Tensor)
    np.testing.assert_allclose(got.numpy(), hamres(with_f, H), rtol=1e-10)
    np.testing.assert_allclose(
        mt.power_residual(with_f, H).numpy(), power_residual(with_f, H), rtol=1e-10
    )


def test_eval_metrics_compute_f_arm_at_the_generated_states(tmp_path):
    """eval's per-call metrics: a generated trajectory brings only (q, p); f_arm is added by
    MuJoCo at those states, so MuJoCo's own rows score at the floor there too."""
    from hamcheck.data import simulate
    from hamcheck.evaluate import batch_metrics

    path = tmp_path / "damped.xml"
    path.write_text(DAMPED.format(constraint="enable", friction=0.05, limited="true"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load(path)
        ref = simulate(arm, "gp", n=3, length=80, seed=1)
        generated = Trajectories(ref.q, ref.p, ref.tau, ref.dt)  # states only, no f_arm
        values, _ = batch_metrics(
            generated, ref, arm=arm, oracle=load_oracle(arm), scales={"q": 1.0, "p": 1.0}
        )
        without = hamres_robust(generated, load_oracle(arm), scale_q=1.0, scale_p=1.0)
    assert np.median(values["hamres_oracle_robust"]) < 1e-7
    assert np.median(values["power_residual"]) < 1e-3
    assert np.median(without) > 100 * np.median(values["hamres_oracle_robust"])


@pytest.mark.parametrize("actuators", ["zero", "off"])
def test_servo_arm_actuators_at_zero_control_or_off(tmp_path, actuators):
    """The policy drives the arm through qfrc_applied either way; its own position servo
    either pulls towards q = 0 (part of f_arm) or is switched off, as recorded."""
    from hamcheck.data import load as load_data
    from hamcheck.data import save, simulate
    from hamcheck.scoring import score

    path = tmp_path / "servo.xml"
    path.write_text(DAMPED.format(constraint="disable", friction=0.0, limited="false"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load(path)
        traj = simulate(arm, "gp", n=2, length=60, seed=0, actuators=actuators)
    assert traj.meta["actuators"] == actuators
    servo = -3.0 * traj.q[..., 1]  # kp (ctrl - q) on j2, ctrl = 0
    damping = -0.1 * traj.qdot[..., 1]
    expected = damping + (servo if actuators == "zero" else 0.0)
    np.testing.assert_allclose(traj.f_arm[..., 1], expected, rtol=1e-10, atol=1e-12)
    save(traj, tmp_path / "d.h5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = score(load_data(tmp_path / "d.h5"), arm, scale_q=1.0, scale_p=1.0)
    assert result.settings["actuators"] == actuators
    assert np.max(result.values["rmse_q"]) == 0.0  # the oracle rolls out the same way
    floor = np.median(result.values["hamres_oracle_robust"])
    stripped = Trajectories(traj.q, traj.p, traj.tau, traj.dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        old = np.median(hamres_robust(stripped, load_oracle(arm), scale_q=1.0, scale_p=1.0))
    assert floor < 1e-6 and old > 100 * floor


def test_unknown_actuators_setting_is_refused():
    from hamcheck.data import simulate
    from hamcheck.errors import InputError

    with pytest.raises(InputError, match="unknown actuators setting 'servo'"):
        simulate("2dof", "zero", n=1, length=3, actuators="servo")
