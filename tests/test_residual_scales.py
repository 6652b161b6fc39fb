"""Robust-HamRes residual scales σ_q = std(q̇), σ_p = std(ṗ): definition, floors, provenance."""

import json
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

import hamcheck.arms
import hamcheck.data
from hamcheck import Trajectories
from hamcheck.errors import InputError
from hamcheck.metrics import (
    OldScalesWarning,
    ScaleFloorWarning,
    hamres_robust,
    pseudo_huber,
    residual_scales,
)
from hamcheck.metrics.scales import VERSION, recorded_scales
from hamcheck.scoring import (
    arm_oracle_scales,
    checkpoint_residual_scales,
    score,
)

ASSETS = Path(__file__).resolve().parents[1] / "src" / "hamcheck" / "assets"
OLD_RECORD = {  # as hamcheck train hnn wrote it before the scales had a version
    "sigma_q": [0.6, 0.6],
    "sigma_p": [0.07, 0.7],
    "definition": "per-dimension std ... sigma_p of τ - ṗ ...",
}


@pytest.fixture(scope="module")
def arm2():
    """2dof MuJoCo ground truth: the first joint is cyclic (∂H/∂q1 ≡ 0, so ṗ1 = τ1)."""
    return hamcheck.data.simulate("2dof", "sinusoidal", n=8, length=400, seed=1)


def derivatives(traj):
    return np.gradient(traj.q, traj.dt, axis=1), np.gradient(traj.p, traj.dt, axis=1)


def closed_form(periods=10, steps_per_period=500, n=3):
    """Dimension 0: harmonic oscillator H = p²/2m + kq²/2, unforced; dimension 1: free rotor
    H = p²/2I under τ = B sin ωt from three starting momenta. Exact states at the sample
    times, whole periods."""
    m, k, amp = 2.0, 8.0, 0.3
    w = np.sqrt(k / m)
    inertia, torque_amp = 0.5, 1.0
    dt = 2 * np.pi / w / steps_per_period
    t = np.arange(periods * steps_per_period) * dt
    phase = np.linspace(0, 2 * np.pi, n, endpoint=False)[:, None]
    q0 = amp * np.cos(w * t + phase)
    p0 = -m * amp * w * np.sin(w * t + phase)
    p_start = np.array([[0.2], [-0.1], [0.0]])[:n]
    p1 = p_start + torque_amp / w * (1 - np.cos(w * t))
    q1 = (p_start + torque_amp / w) * t / inertia - torque_amp / (w**2 * inertia) * np.sin(w * t)
    q1 = q1 + 0.0 * phase
    tau1 = np.broadcast_to(torque_amp * np.sin(w * t), q1.shape)
    traj = Trajectories(
        np.stack([q0, q1], -1),
        np.stack([p0, p1], -1),
        np.stack([np.zeros_like(q0), tau1], -1),
        dt,
    )
    analytic = {
        # pooled over all states: the rotor's q̇ also varies with its starting momentum
        "q": [amp * w / np.sqrt(2), np.hypot(torque_amp / w / np.sqrt(2), p_start.std()) / inertia],
        "p": [m * amp * w**2 / np.sqrt(2), torque_amp / np.sqrt(2)],
    }
    return traj, analytic


# -- the definition ------------------------------------------------------------------------


def test_cyclic_joint_gets_its_scale_from_pdot_not_the_floor(arm2):
    qdot, pdot = derivatives(arm2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScaleFloorWarning)  # nothing is floored on this arm
        s = residual_scales(arm2)
        ref = arm_oracle_scales(hamcheck.arms.load("2dof"))
    np.testing.assert_allclose(s["p"], pdot.reshape(-1, 2).std(0), rtol=1e-12)
    np.testing.assert_allclose(s["q"], qdot.reshape(-1, 2).std(0), rtol=1e-12)
    # ṗ1 = τ1 on the cyclic joint: its scale is the torque's spread, within a factor of a few
    # of the other joint's, nowhere near the floor (1e-3 x the largest).
    assert s["p"][0] > 0.1 * max(s["p"])
    np.testing.assert_allclose(s["p"][0], arm2.tau[..., 0].std(), rtol=0.05)
    assert 0.3 < ref["p"][0] < 0.7 and ref["p"][0] > 0.1 * max(ref["p"])


