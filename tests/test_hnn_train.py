"""HNN training: targets, split, convergence on a closed-form system, seeds, resume, report."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hamcheck.errors import InputError
from hamcheck.nn.hnn import HNNHamiltonian
from hamcheck.train.hnn import (
    central_difference_targets,
    load_hnn,
    split_trajectories,
    train_hnn,
)
from hamcheck.train.hnn_accuracy import gradient_accuracy, r2_per_dim
from hamcheck.train.hnn_job import report_path, train_and_report
from hamcheck.train.presets import get_preset
from hamcheck.types import Trajectories
from hnn_systems import Oscillator, TwoLinkArm, simulate

ARM = SimpleNamespace(name="oscillator", sha256="0" * 64)


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Every test here at one torch thread (conftest.one_torch_thread)."""


@pytest.fixture(scope="module")
def osc_data():
    osc = Oscillator(dof=2)
    return osc, simulate(osc, n=64, length=200, dt=5e-3, seed=0)


def test_central_difference_targets_are_second_order():
    dt, w = 1e-2, 3.0
    t = np.arange(50) * dt
    q = np.sin(w * t)[None, :, None]
    p = np.cos(w * t)[None, :, None]
    tau = np.full_like(q, 0.25)
    tr = Trajectories(q=q, p=p, tau=tau, dt=dt)
    tg = central_difference_targets(tr)
    assert tg.q.shape == (48, 1)
    np.testing.assert_allclose(tg.q[:, 0], q[0, 1:-1, 0])
    err = np.abs(tg.qdot[:, 0] - w * np.cos(w * t[1:-1])).max()
    assert err < (w * dt) ** 2 * w / 6 * 1.01  # Taylor bound of the 3-point stencil
    np.testing.assert_allclose(
        tg.force[:, 0], 0.25 + w * np.sin(w * t[1:-1]), atol=(w * dt) ** 2 * w
    )
    assert central_difference_targets(tr, stride=5).q.shape == (10, 1)


def test_split_is_by_trajectory_and_disjoint():
    train, val = split_trajectories(20, 0.1, seed=3)
    assert len(val) == 2 and len(train) == 18
    assert set(train).isdisjoint(val) and set(train) | set(val) == set(range(20))
    assert np.array_equal(val, split_trajectories(20, 0.1, seed=3)[1])
    with pytest.raises(InputError, match="at least 2 trajectories"):
        split_trajectories(1, 0.1, seed=0)


def test_hnn_learns_the_oscillator_gradients(osc_data):
    osc, traj = osc_data
    preset = get_preset("hnn", "tiny")
    res = train_hnn(traj, preset, seed=0, arm=ARM)
    v = res.val_targets
    learned = gradient_accuracy(HNNHamiltonian(res.model), v.q, v.p, v.qdot, v.force, v.tau, osc)
    # Measured over seeds 0-2 with this data and the tiny preset: 0.030-0.047 (∂H/∂q) and
    # 0.035-0.072 (∂H/∂p) on the held-out trajectories; the bound leaves a 2x margin.
    assert learned["vs_reference"]["rel_err_dH_dq"] < 0.15
    assert learned["vs_reference"]["rel_err_dH_dp"] < 0.15
    assert learned["vector_field_r2"]["mean"] > 0.98
    history = res.config["training"]["history"]
    assert history[-1]["train_loss"] < 0.1 * history[0]["train_loss"]


def test_seed_reproducibility(osc_data):
    _, traj = osc_data
    preset = get_preset("hnn", "tiny", epochs=2)
    a = train_hnn(traj, preset, seed=5).model.state_dict()
    b = train_hnn(traj, preset, seed=5).model.state_dict()
    c = train_hnn(traj, preset, seed=6).model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["kinetic.0.weight"], c["kinetic.0.weight"])


