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
