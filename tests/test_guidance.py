"""Guidance strategies: none / gradient / snis on a toy model (both generators); one SNIS
step against a computation of its own is tests/test_guidance_snis.py."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from diffusion_helpers import NumpyQuadratic, oscillator_data, quadratic_h, request_from
from hamcheck import registry
from hamcheck.errors import InputError
from hamcheck.generators.dpf import DPF
from hamcheck.generators.transformer import TransformerDiffusion
from hamcheck.guidance.gradient import GradientGuidance, parse_window
from hamcheck.guidance.none import NoGuidance
from hamcheck.guidance.snis import SNISGuidance
from hamcheck.guidance.sources import NumpyEnergy, TorchEnergy
from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS
from hamcheck.train.diffusion_training import train_diffusion

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data():
    return oscillator_data()


@pytest.fixture(scope="module")
def generators(tmp_path_factory, data):
    root = tmp_path_factory.mktemp("guidance")
    train_diffusion(data, DPF_PRESETS["tiny"], root / "dpf.pt", arm="2dof", progress=False)
    train_diffusion(data, TRANSFORMER_PRESETS["tiny"], root / "tr.pt", arm="2dof", progress=False)
    return {
        "dpf": lambda **o: DPF.load("2dof", root / "dpf.pt", **o),
        "transformer": lambda **o: TransformerDiffusion.load("2dof", root / "tr.pt", **o),
    }


def energy_of(traj, lag: int = 1, form: str = "state") -> np.ndarray:
    """E of eq. 11-12 under the toy H, evaluated independently of the guidance code
    (``lag`` k: row i + k against one Euler step of k·Δt from row i; ``form="momentum"``:
    the position half as (q_{i+k} − q_i)/(k·Δt) against p_i, the toy's M being 1)."""
    k, h = lag, lag * traj.dt
    q_pred = traj.q[:, :-k] + h * traj.p[:, :-k]
    p_pred = traj.p[:, :-k] + h * (traj.tau[:, :-k] - traj.q[:, :-k])
    r_q = traj.q[:, k:] - q_pred
    if form == "momentum":
        r_q = r_q / h
    return (r_q**2).sum((1, 2)) + ((traj.p[:, k:] - p_pred) ** 2).sum((1, 2))


def test_registry_names():
    assert registry.get("guidance", "none") is NoGuidance
    assert registry.get("guidance", "gradient") is GradientGuidance
    assert registry.get("guidance", "snis") is SNISGuidance
    assert registry.get("generators", "dpf") is DPF


def test_energy_sources_agree():
    q, p, tau = (torch.randn(3, 9, 2, dtype=torch.float64) for _ in range(3))
    torch_e = TorchEnergy(quadratic_h).energy(q, p, tau, 0.01)
    numpy_e = NumpyEnergy(NumpyQuadratic()).energy(q, p, tau, 0.01)
    assert torch.allclose(torch_e, numpy_e, rtol=1e-10)


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_gradient_guidance_lowers_energy(generators, data, kind):
    gen = generators[kind]()
    request = request_from(data, n=6, length=20, seed=2)
    plain = gen.sample(request, NoGuidance())
    guided = gen.sample(request, GradientGuidance(quadratic_h, eta=0.05, inner_steps=5))
    normalised = gen.sample(
        request, GradientGuidance(quadratic_h, eta=0.05, normalize=True, inner_steps=50)
    )
    assert np.array_equal(guided.q[:, 0], request.q0)
    assert energy_of(guided).mean() < 0.2 * energy_of(plain).mean()
    assert energy_of(normalised).mean() < energy_of(plain).mean()


def test_default_gradient_step_moves_against_the_gradient(generators, data):
    gen = generators["dpf"]()
    request = request_from(data, n=6, length=20, seed=2)
    plain = energy_of(gen.sample(request, None))
    guided = energy_of(gen.sample(request, GradientGuidance(quadratic_h)))
    assert guided.mean() < plain.mean()


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_snis_lowers_energy_with_a_numpy_oracle(generators, data, kind):
    gen = generators[kind]()
    request = request_from(data, n=8, length=20, seed=7)
    plain = gen.sample(request, SNISGuidance(NumpyQuadratic(), m=1))  # same σ, no choice
    guided = gen.sample(request, SNISGuidance(NumpyQuadratic(), m=8, lam=50.0))
    assert np.array_equal(guided.p[:, 0], request.p0)
    assert energy_of(guided).mean() < energy_of(plain).mean()


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_snis_with_one_candidate_is_unguided_ddim_with_the_same_noise(generators, data, kind):
    request = request_from(data, n=3, length=15, seed=11)
    plain = generators[kind](eta=1.0).sample(request, NoGuidance())
    snis = generators[kind](eta=0.0).sample(request, SNISGuidance(quadratic_h, m=1, noise_eta=1.0))
    np.testing.assert_allclose(snis.q, plain.q, rtol=0, atol=1e-6)
    np.testing.assert_allclose(snis.p, plain.p, rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    "make",
    [
        lambda: GradientGuidance(quadratic_h, eta=0.05, inner_steps=2, window="-5:"),
        lambda: SNISGuidance(NumpyQuadratic(), m=3),
    ],
)
def test_guided_sampling_is_deterministic_per_seed(generators, data, make):
    gen = generators["dpf"]()
    a = gen.sample(request_from(data, n=3, length=12, seed=1), make())
    b = gen.sample(request_from(data, n=3, length=12, seed=1), make())
    c = gen.sample(request_from(data, n=3, length=12, seed=2), make())
    assert np.array_equal(a.q, b.q) and np.array_equal(a.p, b.p)
    assert not np.allclose(a.q[:, 1:], c.q[:, 1:])


def test_an_empty_window_is_no_guidance(generators, data):
    gen = generators["dpf"]()
    request = request_from(data, n=2, length=10, seed=3)
    plain = gen.sample(request, None)
    windowed = gen.sample(request, GradientGuidance(quadratic_h, eta=1.0, window=(0, 0)))
    assert np.array_equal(plain.q, windowed.q)
    assert parse_window("-5:") == slice(-5, None)
    with pytest.raises(InputError):
        parse_window("1:2:3")


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_gradient_guidance_with_a_lag_lowers_the_lagged_energy(generators, data, kind):
    gen = generators[kind]()
    request = request_from(data, n=6, length=20, seed=2)
    plain = gen.sample(request, NoGuidance())
    guidance = GradientGuidance(quadratic_h, eta=0.05, inner_steps=5, lag=5)
    guided = gen.sample(request, guidance)
    assert guidance.lag == 5
    assert np.array_equal(guided.q[:, 0], request.q0)
    assert energy_of(guided, lag=5).mean() < 0.5 * energy_of(plain, lag=5).mean()


def test_snis_with_a_lag_lowers_the_lagged_energy(generators, data):
    gen = generators["dpf"]()
    request = request_from(data, n=8, length=20, seed=7)
    plain = gen.sample(request, SNISGuidance(NumpyQuadratic(), m=1, lag=4))
    guidance = SNISGuidance(NumpyQuadratic(), m=8, lam=50.0, lag=4)
    guided = gen.sample(request, guidance)
    assert guidance.lag == 4
    assert energy_of(guided, lag=4).mean() < energy_of(plain, lag=4).mean()


@pytest.mark.parametrize("source", ["torch", "numpy"])
def test_snis_with_the_momentum_form_lowers_that_energy(generators, data, source):
    # The numpy source needs mass_matrix for this form: the toy's M is the identity.
    class WithMass(NumpyQuadratic):
        def mass_matrix(self, q):
            return np.broadcast_to(np.eye(q.shape[-1]), (*q.shape, q.shape[-1]))

    energy = quadratic_h if source == "torch" else WithMass()
    gen = generators["dpf"]()
    request = request_from(data, n=8, length=20, seed=7)
    plain = gen.sample(request, SNISGuidance(energy, m=1, lag=4, form="momentum"))
    guidance = SNISGuidance(energy, m=8, lam=5.0, lag=4, form="momentum")
    guided = gen.sample(request, guidance)
    assert guidance.form == "momentum"
    assert energy_of(guided, 4, "momentum").mean() < energy_of(plain, 4, "momentum").mean()


def test_a_bad_energy_form_is_an_input_error():
    for cls in (SNISGuidance, GradientGuidance):
        with pytest.raises(InputError, match="form"):
            cls(quadratic_h, form="velocity")


@pytest.mark.parametrize("lag", [0, -3, 1.5, True, "2"])
def test_a_bad_energy_lag_is_an_input_error(lag):
    with pytest.raises(InputError, match="lag"):
        SNISGuidance(quadratic_h, lag=lag)
    with pytest.raises(InputError, match="lag"):
        GradientGuidance(quadratic_h, lag=lag)


def test_bad_guidance_settings_are_input_errors(generators, data):
    gen = generators["dpf"]()
    with pytest.raises(InputError, match="differentiable"):
        gen.sample(request_from(data, n=1, length=5), GradientGuidance(NumpyQuadratic()))
    with pytest.raises(InputError, match="needs an energy"):
        gen.sample(request_from(data, n=1, length=5), "snis")
    with pytest.raises(InputError):
        SNISGuidance(quadratic_h, m=0)
    with pytest.raises(InputError):
        GradientGuidance(quadratic_h, normalize="max")


def test_snis_with_the_pinocchio_oracle_runs(generators, data):
    gen = generators["dpf"]()
    request = request_from(data, n=2, length=8)
    traj = gen.sample(request, SNISGuidance("pinocchio", m=2))
    assert traj.length == 8 and np.array_equal(traj.q[:, 0], request.q0)


def test_gradient_guidance_with_an_hnn_energy(generators, data):
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN

    torch.manual_seed(0)
    hnn = SeparableHNN(HNNArchitecture(dof=2, width=16, depth=1)).eval()
    gen = generators["dpf"]()
    request = request_from(data, n=4, length=15, seed=4)
    source = TorchEnergy(hnn)

    def hnn_energy(traj):
        as_t = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
        return source.energy(as_t(traj.q), as_t(traj.p), as_t(traj.tau), traj.dt).numpy()

    plain = hnn_energy(gen.sample(request, None))
    guided = hnn_energy(gen.sample(request, GradientGuidance(hnn, eta=0.05, inner_steps=5)))
    assert guided.mean() < 0.5 * plain.mean()


def _euler_energy_and_gradient(s, tau, dt):
    """E of eq. 11-12 under the toy H = ½|p|² + ½|q|² (∂H/∂p = p, ∂H/∂q = q) and its gradient
    with respect to the physical states s = [q, p] [B, N, 4], by hand (numpy):
    r_q,t = q_{t+1} − q_t − Δt p_t,  r_p,t = p_{t+1} − p_t − Δt (τ_t − q_t),  E = Σ_t |r_t|²;
    ∂E/∂q_j = 2 r_q,j−1 − 2 r_q,j + 2Δt r_p,j,  ∂E/∂p_j = 2 r_p,j−1 − 2Δt r_q,j − 2 r_p,j
    (terms with j−1 < 0 or j > N−2 absent)."""
    q, p = s[..., :2], s[..., 2:]
    r_q = q[:, 1:] - q[:, :-1] - dt * p[:, :-1]
    r_p = p[:, 1:] - p[:, :-1] - dt * (tau[:, :-1] - q[:, :-1])
    energy = (r_q**2).sum((1, 2)) + (r_p**2).sum((1, 2))
    g_q, g_p = np.zeros_like(q), np.zeros_like(p)
    g_q[:, 1:] += 2 * r_q
    g_p[:, 1:] += 2 * r_p
    g_q[:, :-1] += -2 * r_q + 2 * dt * r_p
    g_p[:, :-1] += -2 * dt * r_q - 2 * r_p
    return energy, np.concatenate([g_q, g_p], axis=-1)


@pytest.mark.parametrize("latent_scale", [False, True])
@pytest.mark.parametrize("inner_steps", [1, 2])
def test_gradient_step_is_eq_14_with_the_latent_scale(latent_scale, inner_steps):
    """One gradient-guided DDIM step on the toy's quadratic energy equals, to 1e-6,
    z̃ = z − η √(1−ᾱ_k) c² ∇_z E (eq. 14: η in absolutely normalised units a, ∇_a E = c ∇_z E
    and a step Δa is c Δa in the latent z, c = ∂z/∂a), repeated ``inner_steps`` times, then
    x_prev = √ᾱ_prev z̃ + √(1−ᾱ_prev) ε̂ (η_DDIM = 0). States are s = μ + σ ⊙ z, so
    ∇_z E = σ ⊙ ∇_s E."""
    from hamcheck.nn.diffusion_core import CosineSchedule
    from hamcheck.sampling.ddim import DDIMSampler
    from hamcheck.sampling.problem import GuidanceProblem
    from hamcheck.sampling.steps import DDIMStep, StepContext

    rng = np.random.default_rng(11)
    B, N, dt, eta, alpha_bar, alpha_bar_prev = 2, 6, 0.1, 0.05, 0.4, 0.7
    mu, sd = rng.normal(size=4), rng.uniform(0.5, 2.0, size=4)
    tau = rng.normal(size=(B, N, 2))
    z, eps = rng.normal(size=(2, B, N, 4))
    c = rng.uniform(0.3, 3.0, size=(N, 4)) if latent_scale else np.ones((N, 4))  # per row, dim
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    problem = GuidanceProblem(
        lambda x: t(mu) + t(sd) * x, t(tau), dt, 2, step_scale=t(c) if latent_scale else None
    )
    # the hand gradient against a central difference of the hand energy
    s = mu + sd * z
    direction = rng.normal(size=s.shape)
    h = 1e-6
    fd = (
        _euler_energy_and_gradient(s + h * direction, tau, dt)[0]
        - _euler_energy_and_gradient(s - h * direction, tau, dt)[0]
    ) / (2 * h)
    grad_s = _euler_energy_and_gradient(s, tau, dt)[1]
    np.testing.assert_allclose((grad_s * direction).sum((1, 2)), fd, rtol=1e-6)

    want = z.copy()
    for _ in range(inner_steps):
        grad_z = sd * _euler_energy_and_gradient(mu + sd * want, tau, dt)[1]
        want = want - eta * np.sqrt(1 - alpha_bar) * c**2 * grad_z
    sampler = DDIMSampler(CosineSchedule(1000), steps=3, clip=None)
    context = StepContext(sampler, None, problem=problem)
    step = DDIMStep(0, 3, 500, 250, alpha_bar, alpha_bar_prev, 0.0, t(z), t(eps), t(z))
    guidance = GradientGuidance(quadratic_h, eta=eta, inner_steps=inner_steps)
    got = guidance.guide(t(z), step, context).numpy()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6, err_msg="x̃0 of eq. 14")
    assert np.abs(want - z).max() > 1e-2  # the step itself is far larger than the tolerance
    if latent_scale and inner_steps == 1:  # and c² is far from c on it
        unscaled = z - eta * np.sqrt(1 - alpha_bar) * c * sd * grad_s
        assert np.abs(unscaled - want).max() > 1e-3
    x_prev = guidance.step(step, context).x_prev.numpy()
    np.testing.assert_allclose(
        x_prev, np.sqrt(alpha_bar_prev) * want + np.sqrt(1 - alpha_bar_prev) * eps, atol=1e-6
    )
