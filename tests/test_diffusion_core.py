"""Diffusion core: cosine schedule, encodings, normaliser and the DDIM loop."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from hamcheck.guidance.none import NoGuidance
from hamcheck.nn.diffusion_core import (
    CosineSchedule,
    StateNormaliser,
    fourier_step_encoding,
    sinusoidal_time_encoding,
)
from hamcheck.sampling.ddim import DDIMSampler, ddim_sigma, ddim_timesteps
from hamcheck.sampling.observed import Observed

torch.set_num_threads(1)  # 2 shared cores: more threads only oversubscribe


def test_cosine_schedule_matches_closed_form():
    sched = CosineSchedule(1000)
    k = torch.arange(900)  # before β is clipped at 0.999
    f = lambda u: math.cos((u / 1000 + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    expected = torch.tensor([f(i + 1) / f(0) for i in k.tolist()], dtype=torch.float64)
    assert torch.allclose(sched.alphas_cumprod[:900], expected, rtol=1e-10)
    table = sched.alphas_cumprod
    assert torch.all(table[1:] < table[:-1]) and table[0] > 0.9999 and table[-1] < 1e-6
    assert sched.betas.max() <= 0.999 + 1e-12
    assert torch.equal(sched.alpha_bar(k), table[:900]) and float(sched.alpha_bar(-1)) == 1.0


def test_clean_estimate_inverts_add_noise():
    sched = CosineSchedule(1000)
    s0, eps = torch.randn(3, 7, 4, dtype=torch.float64), torch.randn(3, 7, 4, dtype=torch.float64)
    k = torch.tensor([0, 500, 998])
    s_k = sched.add_noise(s0, eps, k)
    assert torch.allclose(sched.clean_estimate(s_k, eps, k), s0, atol=1e-8)
    assert torch.allclose(sched.implied_noise(s_k, s0, k), eps, atol=1e-8)


def test_ddim_grid_includes_last_step_and_ends_clean():
    grid = ddim_timesteps(1000, 20)
    assert len(grid) == 20 and grid[0] == 999 and grid[-1] == 0
    assert all(a > b for a, b in itertools.pairwise(grid))
    assert ddim_timesteps(1000, 1) == [999]
    with pytest.raises(ValueError):
        ddim_timesteps(1000, 0)


def test_ddim_sigma_eta_one_is_ddpm_posterior():
    alpha_bar, alpha_bar_prev = 0.3, 0.6
    beta_tilde = (1 - alpha_bar_prev) / (1 - alpha_bar) * (1 - alpha_bar / alpha_bar_prev)
    assert ddim_sigma(1.0, alpha_bar, alpha_bar_prev) == pytest.approx(math.sqrt(beta_tilde))
    assert ddim_sigma(0.0, alpha_bar, alpha_bar_prev) == 0.0


def test_normaliser_round_trip_and_constant_dimension():
    norm = StateNormaliser(3)
    data = torch.randn(50, 10, 3) * torch.tensor([2.0, 0.5, 0.0]) + torch.tensor([1.0, -1.0, 3.0])
    norm.fit(data)
    z = norm.normalise(data)
    assert torch.allclose(z[..., :2].reshape(-1, 2).std(0), torch.ones(2), atol=1e-5)
    assert float(norm.std[2]) == 1.0  # a constant dimension is not divided by zero
    assert torch.allclose(norm.unnormalise(z), data, atol=1e-5)


def test_time_encoding_is_absolute_and_step_encoding_distinct():
    short = sinusoidal_time_encoding(torch.arange(10.0), 32)
    long = sinusoidal_time_encoding(torch.arange(1000.0), 32)
    assert short.shape == (10, 64) and torch.equal(short, long[:10])
    steps = fourier_step_encoding(torch.arange(1000), 64)
    assert steps.shape == (1000, 128)
    assert torch.cdist(steps[:-1:50], steps[1::50]).min() > 1e-3  # neighbours differ


class _OracleDenoiser:
    """The exact ε-predictor of a dataset holding one point s*: ε = (x - √ᾱ s*)/√(1-ᾱ)."""

    def __init__(self, sched, target):
        self.sched, self.target, self.calls = sched, target, 0

    def __call__(self, x, k, step):
        self.calls += 1
        alpha_bar = float(self.sched.alpha_bar(k))
        return (x - alpha_bar**0.5 * self.target) / (1 - alpha_bar) ** 0.5


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_ddim_with_exact_denoiser_recovers_the_data_point(eta):
    sched = CosineSchedule(1000)
    target = torch.randn(2, 9, 4, dtype=torch.float64).clamp(-3, 3)
    oracle = _OracleDenoiser(sched, target)
    sampler = DDIMSampler(sched, steps=20, eta=eta, clip=5.0)
    x_init = torch.randn(2, 9, 4, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    out = sampler.sample(oracle, x_init, NoGuidance(), torch.Generator().manual_seed(1))
    assert oracle.calls == 20
    assert torch.allclose(out, target, atol=1e-6)


def test_observed_rows_are_imposed_exactly():
    sched = CosineSchedule(1000)
    target = torch.zeros(2, 6, 4, dtype=torch.float64)
    known = torch.randn(2, 1, 4, dtype=torch.float64)
    observed = Observed(torch.tensor([0]), known, torch.randn(2, 1, 4, dtype=torch.float64))
    sampler = DDIMSampler(sched, steps=5)
    out = sampler.sample(
        _OracleDenoiser(sched, target), torch.randn(2, 6, 4, dtype=torch.float64), NoGuidance(),
        torch.Generator().manual_seed(0), observed,
    )  # fmt: skip
    assert torch.equal(out[:, :1], known)
    assert torch.allclose(out[:, 1:], target[:, 1:], atol=1e-6)
