"""One SNIS step (eq. 16-17) against a computation of its own: the candidates of each
trajectory, their weights ∝ exp(-λ E), the categorical draw and the ε̂ handed back.

The harness makes every quantity computable from outside SNIS: the denoiser is linear
(ε̂ = a·x) and records what it is called with, nothing is clipped or observed, the
un-normalisation is the identity and E(x0) = Σ x0², so each candidate's clean estimate and
energy follow from the candidate alone (numpy, float64). The trajectories sit far apart, so a
candidate is recognisably its own trajectory's.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hamcheck.guidance.snis import SNISGuidance
from hamcheck.guidance.sources import TorchEnergy
from hamcheck.nn.diffusion_core import CosineSchedule
from hamcheck.sampling.ddim import DDIMSampler
from hamcheck.sampling.problem import GuidanceProblem
from hamcheck.sampling.steps import DDIMStep, StepContext

A = 0.3  # the denoiser's ε̂ = A·x
ROWS, DOF = 3, 1
SPREAD = 50.0  # distance between the trajectories' clean estimates


class SquareEnergy(TorchEnergy):
    """E = Σ q² + Σ p² of each trajectory."""

    def __init__(self) -> None:
        super().__init__(None, label="square")

    def energy(self, q, p, tau, dt, lag=1, form="state"):
        return (q**2).sum((1, 2)) + (p**2).sum((1, 2))


class Harness:
    """One SNIS step at grid index ``index`` of a 10-step DDIM grid, for ``b`` trajectories."""

    def __init__(
        self, b: int, index: int = 4, seed: int = 0, scale: float = 1.0, spread: float = SPREAD
    ):
        self.sampler = DDIMSampler(CosineSchedule(1000), steps=10, eta=0.0, clip=None)
        ks = self.sampler.timesteps
        self.k, self.k_prev = int(ks[index]), int(ks[index + 1])
        self.alpha_bar, self.alpha_bar_prev = (
            self.sampler.alpha_bar(self.k),
            self.sampler.alpha_bar(self.k_prev),
        )
        gen = torch.Generator().manual_seed(seed)
        shape = (b, ROWS, 2 * DOF)
        offsets = spread * torch.arange(b, dtype=torch.float64).reshape(b, 1, 1)
        self.x0 = scale * torch.randn(shape, generator=gen, dtype=torch.float64) + offsets
        self.eps = torch.randn(shape, generator=gen, dtype=torch.float64)
        self.x = torch.zeros(shape, dtype=torch.float64)  # SNIS reads only its shape
        self.seen: list[torch.Tensor] = []
        self.seed = seed

    def denoise(self, x, k, step):
        assert k == self.k_prev  # the candidates are judged one level down
        self.seen.append(x.clone())
        return A * x

    def run(self, snis: SNISGuidance):
        step = DDIMStep(4, 10, self.k, self.k_prev, self.alpha_bar, self.alpha_bar_prev, 0.0,
                        self.x, self.eps, self.x0)  # fmt: skip
        problem = GuidanceProblem(
            unnormalise=lambda z: z, tau=torch.zeros(self.x.shape[0], ROWS, DOF), dt=0.01, dof=DOF
        )
        context = StepContext(
            self.sampler, self.denoise, None, problem,
            torch.Generator().manual_seed(self.seed + 1),
            torch.Generator().manual_seed(self.seed + 2),
        )  # fmt: skip
        return snis.step(step, context)

    # -- what SNIS should have done, from outside ------------------------------------------

    def sigma(self) -> float:
        """DDPM's posterior σ (η = 1) from ᾱ_k to ᾱ_{k_prev}."""
        alpha_bar, alpha_bar_prev = self.alpha_bar, self.alpha_bar_prev
        return float(
            np.sqrt((1 - alpha_bar_prev) / (1 - alpha_bar) * (1 - alpha_bar / alpha_bar_prev))
        )

    def mean(self) -> np.ndarray:
        """The DDIM update of each trajectory without noise, [B, rows, S]."""
        coef = np.sqrt(1 - self.alpha_bar_prev - self.sigma() ** 2)
        return np.sqrt(self.alpha_bar_prev) * self.x0.numpy() + coef * self.eps.numpy()

    def energies(self, candidates: np.ndarray) -> np.ndarray:
        """E of each candidate's clean estimate under the linear denoiser, [rows of input]."""
        x0 = candidates * (1 - np.sqrt(1 - self.alpha_bar_prev) * A) / np.sqrt(self.alpha_bar_prev)
        return (x0**2).sum((1, 2))


def expected_weights(energy: np.ndarray, lam: float) -> np.ndarray:
    """exp(-λ E) normalised per trajectory, energy [B, M]."""
    e = -lam * energy
    w = np.exp(e - e.max(1, keepdims=True))
    return w / w.sum(1, keepdims=True)


