"""The fused HNN gradient and rollout (hamcheck.nn.hnn_fused) for "trig" position features
[ẑ_q, sin q, cos q]: bit for bit autograd's for random models, the shipped 3dof HNN and the
SO-101 recipe, and right against finite differences of H. The rollouts of random trig models
are tested beside the plain features' in tests/test_hnn_rollout.py."""

from pathlib import Path

import pytest
import torch

from hamcheck.generators.hnn_rollout import INTEGRATORS, fused_applies, rollout
from hamcheck.nn.hnn import (
    HNNArchitecture,
    HNNHamiltonian,
    SeparableHNN,
    hamiltonian_grad,
    load_hnn,
)
from hamcheck.nn.hnn_fused import fused_grad, fused_model
from hamcheck.train.presets import get_preset
from hnn_models import random_hnn, random_states

ASSETS = Path(__file__).resolve().parents[1] / "src" / "hamcheck" / "assets"


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Every test here at one torch thread (conftest.one_torch_thread)."""


def _trig_hnn(*args, **kwargs):
    return random_hnn(*args, features="trig", **kwargs)


def _assert_grad_is_autograds(model, q, p, route):
    ref_q, ref_p = hamiltonian_grad(model, q, p)
    got_q, got_p = fused_grad(model, q, p, route=route)
    assert got_q.dtype == model.dtype and not got_q.is_inference()
    assert torch.equal(got_q, ref_q) and torch.equal(got_p, ref_p)


@pytest.mark.parametrize("route", ["torchscript", "eager"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("kinetic", ["mlp", "quadratic"])
@pytest.mark.parametrize("dof", [2, 3])
def test_fused_trig_gradient_equals_autograd(dof, kinetic, dtype, route):
    # Equal bit for bit: the same kernels, and the sum over the features' three parts in the
    # order autograd's engine adds them.
    for width, depth in ((16, 2), (48, 3)):
        model = _trig_hnn(kinetic, dof, dtype, seed=dof + width, width=width, depth=depth)
        for n in (1, 7):
            q, p, _ = random_states(n, dof, seed=n)
            # angles over several turns: sin and cos of both signs, celu' on both branches
            q, p = 4 * q, 2 * p
            _assert_grad_is_autograds(model, q.to(dtype), p.to(dtype), route)


@pytest.mark.parametrize("kinetic", ["mlp", "quadratic"])
def test_fused_trig_gradient_matches_finite_differences(kinetic):
    # Independent of autograd: a wrong derivative of sin or cos (a sign, cos for sin) moves
    # ∂H/∂q far beyond the central difference's O(h²) error.
    model = _trig_hnn(kinetic, 3, torch.float64, seed=5)
    q, p, _ = random_states(4, 3, seed=3)
    q = 3 * q
    got_q, got_p = fused_grad(model, q, p, route="eager")
    h = 1e-5
    with torch.no_grad():
        for i in range(3):
            e = torch.zeros(3, dtype=torch.float64)
            e[i] = h
            fd_q = (model(q + e, p) - model(q - e, p)) / (2 * h)
            fd_p = (model(q, p + e) - model(q, p - e)) / (2 * h)
            torch.testing.assert_close(got_q[:, i], fd_q, rtol=1e-6, atol=1e-8)
            torch.testing.assert_close(got_p[:, i], fd_p, rtol=1e-6, atol=1e-8)


def test_the_shipped_3dof_hnn_is_fused():
    model, _ = load_hnn(ASSETS / "3dof" / "hnn.pt", arm="3dof")
    assert model.arch.features == "trig" and model.arch.kinetic == "quadratic"
    q0, p0, tau = random_states(2, 3, length=12)
    assert fused_model(model) is model and fused_model(HNNHamiltonian(model)) is model
    assert fused_applies(model, q0, p0, tau) and fused_applies(HNNHamiltonian(model), q0, p0, tau)
    for route in ("torchscript", "eager"):
        _assert_grad_is_autograds(model, q0.float(), p0.float(), route)
    for integrator in INTEGRATORS:
        ref = rollout(model, q0, p0, tau, 0.01, integrator, "linear", backend="autograd")
        got = rollout(model, q0, p0, tau, 0.01, integrator, "linear")  # "auto": fused
        assert torch.equal(got[0], ref[0]) and torch.equal(got[1], ref[1]), integrator


def test_the_so101_recipe_is_fused():
    # docs/results-so101.md trains the SO-101's HNN (6 joints) with the cpu preset, kinetic
    # "quadratic" and features "trig": the fused path's, at its size.
    preset = get_preset("hnn", "cpu", kinetic="quadratic", features="trig")
    arch = HNNArchitecture(
        dof=6, width=preset.width, depth=preset.depth, kinetic=preset.kinetic,
        features=preset.features,
    )  # fmt: skip
    torch.manual_seed(0)
    model = SeparableHNN(arch).eval()  # float32, the preset's dtype
    assert preset.dtype == "float32" and fused_model(model) is model
    q, p, tau = random_states(3, 6)
    assert fused_applies(model, q, p, tau)
    for route in ("torchscript", "eager"):
        _assert_grad_is_autograds(model, q.float(), p.float(), route)
