"""The sampler's fast path gives the reference path's samples, bit for bit.

``DiffusionGenerator.fast`` (the default) calls the network under ``torch.inference_mode``
with the run's constants computed once (``SamplingCache``), the DPF's context tokens gathered
from its query tokens, and the batch in chunks; ``fast = False`` is the previous denoiser
(everything recomputed at every step under ``torch.no_grad``, the network called as in
training). Every optimisation keeps the arithmetic of each number the same, so the samples
must be equal, not close: for DPF and Transformer x none / gradient / SNIS, fixed seeds.

Chunking changes how many rows each matmul has. The BLAS computes a row of a product the same
whatever the other rows (checked here at this machine's shapes, ``rows_independent``); where
it does not, the chunked samples are compared to float32 tolerance instead.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from diffusion_helpers import oscillator_data, quadratic_h, request_from
from hamcheck.generators.diffusion_denoise import chunk_bounds
from hamcheck.generators.dpf import DPF
from hamcheck.generators.transformer import TransformerDiffusion
from hamcheck.guidance.gradient import GradientGuidance
from hamcheck.guidance.snis import SNISGuidance
from hamcheck.nn.diffusion_core import CosineSchedule, fourier_step_encoding, step_encoding_table
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.sampling.ddim import DDIMSampler
from hamcheck.sampling.observed import Observed
from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS

torch.set_num_threads(1)

GUIDANCE = {
    "none": lambda: None,
    "gradient": lambda: GradientGuidance(quadratic_h, eta=0.05, inner_steps=2),
    "snis": lambda: SNISGuidance(quadratic_h, m=3),
}
# (representation, prediction, clean_observed): the shipped models' latent and target, and
# the paper's (whose row 0 is noisy, so the initial conditioning is recomputed every step).
VARIANTS = [("velocity", "v", True), ("absolute", "epsilon", False)]


def model(kind: str, representation: str, prediction: str, clean: bool) -> DiffusionModel:
    """A tiny network with every weight random (the adaLN layers start at zero otherwise,
    which would make the DPF's decoder blocks the identity) and fitted normalisers."""
    preset = (DPF_PRESETS if kind == "dpf" else TRANSFORMER_PRESETS)["tiny"]
    arch = preset.architecture(2, 2)
    net = DiffusionModel(kind, arch, 2, 0.01, clean, representation, prediction)
    data = oscillator_data(n=8, length=32)
    as_t = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    net.fit_normalisation(as_t(data.q), as_t(data.p), as_t(data.tau))
    gen = torch.Generator().manual_seed(5)
    with torch.no_grad():
        for p in net.net.parameters():
            p.copy_(0.3 * torch.randn(p.shape, generator=gen))
    return net.eval()


def generator(kind: str, variant: tuple, **options):
    cls = DPF if kind == "dpf" else TransformerDiffusion
    return cls(model(kind, *variant), **options)


def sample(gen, fast: bool, guidance: str, n: int = 5, length: int = 23, seed: int = 4):
    gen.fast = fast
    request = request_from(oscillator_data(n=n, length=length, seed=1), n=n, seed=seed)
    return gen.sample(request, GUIDANCE[guidance]())


def assert_same(a, b) -> None:
    assert np.array_equal(a.q, b.q) and np.array_equal(a.p, b.p), (
        f"max |Δq| {np.abs(a.q - b.q).max():.3g}, |Δp| {np.abs(a.p - b.p).max():.3g}"
    )


def rows_independent(net: torch.nn.Module, rows: range) -> bool:
    """Whether every Linear of ``net`` computes a row of a product of m rows (at aligned and
    unaligned starts) exactly as in a product of 256 rows, for m in ``rows``."""
    gen = torch.Generator().manual_seed(0)
    for layer in (m for m in net.modules() if isinstance(m, torch.nn.Linear)):
        a = torch.randn(256 + 64, layer.in_features, generator=gen)
        with torch.no_grad():
            full = F.linear(a, layer.weight, layer.bias)
            for m in rows:
                for start in (0, 37):
                    part = F.linear(a[start : start + m], layer.weight, layer.bias)
                    if not torch.equal(part, full[start : start + m]):
                        return False
    return True


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: v[0])
@pytest.mark.parametrize("guidance", list(GUIDANCE))
@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_fast_path_gives_the_reference_samples_bit_for_bit(kind, guidance, variant):
    gen = generator(kind, variant)
    assert gen.fast and gen.chunk_tokens > 0  # the defaults
    fast = sample(gen, True, guidance)
    reference = sample(gen, False, guidance)
    assert_same(fast, reference)
    assert_same(sample(gen, True, guidance), fast)  # caches do not leak between runs
    other_seed = sample(gen, True, guidance, seed=9)
    assert not np.array_equal(other_seed.q, fast.q)  # the comparison can fail