def test_scales_of_closed_form_systems_are_the_analytic_stds():
    traj, analytic = closed_form()
    s = residual_scales(traj)
    # stencil bias (ωΔt)²/6 ~ 3e-5; the one-sided end rows weigh 2/5000
    np.testing.assert_allclose(s["q"], analytic["q"], rtol=1e-3)
    np.testing.assert_allclose(s["p"], analytic["p"], rtol=1e-3)


def test_hnn_training_statistics_use_the_same_definition(arm2):
    pytest.importorskip("torch")
    from hamcheck.train.hnn import central_difference_targets, hamres_scales

    traj, analytic = closed_form()
    record = hamres_scales(central_difference_targets(traj), floor_fraction=0.1)
    assert record["version"] == VERSION and record["floor_fraction"] == 0.1
    np.testing.assert_allclose(record["sigma_q"], analytic["q"], rtol=1e-3)
    np.testing.assert_allclose(record["sigma_p"], analytic["p"], rtol=1e-3)
    targets = central_difference_targets(arm2)
    arm_record = hamres_scales(targets, floor_fraction=0.1)
    pdot = targets.tau - targets.force
    np.testing.assert_allclose(arm_record["sigma_p"], pdot.std(0), rtol=1e-12)
    assert arm_record["sigma_p"][0] > 0.1 * max(arm_record["sigma_p"])  # not the floor


def test_equal_relative_errors_weigh_the_same_in_every_dimension(arm2):
    """Residuals ε(x_j − mean x_j) in every derivative x_j: each normalised residual has
    mean square ε² exactly, and each dimension alone moves robust HamRes alike."""
    eps = 1e-2
    qdot, pdot = derivatives(arm2)
    s = residual_scales(arm2)
    dq = eps * (qdot - qdot.reshape(-1, 2).mean(0))
    dp = eps * (pdot - pdot.reshape(-1, 2).mean(0))
    for block, r, sigma in (("q", dq, s["q"]), ("p", dp, s["p"])):
        np.testing.assert_allclose(((r / sigma) ** 2).mean(axis=(0, 1)), eps**2, rtol=1e-9)
        contribution = pseudo_huber(r / sigma, 1.0).mean(axis=(0, 1))
        np.testing.assert_allclose(contribution, eps**2 / 2, rtol=1e-3, err_msg=block)

    class OffBy:
        """∂H with a relative error in one dimension of one equation, exact elsewhere."""

        def __init__(self, block, j):
            self.block, self.j = block, j

        def grad(self, q, p):
            dh_dq, dh_dp = arm2.tau - pdot, qdot.copy()
            if self.block == "q":
                dh_dp[..., self.j] += dq[..., self.j]
            else:
                dh_dq[..., self.j] -= dp[..., self.j]
            return dh_dq, dh_dp

    values = {
        (b, j): np.median(
            hamres_robust(arm2, OffBy(b, j), scale_q=s["q"], scale_p=s["p"], smooth_sigma=0)
        )
        for b in ("q", "p")
        for j in (0, 1)
    }
    assert max(values.values()) < 3 * min(values.values()), values
    assert max(values.values()) < eps**2  # ε²/2 x (1/d) x a median of z² below 1


# -- floors --------------------------------------------------------------------------------


def test_a_scale_that_is_only_its_floor_is_warned_about():
    traj, _ = closed_form(periods=2, steps_per_period=100, n=2)
    q, p = traj.q.copy(), traj.p.copy()
    q[..., 1] = 0.8 * np.arange(traj.length) * traj.dt  # the rotor unforced: q̇1 = 0.8, ṗ1 = 0
    p[..., 1] = 0.4
    still = Trajectories(q, p, np.zeros_like(traj.tau), traj.dt)
    with pytest.warns(ScaleFloorWarning) as caught:
        s = residual_scales(still, floor_fraction=1e-3)
    text = " | ".join(str(w.message) for w in caught)
    assert "sigma_q[1]" in text and "sigma_p[1]" in text and "[0]" not in text, text
    assert s["q"][1] == pytest.approx(1e-3 * s["q"][0])
    assert s["p"][1] == pytest.approx(1e-3 * s["p"][0])
    with pytest.warns(ScaleFloorWarning) as caught:  # a block that never moves
        zero = residual_scales(Trajectories(q * 0, p, still.tau, still.dt))
    text = " | ".join(str(w.message) for w in caught)
    assert "sigma_q[0]" in text and "constant in every dimension" in text, text
    assert zero["q"] == [0.0, 0.0]  # hamres_robust's own floor is then all that remains


