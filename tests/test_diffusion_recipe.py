"""The pieces of the diffusion recipe beyond the paper: initial-state conditioning, random
query rows, smoothing of the clean estimate, and the training curve."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from diffusion_helpers import randomise_modulation
from hamcheck.nn.perceiver import PerceiverConfig, PerceiverDenoiser
from hamcheck.nn.transformer import TransformerConfig, TransformerDenoiser
from hamcheck.sampling.ddim import gaussian_smooth_rows
from hamcheck.train.diffusion_presets import DPF_PRESETS
from hamcheck.train.diffusion_training import loss_path, read_loss_csv, train_diffusion

S, TAU = 4, 2


def _perceiver_outputs(initial: bool, x: torch.Tensor) -> torch.Tensor:
    torch.manual_seed(0)
    config = PerceiverConfig(S, TAU, latents=4, dim=16, encoder_self_blocks=1,
                             decoder_self_blocks=0, heads=2, head_dim=8, ff_mult=2,
                             step_bands=4, time_bands=4, adaln_dim=16,
                             initial_conditioning=initial)  # fmt: skip
    net = PerceiverDenoiser(config)
    randomise_modulation(net)
    b, n = x.shape[:2]
    pos = torch.arange(n, dtype=torch.float32).expand(b, -1)
    tau = torch.zeros(b, n, TAU)
    k = torch.full((b, n), 500)
    k[:, 0] = 0
    # Context without row 0, no decoder self-attention: without initial conditioning the
    # initial state reaches row t > 1 through nothing.
    context = (x[:, 3:5], pos[:, 3:5], k[:, 3:5])
    return net(x, k, pos, tau, context)


@pytest.mark.parametrize("initial", [False, True])
def test_dpf_initial_conditioning_carries_the_initial_state_to_every_query(initial):
    x = torch.randn(2, 8, S, generator=torch.Generator().manual_seed(1))
    moved = x.clone()
    moved[:, 0] += 1.0
    a, b = _perceiver_outputs(initial, x), _perceiver_outputs(initial, moved)
    far = (a[:, 6] - b[:, 6]).abs().max()
    assert (far > 1e-3) if initial else (far < 1e-6)


def test_transformer_initial_conditioning_reaches_every_token_and_loads_without_it():
    config = TransformerConfig(S, TAU, length=6, dim=16, layers=1, heads=2, head_dim=8,
                               ff_mult=2, step_bands=4, time_bands=4, initial_conditioning=True)  # fmt: skip
    net = TransformerDenoiser(config)
    assert net.initial is not None
    assert (
        TransformerDenoiser(dataclasses.replace(config, initial_conditioning=False)).initial is None
    )
    x = torch.randn(1, 6, S)
    pos, tau, k = torch.arange(6.0)[None], torch.zeros(1, 6, TAU), torch.full((1, 6), 10)
    with torch.no_grad():
        base = net.embed(torch.cat([x, tau, *_encodings(net, k, pos)], -1))
        moved = x.clone()
        moved[:, 0] += 1.0
        delta = net.initial(torch.cat([moved[:, :1], tau[:, :1]], -1)) - net.initial(
            torch.cat([x[:, :1], tau[:, :1]], -1)
        )
    assert base.shape == (1, 6, 16) and delta.abs().max() > 0


def _encodings(net, k, pos):
    from hamcheck.nn.diffusion_core import fourier_step_encoding, sinusoidal_time_encoding

    c = net.config
    return (
        fourier_step_encoding(k, c.step_bands, c.diffusion_steps),
        sinusoidal_time_encoding(pos, c.time_bands),
    )


def test_gaussian_smoothing_matches_scipy_and_keeps_constants():
    from scipy.ndimage import gaussian_filter1d

    x = torch.randn(2, 40, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    out = gaussian_smooth_rows(x, 2.5)
    want = gaussian_filter1d(x.numpy(), 2.5, axis=1, mode="nearest", truncate=3.0)
    # scipy's radius is round(3σ) = 8, ours ceil(3σ) = 8: the same kernel here.
    assert np.allclose(out.numpy(), want, atol=1e-12)
    flat = torch.full((1, 10, 2), 3.0, dtype=torch.float64)
    assert torch.allclose(gaussian_smooth_rows(flat, 4.0), flat)
    assert torch.equal(gaussian_smooth_rows(x[:, :1], 2.0), x[:, :1])  # one row: nothing to do


def _tiny_data():
    from diffusion_helpers import oscillator_data

    return oscillator_data(n=12, length=30)


def test_random_query_rows_train_deterministically():
    preset = dataclasses.replace(DPF_PRESETS["tiny"], query_rows="random",
                                 query_fractions=(0.3, 0.5))  # fmt: skip
    a = train_diffusion(_tiny_data(), preset, None, steps=6, progress=False)
    b = train_diffusion(_tiny_data(), preset, None, steps=6, progress=False)
    assert a.losses == b.losses and np.isfinite(a.losses).all()
    c = train_diffusion(_tiny_data(), DPF_PRESETS["tiny"], None, steps=6, progress=False)
    assert a.losses != c.losses


def test_loss_csv_has_every_step_and_resume_continues_it(tmp_path):
    out = tmp_path / "dpf.pt"
    data = _tiny_data()
    seen = []
    train_diffusion(data, DPF_PRESETS["tiny"], out, steps=8, progress=False,
                    on_step=lambda step, ema: seen.append(step))  # fmt: skip
    assert seen == list(range(1, 9))
    first = read_loss_csv(loss_path(out))
    assert [row[0] for row in first] == list(range(1, 9))
    result = train_diffusion(data, DPF_PRESETS["tiny"], out, steps=12, resume=True, progress=False)
    rows = read_loss_csv(loss_path(out))
    assert [row[0] for row in rows] == list(range(1, 13))
    assert rows[:8] == first  # the first run's rows kept, not redone
    assert np.allclose([row[1] for row in rows[8:]], result.losses[-4:], rtol=1e-5)


def test_training_curve_png(tmp_path):
    from hamcheck.report.training_curve import draw_diffusion_curve, draw_epoch_curve

    csv = tmp_path / "m.loss.csv"
    csv.write_text("step,loss,lr\n" + "".join(f"{i},{1 / i},{1e-3}\n" for i in range(1, 30)))
    png = draw_diffusion_curve(csv, tmp_path / "m.loss.png", "test")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    history = [{"epoch": e, "train_loss": 1 / e, "val_loss": 1.2 / e} for e in range(1, 5)]
    png = draw_epoch_curve(history, tmp_path / "h.loss.png", "hnn")
    assert png.stat().st_size > 1000
    assert draw_epoch_curve([], tmp_path / "none.png", "empty") is None


def test_report_of_a_checkpoint_draws_its_curve(tmp_path, capsys):
    import shutil

    from hamcheck.cli.main import main
    from hamcheck.evaluate import shipped_checkpoint

    out = tmp_path / "dpf.pt"
    train_diffusion(_tiny_data(), DPF_PRESETS["tiny"], out, steps=4, progress=False)
    hnn = tmp_path / "hnn.pt"
    shutil.copy(shipped_checkpoint("hnn", "2dof"), hnn)
    for checkpoint in (out, hnn):
        main(["report", str(checkpoint)])
        assert checkpoint.with_name(f"{checkpoint.stem}.loss.png").stat().st_size > 1000
    loss_path(out).unlink()  # a diffusion checkpoint from before the loss log
    with pytest.raises(SystemExit) as exit_info:
        main(["report", str(out)])
    assert exit_info.value.code == 2 and "loss.csv" in capsys.readouterr().err


def test_header_only_loss_csv_draws_nothing_and_warns_nothing(tmp_path):
    """A checkpoint resumed without its loss CSV leaves a header-only file: no curve, and no
    numpy warning in the user's terminal."""
    import warnings

    from hamcheck.report.training_curve import draw_diffusion_curve

    csv_path = tmp_path / "dpf.loss.csv"
    csv_path.write_text("step,loss,lr\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert draw_diffusion_curve(csv_path, tmp_path / "dpf.loss.png", "t") is None
    assert not (tmp_path / "dpf.loss.png").exists()
