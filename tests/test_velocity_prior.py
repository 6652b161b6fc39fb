"""The velocity prior (a learnt q̇0 = A(q0) p0 that the velocity latent is measured from) and
the DPF's per-row conditioning."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

import hamcheck.data
from diffusion_helpers import randomise_modulation
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.nn.perceiver import PerceiverConfig, PerceiverDenoiser
from hamcheck.nn.velocity_prior import VelocityPrior
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.train.diffusion_presets import DPF_PRESETS
from hamcheck.train.velocity_prior import finite_difference_pairs, fit_velocity_prior

DOF = 2


@pytest.fixture(scope="module")
def data():
    return hamcheck.data.simulate("2dof", "sinusoidal", n=24, length=200, seed=5, progress=False)


def test_finite_differences_are_the_velocities_the_mass_matrix_gives(data):
    """Central differences of the data against M(q)⁻¹p from Pinocchio's CRBA, at the same rows."""
    q, p, qdot = finite_difference_pairs(torch.as_tensor(data.q), torch.as_tensor(data.p), data.dt)
    exact = PinocchioHamiltonian("2dof").grad(data.q[:, 1:-1], data.p[:, 1:-1])[1].reshape(-1, DOF)
    assert np.allclose(qdot.numpy(), exact, rtol=1e-3, atol=1e-4)
    assert q.shape == p.shape == qdot.shape == (data.n * (data.length - 2), DOF)


def test_each_pair_is_its_rows_state_and_central_difference():
    """On q = a sin(ωt + φ) the pair of row i is (q_i, p_i, (q_{i+1} − q_{i−1})/2Δt), for
    i = 1..T−2 of each trajectory in turn: the central difference is a ω cos(ωt_i + φ) ·
    sin(ωΔt)/(ωΔt) exactly, so a row taken one step early or late is off by ~aωΔt."""
    dt, omega, steps = 0.01, 3.0, 40
    amp = np.array([0.7, -1.3])  # per coordinate
    phase = np.array([[0.0], [0.4], [1.1]])  # per trajectory
    t = np.arange(steps) * dt
    theta = omega * t[None, :, None] + phase[:, :, None]  # [N, T, 1]
    q = amp * np.sin(theta)
    p = 2.0 * amp * np.cos(theta) + 10.0 * t[None, :, None]  # any signal unique to the row
    got_q, got_p, got_qdot = finite_difference_pairs(torch.as_tensor(q), torch.as_tensor(p), dt)
    rows = theta[:, 1:-1]  # rows 1..T-2, trajectory-major
    want_q = (amp * np.sin(rows)).reshape(-1, DOF)
    want_p = (2.0 * amp * np.cos(rows) + 10.0 * t[None, 1:-1, None]).reshape(-1, DOF)
    want_qdot = (amp * np.cos(rows) * np.sin(omega * dt) / dt).reshape(-1, DOF)
    assert got_q.shape == got_p.shape == got_qdot.shape == (3 * (steps - 2), DOF)
    np.testing.assert_allclose(got_q.numpy(), want_q, atol=1e-6, err_msg="q of row i")
    np.testing.assert_allclose(got_p.numpy(), want_p, atol=1e-5, err_msg="p of row i")
    np.testing.assert_allclose(got_qdot.numpy(), want_qdot, atol=1e-5, err_msg="q̇ at row i")
    # and the pairs are consistent with each other: q̇ = a ω cos(ωt + φ) to O((ωΔt)²)
    velocity = (amp * omega * np.cos(rows)).reshape(-1, DOF)
    assert np.abs(got_qdot.numpy() - velocity).max() < np.abs(velocity).max() * (omega * dt) ** 2
    with pytest.raises(ValueError, match="at least 3 rows"):
        finite_difference_pairs(torch.zeros(1, 2, DOF), torch.zeros(1, 2, DOF), dt)