def candidates_of(h: Harness, m: int) -> np.ndarray:
    """The recorded candidates, [B, M, rows, S] (row b·M + j is candidate j of trajectory b)."""
    (seen,) = h.seen
    return seen.numpy().reshape(-1, m, ROWS, 2 * DOF)


def test_each_trajectory_draws_its_own_candidates():
    b, m = 6, 4
    h = Harness(b)
    h.run(SNISGuidance(SquareEnergy(), m=m, lam=1.0))
    cand = candidates_of(h, m)
    z = (cand - h.mean()[:, None]) / h.sigma()  # the candidates' standard normal noise
    assert np.abs(z).max() < 6  # each trajectory's candidates around its own DDIM update
    assert 0.6 < z.std() < 1.4  # with the posterior σ
    assert not np.allclose(z[:, 0], z[:, 1])  # M distinct draws ...
    assert not np.allclose(z[0], z[1])  # ... and other ones for each trajectory


def test_snis_weights_favour_low_energy():
    """The weights are exp(-λ E) normalised per trajectory, E of each candidate's own clean
    estimate: λ counts, and a lower energy gets the larger weight."""
    b, m, lam = 5, 4, 0.37
    h = Harness(b, scale=2.0)
    snis = SNISGuidance(SquareEnergy(), m=m, lam=lam)
    h.run(snis)
    cand = candidates_of(h, m)
    energy = h.energies(cand.reshape(b * m, ROWS, -1)).reshape(b, m)
    got = snis.last_weights.numpy()
    np.testing.assert_allclose(got, expected_weights(energy, lam), rtol=1e-9, atol=1e-12)
    for row_w, row_e in zip(got, energy, strict=True):
        assert np.argmax(row_w) == np.argmin(row_e)
        assert np.all(np.diff(row_w[np.argsort(row_e)]) <= 0)  # weight falls as E rises
    assert not np.allclose(got, 1 / m, atol=0.05)  # the check had something to see


def test_lambda_zero_weighs_every_candidate_alike():
    h = Harness(3, scale=2.0)
    snis = SNISGuidance(SquareEnergy(), m=4, lam=0.0)
    h.run(snis)
    np.testing.assert_allclose(snis.last_weights.numpy(), 0.25, rtol=1e-12)


def test_the_kept_candidate_is_its_trajectorys_lowest_energy_one_when_weights_are_sharp():
    b, m = 16, 4
    h = Harness(b, scale=2.0)
    result = h.run(SNISGuidance(SquareEnergy(), m=m, lam=50.0))
    cand = candidates_of(h, m)
    energy = h.energies(cand.reshape(b * m, ROWS, -1)).reshape(b, m)
    best = cand[np.arange(b), energy.argmin(1)]
    assert np.array_equal(result.x_prev.numpy(), best)


def test_the_epsilon_handed_back_is_the_kept_candidates():
    b, m = 8, 4
    h = Harness(b, scale=2.0)
    result = h.run(SNISGuidance(SquareEnergy(), m=m, lam=0.5))
    cand = candidates_of(h, m)
    kept = result.x_prev.numpy()
    for i in range(b):  # each kept row is one of its own trajectory's candidates
        assert any(np.array_equal(kept[i], c) for c in cand[i]), i
    assert torch.equal(result.eps_prev, A * result.x_prev)  # the denoiser's ε̂ of that row


def test_the_draw_follows_the_weights():
    """Over many trajectories, the kept candidate's weight has the mean of a categorical draw
    (Σ_j w_j²), not of a uniform one (1/M) or of the largest weight."""
    b, m = 2000, 4
    h = Harness(b, scale=0.6, seed=3, spread=0.0)
    snis = SNISGuidance(SquareEnergy(), m=m, lam=1.0)
    result = h.run(snis)
    cand = candidates_of(h, m)
    w = snis.last_weights.numpy()
    kept = result.x_prev.numpy()
    pick = np.array([next(j for j in range(m) if np.array_equal(kept[i], cand[i, j]))
                     for i in range(b)])  # fmt: skip
    stat = w[np.arange(b), pick].sum()
    mean = (w**2).sum()
    sd = np.sqrt(((w**3).sum(1) - (w**2).sum(1) ** 2).sum())
    assert abs(stat - mean) < 5 * sd
    assert mean - b / m > 20 * sd and w.max(1).sum() - mean > 20 * sd  # the test has power


@pytest.mark.parametrize("m", [1, 3])
def test_one_denoiser_call_per_step_and_none_with_one_candidate(m):
    h = Harness(2)
    result = h.run(SNISGuidance(SquareEnergy(), m=m))
    assert len(h.seen) == (m > 1)
    if m == 1:
        assert result.eps_prev is None
