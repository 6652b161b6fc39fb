"""hnn-rollout: shapes, exact first state, determinism, energy behaviour per integrator; the
fused path (analytic HNN gradient, TorchScript or Python) against the autograd reference."""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hamcheck.errors import InputError
from hamcheck.generators.base import Generator
from hamcheck.generators.hnn_rollout import (
    HOLDS,
    INTEGRATORS,
    HNNRollout,
    fused_applies,
    rollout,
)
from hamcheck.nn.hnn import HNNArchitecture, HNNHamiltonian, SeparableHNN, hamiltonian_grad
from hamcheck.train.hnn import train_hnn
from hamcheck.train.presets import get_preset
from hamcheck.types import SampleRequest, check_answer
from hnn_models import random_hnn, random_states
from hnn_systems import Oscillator, TwoLinkArm, simulate

ARM2 = SimpleNamespace(name="synthetic-2link", sha256="1" * 64, dof=2)


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Every test here at one torch thread (conftest.one_torch_thread)."""


def _random_hnn(seed=0):
    torch.manual_seed(seed)
    return SeparableHNN(HNNArchitecture(dof=2, width=16, depth=2)).double().eval()


def _request(n=4, length=30, dt=1e-2, seed=0, p_scale=0.5):
    rng = np.random.default_rng(seed)
    return SampleRequest(
        ARM2,
        q0=rng.uniform(-1, 1, (n, 2)),
        p0=p_scale * rng.uniform(-1, 1, (n, 2)),
        tau=0.3 * rng.normal(size=(n, length, 2)),
        dt=dt,
        seed=seed,
    )


@pytest.mark.parametrize("integrator", ["symplectic-euler", "leapfrog", "rk4"])
def test_shapes_first_state_and_determinism(integrator):
    gen = HNNRollout.load(ARM2, hamiltonian=_random_hnn(), integrator=integrator)
    assert isinstance(gen, Generator)
    req = _request()
    a = gen.sample(req, None)
    assert (a.n, a.length, a.dof) == (4, 30, 2)
    assert np.array_equal(a.q[:, 0], req.q0) and np.array_equal(a.p[:, 0], req.p0)
    assert np.array_equal(a.tau, req.tau) and a.dt == req.dt
    b = gen.sample(req, "none")
    assert np.array_equal(a.q, b.q) and np.array_equal(a.p, b.p)
    assert a.meta["integrator"] == integrator
    # batched = one at a time (no cross-talk between trajectories)
    one = gen.sample(SampleRequest(ARM2, req.q0[2:3], req.p0[2:3], req.tau[2:3], req.dt), None)
    np.testing.assert_allclose(one.q[0], a.q[2], rtol=1e-12, atol=1e-14)


def test_symplectic_euler_is_the_documented_update():
    osc = Oscillator(dof=2)
    req = _request(length=3)
    q, p = rollout(
        osc, torch.from_numpy(req.q0), torch.from_numpy(req.p0), torch.from_numpy(req.tau), req.dt
    )
    q0, p0, dt = req.q0, req.p0, req.dt
    p1 = p0 + dt * (req.tau[:, 0] - osc.k * q0)
    q1 = q0 + dt * p1 / osc.m
    np.testing.assert_allclose(p[:, 1].numpy(), p1, rtol=1e-14)
    np.testing.assert_allclose(q[:, 1].numpy(), q1, rtol=1e-14)


def _energy_errors(system, integrator, dts, p_scale, horizon=2.0):
    energy = system if isinstance(system, SeparableHNN) else system.torch_energy
    req = _request(n=3, length=2, p_scale=p_scale)
    out = []
    for dt in dts:
        length = round(horizon / dt) + 1
        zero = torch.zeros(3, length, 2, dtype=torch.float64)
        q, p = rollout(
            energy, torch.from_numpy(req.q0), torch.from_numpy(req.p0), zero, dt, integrator
        )
        with torch.no_grad():
            h = energy(q, p)
        out.append(float((h - h[:, :1]).abs().mean()))
    return np.array(out)


def _orders(errs):
    return np.log2(errs[:-1] / errs[1:])


# Measured orders of the mean |H(t) - H(0)| over 2 s at dt, dt/2, dt/4 (zero torque; the
# test uses 1 s):
#   oscillator (separable): symplectic Euler 1.0, leapfrog 2.0, RK4 5.0 (energy superconverges)
#   two-link arm (non-separable, analytic): symplectic Euler 0.98, leapfrog 0.99, RK4 4.0
@pytest.mark.parametrize(
    "system,integrator,order,p_scale",
    [
        (Oscillator(dof=2), "symplectic-euler", 1, 0.5),
        (Oscillator(dof=2), "leapfrog", 2, 0.5),
        (Oscillator(dof=2), "rk4", 4, 0.5),
        (TwoLinkArm(), "symplectic-euler", 1, 0.05),
        (TwoLinkArm(), "leapfrog", 1, 0.05),
        (TwoLinkArm(), "rk4", 4, 0.05),
    ],
)
def test_energy_conserved_to_the_integrators_order_analytic(system, integrator, order, p_scale):
    errs = _energy_errors(system, integrator, [0.02, 0.01, 0.005], p_scale, horizon=1.0)
    assert (_orders(errs) > order - 0.2).all(), errs
    assert np.isfinite(errs).all() and (errs > 0).all()


def test_learned_energy_conserved_to_the_integrators_order():
    # A (random, float64) HNN is non-separable: the explicit symplectic Euler and leapfrog are
    # first order on it. CELU's second derivative jumps at 0, so the HNN's vector field is only
    # Lipschitz and RK4 loses its fourth order; it is still far more accurate.
    hnn = _random_hnn(1)
    dts = [0.2, 0.1, 0.05]
    se = _energy_errors(hnn, "symplectic-euler", dts, 1.0)
    lf = _energy_errors(hnn, "leapfrog", dts, 1.0)
    rk = _energy_errors(hnn, "rk4", dts, 1.0)
    assert (np.abs(_orders(se) - 1) < 0.1).all() and (np.abs(_orders(lf) - 1) < 0.1).all()
    assert (rk < 1e-2 * se).all() and rk[-1] < rk[0]


@pytest.mark.parametrize("hold", ["zoh", "linear"])
def test_rk4_rollout_matches_an_independent_simulation(hold):
    arm = TwoLinkArm()
    ref = simulate(arm, n=3, length=60, dt=2e-3, seed=4, substeps=8, hold=hold)
    gen = HNNRollout.load(ARM2, hamiltonian=arm.torch_energy, integrator="rk4", hold=hold)
    req = SampleRequest(ARM2, ref.q[:, 0], ref.p[:, 0], ref.tau, ref.dt)
    out = gen.sample(req, None)
    assert out.meta["torque_hold"] == hold
    np.testing.assert_allclose(out.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(out.p, ref.p, atol=1e-9)


def test_linear_hold_keeps_leapfrog_second_order_under_torque():
    # With τ(t) the linear interpolant, kicks at τ_i and τ_{i+1} keep Strang splitting second
    # order; holding τ_i over the step (zoh) against the same reference is only first order.
    osc = Oscillator(dof=2)
    errs = {"linear": [], "zoh": []}
    for factor in (1, 2, 4):
        ref = simulate(osc, n=3, length=20 * factor + 1, dt=0.02 / factor, seed=5, hold="linear")
        for hold in errs:
            q, _ = rollout(
                osc,
                torch.from_numpy(ref.q[:, 0]),
                torch.from_numpy(ref.p[:, 0]),
                torch.from_numpy(ref.tau),
                ref.dt,
                "leapfrog",
                hold,
            )
            errs[hold].append(np.abs(q[:, -1].numpy() - ref.q[:, -1]).max())
    assert (_orders(np.array(errs["linear"])) > 1.8).all(), errs
    assert errs["zoh"][-1] > 10 * errs["linear"][-1]


def test_errors_and_loading_from_a_checkpoint(tmp_path):
    with pytest.raises(InputError, match="needs a checkpoint"):
        HNNRollout.load(ARM2)
    with pytest.raises(InputError, match="unknown integrator"):
        HNNRollout.load(ARM2, hamiltonian=_random_hnn(), integrator="euler")
    with pytest.raises(InputError, match="unknown torque hold"):
        HNNRollout.load(ARM2, hamiltonian=_random_hnn(), hold="cubic")
    with pytest.raises(InputError, match="no option"):
        HNNRollout.load(ARM2, hamiltonian=_random_hnn(), steps=3)
    gen = HNNRollout.load(ARM2, hamiltonian=_random_hnn())
    with pytest.raises(InputError, match="takes no guidance"):
        gen.sample(_request(), SimpleNamespace(name="snis"))

    traj = simulate(TwoLinkArm(), n=8, length=40, dt=1e-3, seed=0)
    out = tmp_path / "hnn.pt"
    res = train_hnn(traj, get_preset("hnn", "tiny", epochs=1), seed=0, arm=ARM2, out=out)
    gen = HNNRollout.load(ARM2, checkpoint=out)
    assert gen.checkpoint["sha256"] and gen.checkpoint["path"] == str(out)
    req = _request(length=10)
    direct = HNNRollout.load(ARM2, hamiltonian=res.model).sample(req, None)
    assert np.array_equal(gen.sample(req, None).q, direct.q)
    other = SimpleNamespace(name="3dof", sha256="2" * 64, dof=3)
    with pytest.raises(InputError, match="trained on arm"):
        HNNRollout.load(other, checkpoint=out)


def test_check_answer_catches_a_wrong_first_state():
    req = _request(length=5)
    out = HNNRollout.load(ARM2, hamiltonian=_random_hnn()).sample(req, None)
    bad = type(out)(q=out.q + 1e-12, p=out.p, tau=out.tau, dt=out.dt)
    with pytest.raises(AssertionError, match="start exactly"):
        check_answer(req, bad)


def test_registered_as_a_builtin_generator():
    from hamcheck import registry

    assert registry.get("generators", "hnn-rollout") is HNNRollout


# -- the fused path (hamcheck.nn.hnn_fused) against the autograd reference ----------------------


@pytest.mark.parametrize("route", ["torchscript", "eager"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize(
    "kinetic,dof", [("mlp", 2), ("mlp", 3), ("quadratic", 2), ("quadratic", 3)]
)
def test_fused_gradient_equals_autograd(kinetic, dof, dtype, route):
    # The same ATen kernels in the same order as autograd's backward: equal bit for bit, which
    # is stronger than the 1e-12 (float64) one would otherwise allow for a reordered sum.
    from hamcheck.nn.hnn_fused import fused_grad

    model = random_hnn(kinetic, dof, dtype, seed=dof, depth=3)
    for n in (1, 7):
        q, p, _ = random_states(n, dof, seed=n)
        q, p = 2 * q, 2 * p  # pre-activations of both signs, both branches of celu'
        ref_q, ref_p = hamiltonian_grad(model, q, p)
        got_q, got_p = fused_grad(model, q, p, route=route)
        assert got_q.dtype == dtype and not got_q.is_inference()
        assert torch.equal(got_q, ref_q) and torch.equal(got_p, ref_p)
        if dtype == torch.float64:
            torch.testing.assert_close(got_q, ref_q, rtol=1e-12, atol=0)
            torch.testing.assert_close(got_p, ref_p, rtol=1e-12, atol=0)


@pytest.mark.parametrize("n", [1, 5])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("kinetic", ["mlp", "quadratic"])
@pytest.mark.parametrize("integrator", ["symplectic-euler", "leapfrog", "rk4"])
@pytest.mark.parametrize("features", ["normalised", "trig"])
def test_fused_rollout_is_the_autograd_rollout(features, integrator, kinetic, dtype, n):
    # float32 models (as trained) with float64 states, and the model cast to double: the fused
    # loops repeat the step functions' arithmetic op for op, so the trajectories are identical.
    dof = 3 if kinetic == "quadratic" or features == "trig" else 2
    model = random_hnn(kinetic, dof, dtype, seed=n, features=features)
    q0, p0, tau = random_states(n, model.arch.dof, seed=7)
    if features == "trig":
        q0 = 2 * q0  # angles past ±π/2: sin and cos of both signs
    for hold in HOLDS:
        ref = rollout(model, q0, p0, tau, 0.05, integrator, hold, backend="autograd")
        for backend in ("auto", "fused", "fused-eager"):
            q, p = rollout(model, q0, p0, tau, 0.05, integrator, hold, backend=backend)
            assert torch.equal(q, ref[0]) and torch.equal(p, ref[1]), (backend, hold)
    assert (ref[0][:, -1] != q0).all()  # it moved


@pytest.mark.parametrize("kinetic, features", [("mlp", "normalised"), ("quadratic", "trig")])
def test_fused_rollout_states_narrower_than_the_model(kinetic, features):
    # float32 states under a float64 model: the step functions' .to(float32) is a rounding, and
    # the fused loops copy into float32 buffers to repeat it (for "trig", sin and cos see the
    # states rounded to float32 and cast back, as the model's own q.to(dtype) does).
    model = random_hnn(kinetic, 2, torch.float64, features=features)
    q0, p0, tau = (x.float() for x in random_states(3, 2))
    for integrator in INTEGRATORS:
        ref = rollout(model, q0, p0, tau, 0.05, integrator, backend="autograd")
        got = rollout(model, q0, p0, tau, 0.05, integrator, backend="fused")
        assert got[0].dtype == torch.float32
        assert torch.equal(got[0], ref[0]) and torch.equal(got[1], ref[1])


def test_generator_takes_the_fused_path_with_the_same_trajectories():
    model = random_hnn("mlp", 2, torch.float32)
    req = _request(n=3, length=15)
    for integrator in INTEGRATORS:
        out = HNNRollout.load(ARM2, hamiltonian=model, integrator=integrator).sample(req, None)
        q0, p0, tau = (torch.from_numpy(x) for x in (req.q0, req.p0, req.tau))
        ref = rollout(model, q0, p0, tau, req.dt, integrator, "linear", backend="autograd")
        assert np.array_equal(out.q, ref[0].numpy()) and np.array_equal(out.p, ref[1].numpy())
        via_adapter = rollout(HNNHamiltonian(model), q0, p0, tau, req.dt, integrator, "linear")
        assert torch.equal(via_adapter[0], ref[0])


def test_backend_choice_and_fallbacks():
    q0, p0, tau = random_states(2, 2)
    assert fused_applies(random_hnn("mlp"), q0, p0, tau)
    assert fused_applies(random_hnn("quadratic"), q0, p0, tau)
    assert fused_applies(HNNHamiltonian(random_hnn("mlp")), q0, p0, tau)
    assert not fused_applies(random_hnn("mass"), q0, p0, tau)  # no fused solve: autograd
    assert fused_applies(random_hnn("quadratic", features="trig"), q0, p0, tau)
    assert not fused_applies(random_hnn("mass", features="trig"), q0, p0, tau)
    assert not fused_applies(Oscillator(dof=2), q0, p0, tau)  # any torch H: autograd
    assert not fused_applies(random_hnn("mlp"), q0.float(), p0, tau)  # mixed dtypes: autograd
    assert not fused_applies(random_hnn("mlp"), q0.requires_grad_(True), p0, tau)
    q0 = q0.detach()
    # "auto" falls back and still integrates; "fused" says why it cannot
    mass = random_hnn("mass")
    a = rollout(mass, q0, p0, tau, 0.05)
    b = rollout(mass, q0, p0, tau, 0.05, backend="autograd")
    assert torch.equal(a[0], b[0])
    with pytest.raises(InputError, match="needs a SeparableHNN"):
        rollout(Oscillator(dof=2), q0, p0, tau, 0.05, backend="fused")
    with pytest.raises(InputError, match="kinetic 'mlp' or 'quadratic'"):
        rollout(mass, q0, p0, tau, 0.05, backend="fused")
    with pytest.raises(InputError, match="unknown rollout backend"):
        rollout(mass, q0, p0, tau, 0.05, backend="jit")


def test_fused_rollout_outputs_are_ordinary_tensors_and_length_one_works():
    model = random_hnn("mlp")
    q0, p0, tau = random_states(2, 2)
    q, p = rollout(model, q0, p0, tau, 0.05)
    assert not q.is_inference() and not p.is_inference()
    hamiltonian_grad(model, q[:, -1], p[:, -1])  # usable by autograd afterwards
    q1, p1 = rollout(model, q0, p0, tau[:, :1], 0.05)
    assert q1.shape == (2, 1, 2) and torch.equal(q1[:, 0], q0) and torch.equal(p1[:, 0], p0)
    with torch.inference_mode():  # the fused path also runs inside inference mode
        qi, _ = rollout(model, q0, p0, tau, 0.05)
    assert torch.equal(qi, q)


@pytest.mark.skipif(not hasattr(torch.jit, "script"), reason="this torch has no TorchScript")
def test_the_torchscript_route_compiles_here():
    # Where TorchScript exists the fast route must not fall back to Python silently.
    from hamcheck.nn.hnn_fused import available_route

    assert available_route() == "torchscript"


def test_a_failing_torchscript_falls_back_to_the_same_code_in_python(monkeypatch):
    from hamcheck.nn import hnn_fused

    def broken(fn):
        raise RuntimeError("no TorchScript here")

    monkeypatch.setattr(hnn_fused, "_SCRIPTED", {})  # forget the compiled functions
    monkeypatch.setattr(torch.jit, "script", broken)
    assert hnn_fused.available_route() == "eager"
    model = random_hnn("quadratic", 3)
    q0, p0, tau = random_states(2, 3)
    ref = rollout(model, q0, p0, tau, 0.05, "leapfrog", backend="autograd")
    got = rollout(model, q0, p0, tau, 0.05, "leapfrog", backend="fused")
    assert torch.equal(got[0], ref[0]) and torch.equal(got[1], ref[1])


@pytest.mark.slow  # the profiler's first start takes ~2 s
def test_fused_rollout_allocates_nothing_per_step():
    # Every tensor is allocated before the loop: rollouts 5 steps longer allocate no more.
    from torch.profiler import ProfilerActivity, profile

    cases = itertools.product(
        ("mlp", "quadratic"), ("normalised", "trig"), ("fused", "fused-eager")
    )
    for kinetic, features, backend in cases:
        model = random_hnn(kinetic, 3 if kinetic == "quadratic" else 2, features=features)
        counts = []
        for length in (3, 8):
            q0, p0, tau = random_states(1, model.arch.dof, length=length)
            rollout(model, q0, p0, tau, 0.05, backend=backend)  # compiled before profiling
            with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
                for integrator in INTEGRATORS:
                    rollout(model, q0, p0, tau, 0.05, integrator, backend=backend)
            counts.append(sum(e.cpu_memory_usage > 0 for e in prof.events()))
        assert counts[0] == counts[1], (kinetic, features, backend, counts)
