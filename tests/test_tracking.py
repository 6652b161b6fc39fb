"""The tracking torque policy and --torque-scale: torques that fit any arm.

Independent checks: the recorded torques replayed open-loop through MuJoCo (the oracle's
rollout) give the recorded motion back; a reference with no bumps and no initial velocity is
held still against gravity (an arm left to zero torque falls); the torques stay inside the
effort limits; the kept trajectories stay inside the joint ranges; and with the default
filters at least 90 % of the draws are kept on the named robots of example-robot-data."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("pinocchio")

from conftest import run_main
from hamcheck import arms
from hamcheck.arms import robots
from hamcheck.data import simulate
from hamcheck.data.filters import filters_with
from hamcheck.data.policies import sample_policy
from hamcheck.data.reference import joint_bounds
from hamcheck.data.rollout import rollout
from hamcheck.data.tracking import EFFORT_SHARE, held_starts, track
from hamcheck.errors import InputError

needs_robots = pytest.mark.skipif(robots.robots_dir() is None, reason="example-robot-data")
NAMED = ("panda", "ur5", "so101", "kinova", "double_pendulum")


def _robot(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # f_arm notes
        return arms.load(name if name in arms.BUILTIN else f"example-robot-data:{name}")


def test_shapes_start_and_determinism():
    a = simulate("2dof", "tracking", 3, 30, seed=4)
    b = simulate("2dof", "tracking", 3, 30, seed=4)
    c = simulate("2dof", "tracking", 3, 30, seed=5)
    assert a.q.shape == a.p.shape == a.tau.shape == (3, 30, 2)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert not np.array_equal(a.tau, c.tau)
    assert a.meta["policy"] == "tracking" and float(a.meta["params"]["kp"]) == 30.0**2
    # the first row is the drawn state: the rollout starts where the data says
    replay, _ = rollout(arms.load("2dof"), a.q[:, 0], a.qdot[:, 0], a.tau, a.dt)
    np.testing.assert_array_equal(replay[:, 0], a.q[:, 0])


@needs_robots
@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_the_recorded_torques_replay_open_loop_to_the_recorded_motion(name):
    arm = _robot(name)
    traj = simulate(arm, "tracking", 4, 120, seed=1)
    qpos, qvel = rollout(arm, traj.q[:, 0], traj.qdot[:, 0], traj.tau, traj.dt)
    np.testing.assert_allclose(qpos, traj.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qvel, traj.qdot, rtol=0, atol=1e-10)


@needs_robots
def test_a_still_reference_is_held_against_gravity():
    arm = _robot("panda")
    rng = np.random.default_rng(0)
    q0 = np.tile(np.array([0.0, 0.8, 0.0, -0.5, 0.0, 1.5, 0.0]), (2, 1))  # reaching out
    qdot0 = np.zeros_like(q0)
    qpos, _, tau, _ = track(arm, q0, qdot0, 500, 2e-4, rng, amplitude=1e-12)
    assert np.abs(qpos - q0[:, None]).max() < 1e-6  # held
    assert np.abs(tau[:, 0, 1]).min() > 40  # the shoulder holds ~49 N·m of weight up
    fallen, _ = rollout(arm, q0, qdot0, np.zeros_like(tau), 2e-4)
    assert np.abs(fallen - q0[:, None]).max() > 1e-2  # without it, the arm falls


@needs_robots
def test_the_torques_stay_inside_the_effort_limits_and_the_joints_inside_their_ranges():
    arm = _robot("ur5")
    traj = simulate(arm, "tracking", 8, 400, seed=2)
    limit = arm.model.jnt_actfrcrange[:, 1]
    assert (np.abs(traj.tau) <= limit + 1e-12).all()
    low, high = joint_bounds(arm.model)
    assert ((traj.q >= low) & (traj.q <= high)).all()


@needs_robots
def test_a_start_the_arm_cannot_hold_is_redrawn():
    """At rest, a start is held where gravity (MuJoCo's bias force at q̇ = 0, not the
    controller's Pinocchio) asks at most EFFORT_SHARE of each effort limit."""
    import mujoco

    arm = _robot("baxter")  # its shoulders cannot hold every pose within their limits
    model = arm.model
    rng = np.random.default_rng(0)
    low, high = joint_bounds(model)
    q0 = rng.uniform(np.maximum(low, -1.0), np.minimum(high, 1.0), size=(32, model.nv))
    qdot0 = np.zeros_like(q0)

    def gravity_fits(q):
        data = mujoco.MjData(model)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        limit = EFFORT_SHARE * model.jnt_actfrcrange[model.dof_jntid]
        return bool(((data.qfrc_bias >= limit[:, 0]) & (data.qfrc_bias <= limit[:, 1])).all())

    held = np.array([gravity_fits(q) for q in q0])
    assert 0 < held.sum() < len(held)  # the test needs both kinds
    redraws = []

    def redraw(k):
        redraws.append(k)
        return np.tile(q0[held][:1], (k, 1)), np.zeros((k, model.nv))

    q1, qdot1, redrawn = held_starts(model, q0, qdot0, redraw, 200, 2e-4)
    assert redraws == [int((~held).sum())] and redrawn == redraws[0]
    np.testing.assert_array_equal(q1[held], q0[held])  # a held start stays as drawn
    assert all(gravity_fits(q) for q in q1) and not qdot1.any()


@needs_robots
def test_an_arm_that_holds_every_start_draws_the_same_data(monkeypatch):
    from hamcheck.data import simulation

    arm = _robot("ur5")
    drawn = simulate(arm, "tracking", 4, 60, seed=5)
    assert drawn.meta["init_redrawn"] == 0
    monkeypatch.setattr(simulation, "held_starts", lambda m, q0, qdot0, *a, **k: (q0, qdot0, 0))
    np.testing.assert_array_equal(simulate(arm, "tracking", 4, 60, seed=5).tau, drawn.tau)


@needs_robots
@pytest.mark.parametrize("name", [*NAMED, "talos_left_arm", "baxter"])
def test_most_draws_pass_the_default_filters_on_every_named_robot(name):
    traj = simulate(_robot(name), "tracking", 48, 400, seed=3)
    kept = 1 - traj.meta["n_rejected"] / traj.meta["drawn"]
    assert kept >= 0.9, traj.meta["rejected"]


def test_the_paper_policies_barely_move_a_heavy_arm_until_scaled():
    """--torque-scale multiplies the open-loop torques, draw for draw."""
    off = filters_with("2dof", {"max_qvel": np.inf, "max_qacc": np.inf, "max_energy": np.inf,
                                "max_energy_growth": np.inf})  # fmt: skip
    one = simulate("2dof", "sinusoidal", 3, 20, seed=1, filters=off)
    two = simulate("2dof", "sinusoidal", 3, 20, seed=1, filters=off, torque_scale=2.0)
    np.testing.assert_array_equal(two.tau, 2.0 * one.tau)
    assert (one.meta["torque_scale"], two.meta["torque_scale"]) == (1.0, 2.0)


def test_refusals():
    with pytest.raises(InputError, match="tracking policy's torques depend on the state"):
        sample_policy("tracking", 2, 1, 10, 2e-4, 0)
    with pytest.raises(InputError, match="torque_scale scales the open-loop policies"):
        simulate("2dof", "tracking", 1, 10, torque_scale=2.0)
    with pytest.raises(InputError, match="positive finite"):
        simulate("2dof", "gp", 1, 10, torque_scale=float("nan"))
    with pytest.raises(InputError, match="bandwidth must be a positive"):
        track("2dof", np.zeros((1, 2)), np.zeros((1, 2)), 5, 2e-4, np.random.default_rng(),
              bandwidth=0.0)  # fmt: skip


def test_the_cli_takes_tracking_and_torque_scale(tmp_path, capsys):
    out = tmp_path / "d.h5"
    code, stdout, err = run_main(capsys, "simulate", "--policy", "tracking", "--n", 2,
                                 "--length", 10, "--out", out, "--quiet")  # fmt: skip
    assert code == 0 and "(tracking," in stdout, err
    code, _, err = run_main(capsys, "simulate", "--policy", "gp", "--torque-scale", "0",
                            "--out", tmp_path / "e.h5", "--quiet")  # fmt: skip
    assert code == 2 and "--torque-scale" in err and not (tmp_path / "e.h5").exists()


def test_simulating_leaves_torchs_thread_count_alone():
    """Pinocchio's threaded RNEA sets OpenMP's thread count, which torch shares."""
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        simulate("2dof", "zero", 4, 20)
        simulate("2dof", "tracking", 4, 20)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
