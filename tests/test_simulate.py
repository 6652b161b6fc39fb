"""hamcheck.data.simulate and the `hamcheck simulate` command."""

import h5py
import numpy as np
import pytest

import hamcheck.data
from hamcheck.data.filters import Filters, rejections
from hamcheck.errors import InputError
from hamcheck.oracles import MujocoOracle, PinocchioHamiltonian


def test_simulate_shapes_meta_and_momenta():
    traj = hamcheck.data.simulate("2dof", "sinusoidal", n=12, length=200, seed=3)
    assert (traj.n, traj.length, traj.dof) == (12, 200, 2) and traj.dt == 2e-4
    meta = traj.meta
    for key in ("arm", "arm_xml", "arm_sha256", "policy", "params", "seed", "integrator",
                "substeps", "torque_hold", "rejected", "drawn", "hamcheck_version"):  # fmt: skip
        assert key in meta
    assert meta["arm"] == "2dof" and meta["policy"] == "sinusoidal" and meta["integrator"] == "rk4"
    assert meta["params"]["amplitude"].shape == (12, 2, 5)
    assert np.abs(traj.q[:, 0]).max() < np.pi / 3 and np.abs(traj.qdot[:, 0]).max() < np.pi / 3
    H = PinocchioHamiltonian("2dof")  # the other engine: p = M(q) q̇ at every recorded state
    assert np.allclose(traj.p, H.momentum(traj.q, traj.qdot), atol=1e-12)
    # the recorded torques are the policy's: rebuild them from the stored parameters
    from hamcheck.data.policies import record_times, sum_of_sines

    params = meta["params"]
    rebuilt = sum_of_sines(
        params["amplitude"], params["omega"], params["phase"], record_times(200, 2e-4)
    )
    assert np.allclose(traj.tau, rebuilt, atol=1e-14)


def test_simulate_is_reproducible_from_the_seed():
    a = hamcheck.data.simulate("3dof", "gp", n=5, length=100, seed=7)
    b = hamcheck.data.simulate("3dof", "gp", n=5, length=100, seed=7)
    c = hamcheck.data.simulate("3dof", "gp", n=5, length=100, seed=8)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.p, b.p) and np.array_equal(a.tau, b.tau)
    assert not np.array_equal(a.q, c.q)


def test_filters_reject_report_and_redraw():
    tight = Filters(max_qvel=0.8)
    traj = hamcheck.data.simulate("2dof", "zero", n=10, length=50, seed=0, filters=tight)
    assert traj.n == 10 and np.abs(traj.qdot).max() <= 0.8
    rejected = traj.meta["rejected"]
    assert rejected["qvel"] > 0 and traj.meta["n_rejected"] >= rejected["qvel"]
    assert traj.meta["drawn"] >= 10 + traj.meta["n_rejected"]
    with pytest.raises(InputError, match=r"kept only 0 of 5 trajectories after 40 draws.*qvel 40"):
        hamcheck.data.simulate(
            "2dof", "zero", n=5, length=20, filters=Filters(max_qvel=0.0), max_draws=40
        )


def test_the_head_of_a_set_is_the_set_s_first_trajectories():
    """simulate(..., head=k) is simulate(...)[:k] bit for bit, also when the k trajectories
    span several rounds (the filters reject about half of the draws here), at a fraction of
    the draws."""
    from hamcheck.files import data_sha256

    tight = Filters(max_qvel=0.8)
    whole = hamcheck.data.simulate("2dof", "zero", n=60, length=30, seed=3, filters=tight)
    for k in (40, 1, 7):  # 40 spans two rounds; 1 and 7 the first round alone
        head = hamcheck.data.simulate("2dof", "zero", n=60, length=30, seed=3, filters=tight,
                                      head=k)  # fmt: skip
        assert head.n == k and data_sha256(head) == data_sha256(whole.select(slice(0, k)))
        assert np.array_equal(head.qdot, whole.qdot[:k])
    assert head.meta["drawn"] == 60 < whole.meta["drawn"]  # the first round only
    with pytest.raises(InputError, match=r"head must be in 1..n \(60\), got 61"):
        hamcheck.data.simulate("2dof", "zero", n=60, length=30, head=61)


def test_3dof_keeps_away_from_gimbal_lock():
    traj = hamcheck.data.simulate("3dof", "sinusoidal", n=30, length=300, seed=1)
    assert np.abs(traj.q[..., 1]).max() < np.pi / 2
    assert np.abs(traj.qdot).max() <= 10