def test_fitted_prior_learns_the_inverse_mass_matrix_times_p():
    """A few hundred steps on 400 short trajectories: the prior's q̇ of fresh states is within
    a few percent of the exact M(q)⁻¹p, where an untrained one is off by its whole size."""
    torch.manual_seed(0)
    prior = VelocityPrior(DOF, width=64, layers=2)
    wide = hamcheck.data.simulate("2dof", "sinusoidal", n=400, length=5, seed=6, progress=False)
    q, p = torch.as_tensor(wide.q), torch.as_tensor(wide.p)
    losses = fit_velocity_prior(prior, q, p, wide.dt, 1500, seed=0, batch=256, progress=False)
    assert losses[-1] < 0.1 * losses[0]
    test = hamcheck.data.simulate("2dof", "sinusoidal", n=16, length=2, seed=77, progress=False)
    exact = PinocchioHamiltonian("2dof").grad(test.q[:, 0], test.p[:, 0])[1]
    with torch.no_grad():
        got = prior(torch.as_tensor(test.q[:, 0]), torch.as_tensor(test.p[:, 0])).double().numpy()
    rel = np.linalg.norm(got - exact, axis=1) / np.linalg.norm(exact, axis=1)
    assert np.median(rel) < 0.05, rel
    assert not any(param.requires_grad for param in prior.parameters())


def test_fit_is_deterministic_for_a_seed(data):
    q, p = torch.as_tensor(data.q[:4]), torch.as_tensor(data.p[:4])
    outs = []
    for seed in (0, 0, 1):
        torch.manual_seed(0)
        prior = VelocityPrior(DOF, width=16, layers=1)
        outs.append(fit_velocity_prior(prior, q, p, data.dt, 5, seed=seed, progress=False))
    assert outs[0] == outs[1] != outs[2]


def _model_with_prior() -> DiffusionModel:
    arch = DPF_PRESETS["tiny"].architecture(DOF, DOF)
    m = DiffusionModel("dpf", arch, DOF, 0.01, clean_observed=True, representation="velocity",
                       prediction="v", velocity_prior=True)  # fmt: skip
    with torch.no_grad():
        m.velocities.mean.copy_(torch.tensor([0.01, -0.02, 0.1, 0.0]))
        m.velocities.std.copy_(torch.tensor([0.005, 0.002, 0.04, 0.03]))
        for param in m.prior.parameters():
            param.copy_(0.1 * torch.randn(param.shape, generator=torch.Generator().manual_seed(1)))
    return m


def test_the_latent_is_measured_from_the_prior_velocity():
    """Round trip; and the latent's mean decodes to constant velocity at the prior's q̇0
    (q rows) and to the mean momentum rate (p rows), with row 0 the initial state exactly."""
    m = _model_with_prior()
    s = torch.randn(3, 7, 2 * DOF, generator=torch.Generator().manual_seed(0))
    z = m.encode(s, s[:, 0])
    assert torch.allclose(m.decode(z, s[:, 0]), s, atol=1e-5)
    mean_latent = m.velocities.normalise(m.velocities.mean.expand(3, 7, -1))
    decoded = m.decode(mean_latent, s[:, 0])
    t = torch.arange(7.0).view(1, -1, 1)
    qdot = m.prior(s[:, 0, :DOF], s[:, 0, DOF:]).unsqueeze(1)
    want_q = s[:, :1, :DOF] + t * (qdot * m.dt_train + m.velocities.mean[:DOF])
    assert torch.allclose(decoded[..., :DOF], want_q, atol=1e-5)
    assert torch.equal(decoded[:, 0], s[:, 0])
    # Another initial momentum moves the decoded rows as the prior says, from the same latent.
    s2 = s[:, 0].clone()
    s2[:, DOF:] *= -1
    moved = m.decode(mean_latent, s2)
    back = m.prior(s2[:, :DOF], s2[:, DOF:]).unsqueeze(1)
    assert torch.allclose(moved[:, 1:, :DOF] - decoded[:, 1:, :DOF],
                          t[:, 1:] * (back - qdot) * m.dt_train, atol=1e-5)  # fmt: skip


def test_config_round_trip_and_old_configs_have_no_prior():
    m = _model_with_prior()
    assert DiffusionModel.from_config(m.config()).prior is not None
    old = {k: v for k, v in m.config().items() if k != "velocity_prior"}
    assert DiffusionModel.from_config(old).prior is None
    with pytest.raises(ValueError, match="velocity representation"):
        DiffusionModel("dpf", DPF_PRESETS["tiny"].architecture(DOF, DOF), DOF, 0.01,
                       clean_observed=True, representation="offset", velocity_prior=True)  # fmt: skip


