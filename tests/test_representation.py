"""The diffusion latent's three representations (absolute / offset from the initial state /
average velocity since it) and the network's two targets (ε / v)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hamcheck.guidance.gradient import GradientGuidance
from hamcheck.guidance.sources import TorchEnergy
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.sampling.problem import GuidanceProblem
from hamcheck.train.diffusion_presets import DPF_PRESETS

DOF = 2


def model(representation: str, prediction: str = "epsilon") -> DiffusionModel:
    arch = DPF_PRESETS["tiny"].architecture(DOF, DOF)
    m = DiffusionModel("dpf", arch, DOF, 0.01, clean_observed=True,
                       representation=representation, prediction=prediction)  # fmt: skip
    with torch.no_grad():  # known statistics, as if fitted
        m.states.mean.copy_(torch.tensor([0.3, -0.2, 1.0, 0.5]))
        m.states.std.copy_(torch.tensor([0.8, 0.6, 2.0, 1.5]))
        if representation == "offset":
            m.offsets.std.copy_(torch.tensor([0.05, 0.02, 0.4, 0.3]))
        if representation == "velocity":
            m.velocities.mean.copy_(torch.tensor([0.01, -0.02, 0.1, 0.0]))
            m.velocities.std.copy_(torch.tensor([0.005, 0.002, 0.04, 0.03]))
    return m


def trajectories(b: int = 3, n: int = 7) -> torch.Tensor:
    return torch.randn(b, n, 2 * DOF, generator=torch.Generator().manual_seed(0))


def test_fit_offsets_is_the_rms_of_the_deviation_from_row_0():
    m = DiffusionModel("dpf", DPF_PRESETS["tiny"].architecture(DOF, DOF), DOF, 0.01,
                       representation="offset")  # fmt: skip
    s = trajectories(4, 9) + 3.0
    m.fit_normalisation(s[..., :DOF], s[..., DOF:], s[..., :DOF])
    d = (s - s[:, :1]).reshape(-1, 2 * DOF)
    assert torch.equal(m.offsets.mean, torch.zeros(2 * DOF))
    assert torch.allclose(m.offsets.std, (d**2).mean(0).sqrt())
    assert torch.allclose(m.states.mean, s.reshape(-1, 2 * DOF).mean(0))


@pytest.mark.parametrize("representation", ["absolute", "offset", "velocity"])
def test_encode_decode_round_trip(representation):
    m, s = model(representation), trajectories()
    z = m.encode(s, s[:, 0])
    assert torch.allclose(m.decode(z, s[:, 0]), s, atol=1e-5)
    if representation == "offset":
        assert torch.equal(z[:, 0], torch.zeros_like(z[:, 0]))  # holding still is z = 0
        assert torch.allclose(z[:, 3], (s[:, 3] - s[:, 0]) / m.offsets.std)
    assert torch.allclose(m.condition(s[:, 0]), (s[:, 0] - m.states.mean) / m.states.std)


def test_fit_velocities_is_the_average_velocity_since_row_0():
    m = DiffusionModel("dpf", DPF_PRESETS["tiny"].architecture(DOF, DOF), DOF, 0.01,
                       representation="velocity")  # fmt: skip
    s = trajectories(4, 9) + 3.0
    m.fit_normalisation(s[..., :DOF], s[..., DOF:], s[..., :DOF])
    rows = [(s[:, i] - s[:, 0]) / i for i in range(1, 9)]  # a loop, not the model's broadcast
    v = torch.cat(rows).reshape(-1, 2 * DOF)
    assert torch.allclose(m.velocities.mean, v.mean(0), atol=1e-6)
    assert torch.allclose(m.velocities.std, v.std(0), atol=1e-6)


def test_velocity_latent_at_another_spacing_and_its_exact_row_0():
    """At a request spacing of half the training Δt, row i sits at position i/2: the latent
    is (s_i - s_0) / (i/2), normalised; row 0 decodes to s_0 exactly."""
    m, s = model("velocity"), trajectories()
    pos = torch.arange(s.shape[1], dtype=torch.float32) * 0.5
    z = m.encode(s, s[:, 0], pos)
    expected = ((s[:, 4] - s[:, 0]) / 2.0 - m.velocities.mean) / m.velocities.std
    assert torch.allclose(z[:, 4], expected, atol=1e-4)
    out = m.decode(z, s[:, 0], pos)
    assert torch.allclose(out, s, atol=1e-4)
    assert torch.equal(out[:, 0], s[:, 0])
    copies = m.decode(z.repeat_interleave(3, 0), s[:, 0], pos.expand(s.shape[0], -1))
    assert torch.allclose(copies, s.repeat_interleave(3, 0), atol=1e-4)


def test_velocity_step_scale_is_the_jacobian_of_the_latent():
    """∂z/∂a by finite differences of encode, against step_scale (0 on row 0)."""
    m, s = model("velocity"), trajectories(1, 5).double()
    m = m.double()
    pos = torch.arange(5, dtype=torch.float64) * 2.0
    scale = m.step_scale(pos)
    h = 1e-6
    for row in (0, 1, 4):
        for j in range(2 * DOF):
            bumped = s.clone()
            bumped[0, row, j] += h * m.states.std[j]  # a = (s - mean) / std moves by h
            if row == 0:
                continue  # row 0 is the given state: never moved, scale 0
            dz = (m.encode(bumped, s[:, 0], pos) - m.encode(s, s[:, 0], pos))[0, row, j] / h
            assert torch.isclose(dz, scale[row, j], rtol=1e-5), (row, j)
    assert torch.equal(scale[0], torch.zeros(2 * DOF, dtype=torch.float64))


def test_decode_repeats_the_initial_state_for_candidate_copies():
    m, s = model("offset"), trajectories()
    z = m.encode(s, s[:, 0]).repeat_interleave(4, 0)  # 4 SNIS candidates per trajectory
    out = m.decode(z, s[:, 0])
    assert torch.allclose(out, s.repeat_interleave(4, 0), atol=1e-5)


def test_old_configs_load_as_absolute():
    config = model("absolute").config()
    del config["representation"]
    assert DiffusionModel.from_config(config).representation == "absolute"
    assert not hasattr(DiffusionModel.from_config(config), "offsets")


@pytest.mark.parametrize("representation", ["offset", "velocity"])
def test_relative_latents_need_a_clean_initial_state_and_a_known_name(representation):
    arch = DPF_PRESETS["tiny"].architecture(DOF, DOF)
    with pytest.raises(ValueError, match="clean_observed"):
        DiffusionModel("dpf", arch, DOF, 0.01, clean_observed=False, representation=representation)
    with pytest.raises(ValueError, match="unknown representation"):
        DiffusionModel("dpf", arch, DOF, 0.01, representation="relative")


class SquareEnergy(TorchEnergy):
    """E = Σ s², so ∇_s E = 2 s: the guided step has a closed form."""

    def __init__(self) -> None:
        super().__init__(None, label="square")

    def energy(self, q, p, tau, dt, lag=1, form="state"):
        return (q**2).sum((1, 2)) + (p**2).sum((1, 2))


def guided_physical(representation: str, s: torch.Tensor, normalize: str) -> torch.Tensor:
    m = model(representation)
    pos = torch.arange(s.shape[1], dtype=torch.float32)
    problem = GuidanceProblem(
        unnormalise=lambda z: m.decode(z, s[:, 0], pos),
        tau=torch.zeros(s.shape[0], s.shape[1], DOF),
        dt=0.01,
        dof=DOF,
        step_scale=m.step_scale(pos),
    )
    context = SimpleNamespace(problem=problem, observed=None)
    step = SimpleNamespace(alpha_bar=0.75)  # size = η √(1 - ᾱ) = η / 2
    guidance = GradientGuidance(SquareEnergy(), eta=0.1, normalize=normalize)
    z = guidance.guide(m.encode(s, s[:, 0], pos), step, context)
    return m.decode(z, s[:, 0], pos)


@pytest.mark.parametrize("normalize", ["none", "l2"])
def test_gradient_step_is_the_same_physical_step_in_both_representations(normalize):
    s = trajectories()
    sigma = model("absolute").states.std
    grad_a = sigma * 2 * s  # ∇ of E with respect to the absolutely normalised state
    if normalize == "l2":
        grad_a = grad_a / grad_a.flatten(1).norm(dim=1).reshape(-1, 1, 1)
    expected = s - 0.05 * sigma * grad_a  # Δs = σ Δa, Δa = -size · grad_a
    for representation in ("absolute", "offset"):
        out = guided_physical(representation, s, normalize)
        # Nothing is imposed here, so row 0 moves like every other row.
        assert torch.allclose(out, expected, atol=1e-5), representation
    if normalize == "none":  # "velocity": row 0 is s_0 by construction and never moves
        out = guided_physical("velocity", s, normalize)
        assert torch.allclose(out[:, 1:], expected[:, 1:], atol=1e-4)
        assert torch.allclose(out[:, 0], s[:, 0], atol=1e-6)


class CleanIsZero(torch.nn.Module):
    """A stand-in network whose ε̂ implies the clean estimate x̂0 = 0 at every token."""

    def __init__(self, schedule) -> None:
        super().__init__()
        self.schedule = schedule
        self.unused = torch.nn.Parameter(torch.zeros(1))  # the generator reads its dtype

    def forward(self, x, k, pos, tau, context=None):
        return x / (1 - self.schedule.alpha_bar(k, like=x)).sqrt().unsqueeze(-1)


@pytest.mark.parametrize("guidance", [None, "snis"])
@pytest.mark.parametrize("representation", ["absolute", "offset", "velocity"])
def test_the_zero_latent_decodes_through_the_generator(representation, guidance):
    """x̂0 = 0 is "hold the initial state" in the offset latent, "the mean state" in the
    absolute one, for plain sampling and for SNIS's candidate copies alike."""
    from diffusion_helpers import oscillator_data, quadratic_h, request_from
    from hamcheck.generators.dpf import DPF
    from hamcheck.guidance.snis import SNISGuidance

    m = model(representation)
    m.net = CleanIsZero(m.schedule)
    strategy = SNISGuidance(quadratic_h, m=3) if guidance else None
    request = request_from(oscillator_data(), n=3, length=12)
    out = DPF(m, arm=None).sample(request, strategy)
    s = torch.as_tensor(np.concatenate([out.q, out.p], -1), dtype=torch.float32)
    s0 = s[:, :1].expand_as(s)
    if representation == "velocity":  # z = 0: the mean average velocity from s_0
        t = torch.arange(s.shape[1], dtype=torch.float32).reshape(1, -1, 1)
        expected = s0 + t * m.velocities.mean
    else:
        expected = s0 if representation == "offset" else m.states.mean.expand_as(s)
    assert torch.allclose(s[:, 1:], expected[:, 1:], atol=1e-5)


