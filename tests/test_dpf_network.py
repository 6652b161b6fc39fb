"""The DPF Perceiver IO (Table 1, AdaLN causal conditioning) and the Transformer (Table 3)."""

from __future__ import annotations

import torch

from hamcheck.nn.blocks import AdaLNBlock
from hamcheck.nn.diffusion_model import DiffusionModel, parameter_count
from hamcheck.nn.perceiver import PerceiverConfig, PerceiverDenoiser
from hamcheck.nn.transformer import TransformerConfig, TransformerDenoiser
from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS

torch.set_num_threads(1)

TINY = dict(latents=4, dim=16, encoder_self_blocks=1, heads=2, head_dim=8, ff_mult=2,
            adaln_dim=16, step_bands=4, time_bands=4)  # fmt: skip


def _inputs(b=2, n=12, s=4, d_tau=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, n, s, generator=g)
    k = torch.randint(1000, (b,), generator=g)
    pos = torch.arange(n, dtype=torch.float32).expand(b, -1)
    tau = torch.randn(b, n, d_tau, generator=g)
    return x, k, pos, tau, (x[:, :5], pos[:, :5])


def _randomise_modulation(net):
    for m in net.modules():
        if isinstance(m, AdaLNBlock):
            torch.nn.init.normal_(m.modulation[1].weight, std=0.2)
            torch.nn.init.normal_(m.modulation[1].bias, std=0.2)


def test_paper_preset_is_table_1():
    arch = DPF_PRESETS["paper"].architecture(dof=2, tau_dim=2)
    net = PerceiverDenoiser(PerceiverConfig(**arch))
    assert tuple(net.latents.shape) == (256, 256)
    assert len(net.encoder_self) == 8 and len(net.decoder_self) == 4
    attn = net.encoder_cross.attn
    assert attn.heads == 8 and attn.to_q.out_features == 8 * 32
    assert net.encoder_self[0].ff[0].out_features == 4 * 256
    token = 4 + 128 + 64  # state ⊕ Fourier step (64 bands) ⊕ sinusoidal time (32 bands)
    assert net.embed_query.in_features == token and net.embed_context.in_features == token
    assert net.causal.first.shape == (256,)


def test_paper_transformer_is_table_3():
    arch = TRANSFORMER_PRESETS["paper"].architecture(dof=3, tau_dim=3)
    net = TransformerDenoiser(TransformerConfig(**arch))
    assert len(net.blocks) == 4 and net.config.length == 1000
    assert isinstance(net.embed[1], torch.nn.LayerNorm) and net.embed[0].out_features == 256
    assert net.embed[0].in_features == 6 + 3 + 128 + 64
    assert net.blocks[0].attn.heads == 8


def test_adaln_zero_decoder_starts_as_identity():
    net = PerceiverDenoiser(PerceiverConfig(state_dim=4, tau_dim=2, decoder_self_blocks=2, **TINY))
    x, k, pos, tau, ctx = _inputs()
    base = net(x, k, pos, tau, ctx)
    # Zero modulation: the query tokens ignore the latents (hence the context) and torques.
    other_ctx = (torch.randn_like(ctx[0]), ctx[1])
    assert torch.equal(net(x, k, pos, tau, other_ctx), base)
    assert torch.equal(net(x, k, pos, torch.randn_like(tau), ctx), base)
    _randomise_modulation(net)
    assert not torch.allclose(net(x, k, pos, tau, other_ctx), net(x, k, pos, tau, ctx))


def test_causal_conditioning_uses_the_previous_torque_only():
    # decoder_self_blocks = 0: query i sees the latents and h_{t_i} = f(s_{i-1}, τ_{i-1}) only.
    net = PerceiverDenoiser(PerceiverConfig(state_dim=4, tau_dim=2, decoder_self_blocks=0, **TINY))
    _randomise_modulation(net)
    x, k, pos, tau, ctx = _inputs()
    base = net(x, k, pos, tau, ctx)
    i = 6
    tau_i = tau.clone()
    tau_i[:, i] += 1.0  # changes h_{t_{i+1}}, so output row i+1 only
    out = net(x, k, pos, tau_i, ctx)
    changed = (out - base).abs().amax(dim=(0, 2)) > 1e-6
    assert changed.tolist() == [j == i + 1 for j in range(x.shape[1])]
    x_j = x.clone()
    x_j[:, 9] += 1.0  # a query's own state and the next one's condition (context unchanged)
    changed = (net(x_j, k, pos, tau, ctx) - base).abs().amax(dim=(0, 2)) > 1e-6
    assert changed.tolist() == [j in (9, 10) for j in range(x.shape[1])]


def test_query_self_attention_mixes_queries():
    net = PerceiverDenoiser(PerceiverConfig(state_dim=4, tau_dim=2, decoder_self_blocks=1, **TINY))
    _randomise_modulation(net)
    x, k, pos, tau, ctx = _inputs()
    x2 = x.clone()
    x2[:, 9] += 1.0
    changed = (net(x2, k, pos, tau, ctx) - net(x, k, pos, tau, ctx)).abs().amax(dim=(0, 2))
    assert bool((changed[:8] > 1e-6).all())


def test_any_number_of_queries_and_context_pairs():
    net = PerceiverDenoiser(PerceiverConfig(state_dim=6, tau_dim=3, decoder_self_blocks=1, **TINY))
    for n, n_c in [(1, 1), (7, 3), (300, 150)]:
        x, k, pos, tau, _ = _inputs(n=n, s=6, d_tau=3)
        assert net(x, k, pos, tau, (x[:, :n_c], pos[:, :n_c])).shape == (2, n, 6)


def test_preset_parameter_counts_grow():
    counts = {
        name: parameter_count(DiffusionModel("dpf", p.architecture(2, 2), 2, 2e-4).net)
        for name, p in DPF_PRESETS.items()
    }
    assert counts["tiny"] < counts["cpu"] < counts["paper"]
    assert counts["tiny"] < 100_000