def _row_outputs(row: bool, tau: torch.Tensor) -> torch.Tensor:
    torch.manual_seed(0)
    config = PerceiverConfig(4, 2, latents=4, dim=16, encoder_self_blocks=1,
                             decoder_self_blocks=0, heads=2, head_dim=8, ff_mult=2,
                             step_bands=4, time_bands=4, adaln_dim=16, row_conditioning=row)  # fmt: skip
    net = PerceiverDenoiser(config)
    randomise_modulation(net)
    b, n = tau.shape[:2]
    x = torch.randn(b, n, 4, generator=torch.Generator().manual_seed(1))
    pos = torch.arange(n, dtype=torch.float32).expand(b, -1)
    k = torch.full((b, n), 500)
    context = (x[:, :2], pos[:, :2], k[:, :2])
    plain = net(x, k, pos, tau, context)
    cached = net(x, k, pos, tau, context, cache=net.prepare(pos, tau))
    assert torch.allclose(plain, cached, atol=1e-6)  # the sampling cache gives the same
    return plain


@pytest.mark.parametrize("row", [False, True])
def test_row_conditioning_gives_a_query_its_own_torque(row):
    """Without query self-attention a query's torque reaches the next query only (the causal
    path); with row conditioning it reaches its own row too."""
    tau = torch.randn(2, 6, 2, generator=torch.Generator().manual_seed(2))
    changed = tau.clone()
    changed[:, 3] += 1.0
    a, b = _row_outputs(row, tau), _row_outputs(row, changed)
    diff = (a - b).abs().amax(dim=(0, 2))
    assert diff[4] > 1e-3  # causal: τ_3 conditions row 4
    assert (diff[3] > 1e-3) if row else (diff[3] < 1e-6)
    assert torch.all(diff[:3] < 1e-6) and diff[5] < 1e-6


def test_tiny_training_with_the_prior_and_row_conditioning_samples(tmp_path):
    from hamcheck.generators.dpf import DPF
    from hamcheck.train.diffusion_training import train_diffusion
    from hamcheck.types import SampleRequest

    data = hamcheck.data.simulate("2dof", "sinusoidal", n=8, length=40, seed=0, progress=False)
    preset = DPF_PRESETS["tiny"]
    preset = dataclasses.replace(
        preset, row_conditioning=True,
        training=dataclasses.replace(preset.training, velocity_prior_steps=10),
    )  # fmt: skip
    out = tmp_path / "dpf.pt"
    result = train_diffusion(data, preset, out, arm="2dof", progress=False, flops=False)
    fit = result.config["training"]["velocity_prior"]
    assert fit["steps"] == 10 and np.isfinite(fit["final_loss"])
    gen = DPF.load("2dof", out)
    assert gen.model.prior is not None and gen.model.net.row is not None
    request = SampleRequest(
        "2dof", data.q[:2, 0], data.p[:2, 0], data.tau[:2, :30], data.dt, seed=3
    )
    a, b = gen.sample(request), gen.sample(request)
    assert a.q.shape == (2, 30, DOF) and np.array_equal(a.q, b.q)
    assert np.array_equal(a.q[:, 0], data.q[:2, 0])


@pytest.mark.parametrize(
    ("flag", "has_prior"), [((), True), (("--velocity-prior-steps", "0"), False)]
)
def test_train_command_sets_the_prior_steps(capsys, tmp_path, data_file, flag, has_prior):
    from conftest import run_main
    from hamcheck.nn.checkpoint import load_checkpoint

    out = tmp_path / "dpf.pt"
    code, _, err = run_main(capsys, "train", "dpf", "--data", data_file, "--out", out,
                            "--preset", "tiny", "--no-progress", "--no-flops", *flag)  # fmt: skip
    assert code == 0, err
    config = load_checkpoint(out).config
    assert config["model"]["velocity_prior"] is has_prior
    assert ("velocity_prior" in config["training"]) is has_prior


def test_train_command_refuses_negative_prior_steps(capsys, tmp_path, data_file):
    from conftest import run_main

    out = tmp_path / "dpf.pt"
    code, _, err = run_main(capsys, "train", "dpf", "--data", data_file, "--out", out,
                            "--preset", "tiny", "--velocity-prior-steps", "-1")  # fmt: skip
    assert code == 2 and "--velocity-prior-steps" in err
    assert not out.exists()