@pytest.mark.parametrize("guidance", list(GUIDANCE))
@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_a_batch_in_chunks_gives_the_same_samples(kind, guidance):
    variant = VARIANTS[0]
    gen = generator(kind, variant)
    tokens = 23 if kind == "dpf" else gen.model.arch.length
    # 2-3 trajectories a chunk: 5 rows (and SNIS's 15 candidate rows) in unequal chunks.
    gen.chunk_tokens = 2 * tokens + 1
    assert chunk_bounds(5, tokens, gen.chunk_tokens) == [(0, 2), (2, 4), (4, 5)]
    chunked = sample(gen, True, guidance)
    gen.chunk_tokens = 0  # one call for the whole batch
    whole = sample(gen, True, guidance)
    reference = sample(gen, False, guidance)
    assert_same(whole, reference)
    # The fewest rows a chunk's matmuls have: 1 trajectory of the DPF's latents (8 in tiny).
    if rows_independent(gen.model.net, range(8, 200)):
        assert_same(chunked, reference)
    else:  # a BLAS whose rows depend on the row count: float32 rounding, no more
        np.testing.assert_allclose(chunked.q, reference.q, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(chunked.p, reference.p, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_cached_forward_is_the_plain_forward(kind):
    """The network's two ways in (training's, sampling's with a SamplingCache and, for the
    DPF, the context as query indices) give the same output for the same tokens."""
    net = model(kind, *VARIANTS[0])
    gen = torch.Generator().manual_seed(1)
    b, n = 3, 17 if kind == "dpf" else net.arch.length
    x = torch.randn(b, n, 4, generator=gen)
    steps = torch.full((b, n), 613)
    steps[:, 0] = 0
    pos = net.positions(n, 0.013).expand(b, -1)
    tau = torch.randn(b, n, 2, generator=gen)
    others = torch.stack([torch.randperm(n - 1, generator=gen)[:7] + 1 for _ in range(b)])
    index = torch.cat([torch.zeros(b, 1, dtype=torch.long), others], 1)  # row 0 and 7 others

    def pick(a: torch.Tensor) -> torch.Tensor:
        rows = index if a.ndim == 2 else index[..., None].expand(-1, -1, a.shape[-1])
        return torch.gather(a, 1, rows)

    with torch.no_grad():
        context = (pick(x), pick(pos), pick(steps)) if kind == "dpf" else None
        plain = net(x, steps, pos, tau, context)
        cache = net.prepare(pos, tau, x[:, :1])
        cached = net(x, steps, pos, tau, index if kind == "dpf" else None, cache=cache)
        uncached_initial = net.prepare(pos, tau, None)
        assert uncached_initial.initial is None  # row 0 not fixed: computed at the call
        again = net(x, steps, pos, tau, index if kind == "dpf" else None, cache=uncached_initial)
    assert torch.equal(plain, cached) and torch.equal(plain, again)


def test_step_table_rows_are_the_step_encodings():
    table = step_encoding_table(8, 1000, torch.float32)
    steps = torch.tensor([[0, 999, 17], [500, 1, 0]])
    assert torch.equal(F.embedding(steps, table), fourier_step_encoding(steps, 8, 1000))


def test_denoiser_runs_in_inference_mode_and_guidance_still_has_autograd():
    gen = generator("dpf", VARIANTS[0])
    seen = []

    def hook(module, args, out):
        seen.append((torch.is_inference_mode_enabled(), out.is_inference()))

    handle = gen.model.net.register_forward_hook(hook)
    try:
        sample(gen, True, "gradient")  # its energy gradient needs autograd outside
    finally:
        handle.remove()
    assert seen and all(mode and inference for mode, inference in seen)


def test_chunk_bounds_are_balanced_and_within_budget():
    assert chunk_bounds(64, 100, 0) == [(0, 64)]
    assert chunk_bounds(16, 100, 2048) == [(0, 16)]
    bounds = chunk_bounds(64, 100, 2048)  # 20 a chunk at most: 4 chunks of 16
    assert bounds == [(0, 16), (16, 32), (32, 48), (48, 64)]
    for rows, tokens, budget in [(21, 100, 2048), (7, 1000, 2048), (3, 5000, 2048)]:
        bounds = chunk_bounds(rows, tokens, budget)
        sizes = [hi - lo for lo, hi in bounds]
        assert bounds[0][0] == 0 and bounds[-1][1] == rows and sum(sizes) == rows
        assert all(a[1] == b[0] for a, b in itertools.pairwise(bounds))
        assert max(sizes) - min(sizes) <= 1 and min(sizes) >= 1
        assert max(sizes) * tokens <= budget or max(sizes) == 1


def test_sampler_alpha_bar_is_the_schedule_s():
    schedule = CosineSchedule(1000)
    sampler = DDIMSampler(schedule)
    for k in [-1, 0, 1, 57, 500, 998, 999]:
        assert sampler.alpha_bar(k) == float(schedule.alpha_bar(k))


def test_imposing_a_prefix_is_the_indexed_assignment():
    gen = torch.Generator().manual_seed(3)
    values, noise = torch.randn(2, 3, 4, generator=gen), torch.randn(2, 3, 4, generator=gen)
    x = torch.randn(6, 10, 4, generator=gen)  # 3 copies of each trajectory
    prefix = Observed(torch.arange(3), values, noise)
    for alpha_bar in (1.0, 0.37, 1e-9):
        want = x.clone()
        want[:, torch.arange(3)] = (alpha_bar**0.5) * values.repeat_interleave(3, 0) + (
            (1 - alpha_bar) ** 0.5
        ) * noise.repeat_interleave(3, 0)
        assert torch.equal(prefix.impose(x, alpha_bar), want)
    assert prefix.repeated(3)[0] is prefix.repeated(3)[0]  # made once per r
    scattered = Observed(torch.tensor([0, 4, 7]), values, noise)  # not a prefix: indexed
    out = scattered.impose(x, 1.0)
    assert torch.equal(out[:, [0, 4, 7]], values.repeat_interleave(3, 0))
    assert torch.equal(out[:, [1, 2, 3, 5, 6, 8, 9]], x[:, [1, 2, 3, 5, 6, 8, 9]])