def test_rejections_on_hand_made_trajectories():
    dt = 0.1
    qpos = np.zeros((5, 4, 2))
    qvel = np.zeros((5, 4, 2))
    energy = np.ones((5, 4))
    qvel[1, 2, 0] = 11.0  # too fast (and accelerating too hard)
    energy[2, 3] = 501.0  # too much energy
    energy[3] = [1.0, 2.0, 5.5, 3.0]  # grew past 5x its start
    qpos[4, 1, 1] = 2.0  # past the joint bound
    out = rejections(qpos, qvel, energy, dt, Filters(max_qacc=1e9, max_abs_q=(np.inf, 1.6)))
    assert out["qvel"].tolist() == [False, True, False, False, False]
    assert out["energy"].tolist() == [False, False, True, False, False]
    assert out["energy_growth"].tolist() == [False, False, True, True, False]
    assert out["joint_range"].tolist() == [False, False, False, False, True]
    assert not out["qacc"].any() and not out["non_finite"].any()
    assert rejections(qpos, qvel, energy, dt, Filters())["qacc"].tolist() == [
        False,
        True,
        False,
        False,
        False,
    ]
    energy[0, 1] = np.nan
    assert rejections(qpos, qvel, energy, dt, Filters())["non_finite"][0]


def test_oracle_reproduces_a_dataset_bit_for_bit(tmp_path):
    traj = hamcheck.data.simulate(
        "2dof", "spline", n=4, length=150, seed=2, integrator="implicit", substeps=2
    )
    path = hamcheck.data.save(traj, tmp_path / "d.h5")
    back = hamcheck.data.load(path)
    ref = MujocoOracle.for_dataset("2dof", back.meta).reference(back)
    assert np.array_equal(ref.q, back.q) and np.array_equal(ref.qdot, back.qdot)
    assert np.allclose(ref.p, back.p, rtol=0, atol=1e-14)
    # from (q0, p0) alone, q̇0 comes back through M⁻¹: equal to round-off
    alone = MujocoOracle.for_dataset("2dof", back.meta).rollout(
        back.q[:, 0], back.p[:, 0], back.tau, back.dt
    )
    assert np.allclose(alone.q, back.q, rtol=0, atol=1e-12)


def test_cli_simulate_writes_a_valid_dataset(tmp_path, cli):
    out = tmp_path / "test.h5"
    res = cli(
        "simulate",
        "--arm",
        "2dof",
        "--policy",
        "gp",
        "--n",
        "6",
        "--length",
        "120",
        "--out",
        str(out),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert "wrote" in res.stdout and "6 trajectories x 120 steps" in res.stdout
    traj = hamcheck.data.load(out)
    assert traj.n == 6 and traj.meta["policy"] == "gp" and traj.meta["arm"] == "2dof"
    with h5py.File(out) as f:
        assert f.attrs["format"] == "hamcheck-trajectories"


@pytest.mark.parametrize(
    "args,message",
    [
        (["--arm", "4dof"], "neither a shipped arm"),
        (["--policy", "sine"], "unknown torque policy 'sine'"),
        (["--n", "0"], "Invalid value for '--n'"),
        (["--integrator", "rk5"], "Invalid value for '--integrator'"),
    ],
)
def test_cli_simulate_bad_input_is_one_line_and_exit_2(tmp_path, cli, args, message):
    out = tmp_path / "x.h5"
    res = cli(
        "simulate",
        *args,
        "--n" if "--n" not in args else "--seed",
        "3" if "--n" not in args else "0",
        "--length",
        "10",
        "--out",
        str(out),
        "--quiet",
    )
    assert res.returncode == 2, res.stderr
    assert message in res.stderr and "Traceback" not in res.stderr
    assert res.stderr.strip().count("\n") == 0, res.stderr
    assert not out.exists()


def test_the_policy_help_lists_the_policies_tuple():
    """Written out in the CLI, which imports no numpy for --help: equal to the tuple."""
    from hamcheck.cli import simulate as cli_simulate
    from hamcheck.data.policies import POLICIES

    assert cli_simulate.POLICIES == POLICIES
    option = next(p for p in cli_simulate.simulate.params if p.name == "policy")
    assert all(name in option.help for name in POLICIES)
