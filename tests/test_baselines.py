"""The reference generators ``hold`` and ``constant-velocity`` (hamcheck.generators.baselines)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import run_python
from hamcheck import registry
from hamcheck.errors import InputError
from hamcheck.generators.baselines import ConstantVelocity, Hold
from hamcheck.testing import check_generator, make_request

BASELINES = (Hold, ConstantVelocity)


@pytest.mark.parametrize("cls", BASELINES)
@pytest.mark.parametrize("arm", ["2dof", "3dof"])
def test_conforms_and_is_causal(cls, arm):
    """Shapes, dt and torques, the exact first state, determinism and prefix consistency."""
    report = check_generator(cls, arm, lengths=(1, 2, 10, 300), n=3)
    assert report == {"generator": cls.name, "lengths": [1, 2, 10, 300], "causal": True}


@pytest.mark.parametrize("cls", BASELINES)
def test_registered_causal_and_seed_independent(cls):
    assert registry.get("generators", cls.name) is cls
    assert cls.causal is True
    request = make_request("2dof", n=4, length=50, seed=3)
    gen = cls.load("2dof")
    a, b = gen.sample(request), gen.sample(replace(request, seed=99))
    assert (a.n, a.length, a.dof) == (4, 50, 2)
    assert np.array_equal(a.q[:, 0], request.q0) and np.array_equal(a.p[:, 0], request.p0)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.p, b.p)  # no noise: seeds agree
    assert a.tau is request.tau and a.dt == request.dt


def test_hold_repeats_the_initial_state():
    request = make_request("3dof", n=2, length=40, seed=1)
    traj = Hold.load(request.arm).sample(request)
    assert np.array_equal(traj.q, np.repeat(request.q0[:, None], 40, axis=1))
    assert np.array_equal(traj.p, np.repeat(request.p0[:, None], 40, axis=1))


@pytest.mark.parametrize("arm", ["2dof", "3dof"])
def test_constant_velocity_against_mujocos_mass_matrix(arm):
    """q_t - q_0 = t·Δt·M(q0)⁻¹p0 with M from MuJoCo's mj_fullM, not Pinocchio's CRBA."""
    from hamcheck.arms import mechanics

    request = make_request(arm, n=5, length=30, seed=2)
    traj = ConstantVelocity.load(request.arm).sample(request)
    mass = mechanics.mass_matrix(request.arm.model, request.q0)  # [N, d, d]
    qdot0 = np.linalg.solve(mass, request.p0[..., None])[..., 0]
    t = np.arange(30) * request.dt
    expected = request.q0[:, None] + t[None, :, None] * qdot0[:, None]
    np.testing.assert_allclose(traj.q, expected, rtol=1e-9, atol=1e-13)
    np.testing.assert_array_equal(traj.p, np.repeat(request.p0[:, None], 30, axis=1))


def test_constant_velocity_first_step_is_the_simulators():
    """Its first step matches a finite difference of a 1 µs MuJoCo rollout from (q0, p0)."""
    from hamcheck.oracles import MujocoOracle

    request = make_request("2dof", n=4, length=2, seed=4)
    traj = ConstantVelocity.load(request.arm).sample(request)
    h = 1e-6
    sim = MujocoOracle(request.arm).rollout(request.q0, request.p0, np.zeros((4, 2, 2)), h)
    fd = (sim.q[:, 1] - sim.q[:, 0]) / h  # q̇0 + O(h q̈)
    np.testing.assert_allclose((traj.q[:, 1] - traj.q[:, 0]) / request.dt, fd, atol=1e-4)


@pytest.mark.parametrize("cls", BASELINES)
def test_refuses_options_checkpoints_and_guidance(cls):
    with pytest.raises(InputError, match=f"{cls.name} has no option\\(s\\) steps"):
        cls.load("2dof", steps=5)
    with pytest.raises(InputError, match="needs no checkpoint"):
        cls.load("2dof", checkpoint="model.pt")

    class Snis:
        name = "snis"

    gen = cls.load("2dof")
    request = make_request("2dof", n=1, length=3)
    with pytest.raises(InputError, match="takes no guidance"):
        gen.sample(request, Snis())
    gen.sample(request, "none")  # the pipeline's no-guidance forms are fine
    gen.sample(request, type("NoGuidance", (), {"name": "none"})())


def test_no_torque_import():
    code = (
        "import sys\n"
        "from hamcheck.generators.baselines import ConstantVelocity, Hold\n"
        "from hamcheck.testing import make_request\n"
        "r = make_request('2dof', n=2, length=5)\n"
        "Hold.load('2dof').sample(r); ConstantVelocity.load('2dof').sample(r)\n"
        "print('TORCH', 'torch' in sys.modules)\n"
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert "TORCH False" in proc.stdout