def test_resume_continues_identically(osc_data, tmp_path):
    _, traj = osc_data
    preset = get_preset("hnn", "tiny", epochs=4)
    full = train_hnn(traj, preset, seed=1, arm=ARM, out=tmp_path / "full.pt")
    part = tmp_path / "part.pt"
    train_hnn(traj, preset, seed=1, arm=ARM, out=part, stop_after=2)
    assert load_hnn(part)[1].config["training"]["epochs_done"] == 2
    resumed = train_hnn(traj, preset, seed=1, arm=ARM, out=part, resume=True)
    for k, v in full.model.state_dict().items():
        assert torch.equal(resumed.model.state_dict()[k], v), k
    assert resumed.config["training"]["history"] == full.config["training"]["history"]
    with pytest.raises(InputError, match="seed"):
        train_hnn(traj, preset, seed=2, arm=ARM, out=part, resume=True)
    other = simulate(Oscillator(dof=2), n=8, length=50, dt=5e-3, seed=9)
    with pytest.raises(InputError, match="other data"):
        train_hnn(other, preset, seed=1, arm=ARM, out=part, resume=True)
    quadratic = get_preset("hnn", "tiny", epochs=4, kinetic="quadratic")
    with pytest.raises(InputError, match=r"kinetic 'mlp' \(now 'quadratic'\); no resume"):
        train_hnn(traj, quadratic, seed=1, arm=ARM, out=part, resume=True)


def test_checkpoints_from_before_the_kinetic_option_load_and_resume_as_mlp(osc_data, tmp_path):
    from hamcheck.nn.checkpoint import load_checkpoint, save_checkpoint

    _, traj = osc_data
    preset = get_preset("hnn", "tiny", epochs=3)
    path = tmp_path / "old.pt"
    train_hnn(traj, preset, seed=1, arm=ARM, out=path, stop_after=2)
    ckpt = load_checkpoint(path)
    for section in ("preset", "architecture"):  # as written before the field existed
        del ckpt.config[section]["kinetic"]
    save_checkpoint(path, "hnn", ckpt.config, ckpt.tensors, ckpt.optimizer)
    assert load_hnn(path)[0].arch.kinetic == "mlp"
    resumed = train_hnn(traj, preset, seed=1, arm=ARM, out=path, resume=True)
    assert resumed.config["training"]["epochs_done"] == 3


def test_checkpoint_from_training_round_trips_and_carries_config(osc_data, tmp_path):
    _, traj = osc_data
    out = tmp_path / "hnn.pt"
    res = train_hnn(traj, get_preset("hnn", "tiny", epochs=2), seed=0, arm=ARM, out=out)
    model, ckpt = load_hnn(out, arm=ARM)
    q = torch.from_numpy(traj.q[:3, :7])
    p = torch.from_numpy(traj.p[:3, :7])
    assert torch.equal(model(q, p), res.model(q, p))
    a = HNNHamiltonian(model).grad(traj.q[:2], traj.p[:2])
    b = HNNHamiltonian(res.model).grad(traj.q[:2], traj.p[:2])
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    cfg = ckpt.config
    assert cfg["kind"] == "hnn" and cfg["arm"]["name"] == "oscillator"
    assert cfg["preset"]["name"] == "tiny" and cfg["architecture"]["width"] == 32
    assert len(cfg["residual_scales"]["sigma_q"]) == 2 and len(cfg["data"]["sha256"]) == 64
    assert cfg["residual_scales"]["version"] == 2 and len(cfg["loss_scales"]["p"]) == 2
    assert cfg["normalisation"]["q_std"] == model.q_std.tolist()
    assert ckpt.optimizer["state"]  # AdamW moments, for resuming
    ham = HNNHamiltonian.from_checkpoint(out, arm=ARM)
    assert ham.scale_q == cfg["residual_scales"]["sigma_q"] and len(ham.scale_p) == 2
    np.testing.assert_array_equal(ham.grad(traj.q[:2], traj.p[:2])[0], a[0])