@pytest.mark.parametrize("prediction", ["epsilon", "v"])
def test_the_exact_target_gives_back_the_noise_and_the_clean_latent(prediction):
    m = model("offset", prediction)
    gen = torch.Generator().manual_seed(1)
    s0 = torch.randn(4, 6, 2 * DOF, generator=gen)
    eps = torch.randn(4, 6, 2 * DOF, generator=gen)
    k = torch.tensor([0, 10, 500, 999])
    x = m.schedule.add_noise(s0, eps, k)
    target = m.target(s0, eps, k)
    if prediction == "v":  # Salimans & Ho: v = √ᾱ ε - √(1-ᾱ) s0
        alpha_bar = m.schedule.alpha_bar(k).float().reshape(-1, 1, 1)
        assert torch.allclose(
            target, alpha_bar.sqrt() * eps - (1 - alpha_bar).sqrt() * s0, atol=1e-6
        )
    else:
        assert torch.equal(target, eps)
    eps_hat = m.eps(x, target, k.unsqueeze(1).expand(-1, 6))
    assert torch.allclose(eps_hat, eps, atol=1e-4)
    clean = m.schedule.clean_estimate(x[:3], eps_hat[:3], k[:3])  # k = 999: ill-conditioned
    assert torch.allclose(clean, s0[:3], atol=1e-3)


def test_old_configs_predict_the_noise():
    config = model("absolute").config()
    del config["prediction"]
    assert DiffusionModel.from_config(config).prediction == "epsilon"
    with pytest.raises(ValueError, match="unknown prediction"):
        model("absolute", "x0")