# -- provenance: old checkpoints, the score command ----------------------------------------


def test_an_old_definition_checkpoint_is_flagged_and_not_used():
    old = types.SimpleNamespace(config={"residual_scales": OLD_RECORD}, path="old.pt")
    with pytest.warns(OldScalesWarning, match="old.pt: its residual_scales have the old"):
        assert checkpoint_residual_scales(old, 2) == (None, None)
    new = {**OLD_RECORD, "version": VERSION}
    sq, sp = checkpoint_residual_scales(types.SimpleNamespace(config={"residual_scales": new}), 2)
    assert sq.tolist() == [0.6, 0.6] and sp.tolist() == [0.07, 0.7]
    with pytest.warns(OldScalesWarning):
        assert recorded_scales({**OLD_RECORD, "version": 1}, 2) == (None, None)


def _tiny_hnn_checkpoint(path, scales):
    torch = pytest.importorskip("torch")
    from hamcheck.nn.checkpoint import save_checkpoint
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN

    arm = hamcheck.arms.load("2dof")
    torch.manual_seed(0)
    arch = HNNArchitecture(dof=2, width=8, depth=2)
    cfg = {"arm": {"name": arm.name, "sha256": arm.sha256}, "architecture": arch.to_dict(),
           "residual_scales": scales}  # fmt: skip
    save_checkpoint(path, "hnn", cfg, SeparableHNN(arch).double().state_dict())
    return path


def test_scoring_with_an_old_checkpoint_falls_back_to_the_arm_scales(arm2, tmp_path):
    from hamcheck.nn.hnn import HNNHamiltonian

    path = _tiny_hnn_checkpoint(tmp_path / "old.pt", OLD_RECORD)
    with pytest.warns(OldScalesWarning):
        h = HNNHamiltonian.from_checkpoint(path, arm="2dof")
    assert h.scale_q is None and h.scale_p is None
    with pytest.warns(OldScalesWarning):
        res = score(arm2.select(np.arange(2)), "2dof", hamiltonian=str(path))
    s = res.settings
    assert s["scales_from"].startswith("arm reference")
    assert s["checkpoint_scales"] == "old definition, not used"
    assert s["scale_p"] == arm_oracle_scales(hamcheck.arms.load("2dof"))["p"]
    assert any("old definition" in note for note in res.notes)
    current = _tiny_hnn_checkpoint(tmp_path / "new.pt", {**OLD_RECORD, "version": VERSION})
    with warnings.catch_warnings():
        warnings.simplefilter("error", OldScalesWarning)
        res = score(arm2.select(np.arange(2)), "2dof", hamiltonian=str(current))
    assert res.settings["scales_from"] == "checkpoint" and res.settings["scale_p"] == [0.07, 0.7]
    given = score(arm2.select(np.arange(2)), "2dof", hamiltonian=str(current), scale_p=1.0)
    assert given.settings["scale_p"] == [1.0, 1.0] and given.settings["scale_q"] == [0.6, 0.6]
    assert given.settings["scales_from"] == "sigma_q: checkpoint; sigma_p: given"