def test_hnn_plugs_into_robust_hamres(osc_data):
    from hamcheck import metrics

    _, traj = osc_data
    res = train_hnn(traj, get_preset("hnn", "tiny"), seed=0, arm=ARM)
    scales = res.config["residual_scales"]
    ham = HNNHamiltonian(res.model, residual_scales=scales)
    truth = traj.select(res.val_indices)
    kw = dict(scale_q=ham.scale_q, scale_p=ham.scale_p)
    good = metrics.hamres_robust(truth, ham, **kw)
    noise = np.random.default_rng(0).normal(size=truth.q.shape)
    bad = metrics.hamres_robust(
        type(truth)(truth.q + 0.05 * noise, truth.p, truth.tau, truth.dt), ham, **kw
    )
    assert good.shape == (truth.n,) and np.median(bad) > 10 * np.median(good)


def test_accuracy_report_against_an_analytic_reference(osc_data, tmp_path):
    osc, traj = osc_data
    out = tmp_path / "hnn.pt"
    report = train_and_report(traj, out, preset="tiny", seed=0, arm=ARM, reference=osc)
    path = report_path(out)
    assert path.name == "hnn.accuracy.json" and path.exists()
    on_disk = json.loads(path.read_text())
    assert on_disk["reference"] == "Oscillator"
    assert on_disk["vs_reference"]["rel_err_dH_dq"] == report["vs_reference"]["rel_err_dH_dq"]
    assert 0 < on_disk["vs_reference"]["rel_err_dH_dp"] < 0.15
    assert on_disk["held_out"]["n_trajectories"] == 6
    no_ref = train_and_report(traj, tmp_path / "b.pt", preset="tiny", seed=0, arm=ARM, epochs=1)
    assert "vs_reference" not in no_ref and no_ref["reference"] is None


def test_accuracy_of_the_exact_hamiltonian_is_perfect():
    arm = TwoLinkArm()
    traj = simulate(arm, n=4, length=30, dt=1e-3, seed=1)
    t = central_difference_targets(traj)
    acc = gradient_accuracy(arm, t.q, t.p, t.qdot, t.force, t.tau, reference=arm)
    assert acc["vs_reference"]["rel_err_dH_dq"] == 0.0
    assert acc["vector_field_r2"]["qdot"][0] > 0.999999
    # ∂H/∂q1 ≡ 0 on the planar arm: no R² for that dimension (None, not -1e16) ...
    assert r2_per_dim(arm.grad(t.q, t.p)[0] + 1e-3, arm.grad(t.q, t.p)[0])[0] is None
    assert acc["vs_reference"]["vector_field_r2_vs_reference"] == pytest.approx(1.0)

    class Biased:  # ... and the per-dim error shares stay finite when it is wrong there
        def grad(self, q, p):
            dq, dp = arm.grad(q, p)
            return dq + np.array([0.01, 0.0]), dp

    off = gradient_accuracy(Biased(), t.q, t.p, t.qdot, t.force, t.tau, reference=arm)
    share = off["vs_reference"]["error_share_dH_dq_per_dim"]
    assert share[1] == 0.0 and 0 < share[0] == pytest.approx(off["vs_reference"]["rel_err_dH_dq"])


# Measured (tiny preset, seed 2), relative error of ∂H/∂q, ∂H/∂p (untrained ~1):
# mlp 0.12, 0.098; the structured forms (K quadratic in p, like the truth): quadratic 0.023,
# 0.0058; mass 0.032, 0.0055.
@pytest.mark.slow
@pytest.mark.parametrize(
    ("kinetic", "max_dq", "max_dp"),
    [("mlp", 0.3, 0.2), ("quadratic", 0.08, 0.03), ("mass", 0.08, 0.03)],
)
def test_hnn_learns_the_two_link_arm(kinetic, max_dq, max_dp):
    arm = TwoLinkArm()
    traj = simulate(arm, n=128, length=200, dt=1e-3, seed=0)
    res = train_hnn(traj, get_preset("hnn", "tiny", kinetic=kinetic), seed=2)
    assert res.model.arch.kinetic == kinetic
    v = res.val_targets
    acc = gradient_accuracy(HNNHamiltonian(res.model), v.q, v.p, v.qdot, v.force, v.tau, arm)
    assert acc["vs_reference"]["rel_err_dH_dq"] < max_dq
    assert acc["vs_reference"]["rel_err_dH_dp"] < max_dp