def test_recomputing_an_old_checkpoints_scales_keeps_its_weights(arm2, tmp_path):
    torch = pytest.importorskip("torch")
    from hamcheck.nn.checkpoint import load_checkpoint, save_checkpoint
    from hamcheck.train.hnn import train_hnn
    from hamcheck.train.hnn_scales import recompute_residual_scales
    from hamcheck.train.presets import get_preset

    arm = hamcheck.arms.load("2dof")
    path = tmp_path / "hnn.pt"
    torch.set_num_threads(1)
    fresh = train_hnn(arm2, get_preset("hnn", "tiny", epochs=1), seed=0, arm=arm, out=path)
    ckpt = load_checkpoint(path)
    cfg = dict(ckpt.config)
    loss = cfg.pop("loss_scales")
    cfg["residual_scales"] = {"sigma_q": loss["q"], "sigma_p": loss["p"], "definition": "old"}
    save_checkpoint(path, "hnn", cfg, ckpt.tensors, ckpt.optimizer)  # as written before

    other = hamcheck.data.simulate("2dof", "sinusoidal", n=8, length=400, seed=2)
    with pytest.raises(InputError, match="not trained on this data"):
        recompute_residual_scales(path, other)
    record = recompute_residual_scales(path, arm2, command="hamcheck train hnn-scales ...")
    after = load_checkpoint(path)
    assert after.tensors.keys() == ckpt.tensors.keys()
    assert all(torch.equal(after.tensors[k], ckpt.tensors[k]) for k in ckpt.tensors)
    new = fresh.config["residual_scales"]
    assert record["version"] == VERSION and after.config["residual_scales"] == record
    np.testing.assert_allclose(record["sigma_p"], new["sigma_p"], rtol=1e-12)
    np.testing.assert_allclose(record["sigma_q"], new["sigma_q"], rtol=1e-12)
    assert record["recomputed"]["previous"]["sigma_p"] == loss["p"]
    assert after.config["loss_scales"]["p"] == loss["p"]

    cfg["residual_scales"] = {"sigma_q": [1.0, 1.0], "sigma_p": [1.0, 1.0]}  # not its data's
    save_checkpoint(path, "hnn", cfg, ckpt.tensors, ckpt.optimizer)
    with pytest.raises(InputError, match="not reproduced"):
        recompute_residual_scales(path, arm2)


@pytest.mark.parametrize("arm", ["2dof", "3dof"])
def test_shipped_hnn_scales_are_current(arm):
    pytest.importorskip("torch")
    from hamcheck.nn.checkpoint import file_sha256, load_checkpoint

    path = ASSETS / arm / "hnn.pt"
    record = load_checkpoint(path).config["residual_scales"]
    assert record["version"] == VERSION
    assert min(record["sigma_p"]) > record["floor_fraction"] * max(record["sigma_p"])
    report = json.loads(path.with_suffix(".accuracy.json").read_text())
    if "recomputed" in record:  # the same weights, before the scale entry was rewritten
        assert record["recomputed"]["previous_file_sha256"] == report["checkpoint_sha256"]
        assert file_sha256(path) != report["checkpoint_sha256"]
    else:  # trained with the current scales: the file the report was written for
        assert file_sha256(path) == report["checkpoint_sha256"]


def test_the_score_command_prints_records_and_takes_scales(cli, arm2, tmp_path):
    hamcheck.data.save(arm2.select(np.arange(2)), tmp_path / "gt.h5")
    gt = str(tmp_path / "gt.h5")
    table = cli("score", gt, "--arm", "2dof", "--quiet")
    assert table.returncode == 0, table.stderr
    line = table.stdout.splitlines()[1]
    assert line.startswith("robust HamRes scales: sigma_q [0.621, 0.622], sigma_p [0.472, 0.817]")
    assert "from arm reference" in line
    doc = cli("score", gt, "--arm", "2dof", "--quiet", "--json", "--scale-q", "0.5",
              "--scale-p", "1,2")  # fmt: skip
    assert doc.returncode == 0, doc.stderr
    s = json.loads(doc.stdout)["settings"]
    assert s["scale_q"] == [0.5, 0.5] and s["scale_p"] == [1.0, 2.0] and s["scales_from"] == "given"
    bad = cli("score", gt, "--arm", "2dof", "--quiet", "--scale-p", "1,2,3")
    assert bad.returncode == 2 and "scale_p must be one number or 2 numbers" in bad.stderr
    missing = cli("train", "hnn-scales", str(tmp_path / "no.pt"), "--data", gt)
    assert (
        missing.returncode == 2
        and "checkpoint" in missing.stderr
        and "does not exist" in (missing.stderr)
    )
