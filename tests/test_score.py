"""hamcheck.scoring and the `hamcheck score` command."""

import json
import sys
import types

import numpy as np
import pytest

import hamcheck.data
from hamcheck import Trajectories
from hamcheck.errors import InputError
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.scoring import (
    METRICS,
    checkpoint_residual_scales,
    resolve_hamiltonian,
    rollout_settings,
    score,
    score_files,
)

N, T = 6, 200


@pytest.fixture(scope="module")
def truth():
    """MuJoCo RK4 ground truth (the default integrator), GP torques: rough, amplitude-matched."""
    return {
        arm: hamcheck.data.simulate(arm, "gp", n=N, length=T, seed=0) for arm in ("2dof", "3dof")
    }


@pytest.fixture(scope="module")
def files(truth, tmp_path_factory):
    d = tmp_path_factory.mktemp("score")
    hamcheck.data.save(truth["2dof"], d / "gt.h5")
    hamcheck.data.save(truth["3dof"], d / "gt3.h5")
    return d


def noisy(traj, eps, seed=1):
    """The same noise pattern scaled by eps, on q and p."""
    rng = np.random.default_rng(seed)
    zq, zp = rng.normal(size=(2, *traj.q.shape))
    return Trajectories(traj.q + eps * zq, traj.p + eps * zp, traj.tau, traj.dt, meta=traj.meta)


# -- ground truth and noise ----------------------------------------------------------------


@pytest.mark.parametrize("arm", ["2dof", "3dof"])
def test_ground_truth_scores_near_zero(truth, arm):
    gt = truth[arm]
    res = score(gt, arm)  # reference rolled out here, from the data's own first states
    v = res.values
    # The rollout starts from the recorded (q0, q̇0) with the recorded settings: bit-identical.
    for m in ("rmse_q", "rmse_p", "nmse_q", "nmse_p"):
        assert np.all(v[m] == 0), m
    # Raw HamRes of exact RK4 data is the stencil error alone: O(dt²) inside and O(dt) at
    # the two end rows, (dt/2)·|p̈| ~ 1e-3 there, so ~2·(1e-3)²/T ~ 1e-8..1e-6. Measured
    # (T=200, N=6, seed 0): max 2.5e-6 (2dof), 4.3e-6 (3dof). Bound with >20x margin.
    assert np.all(v["hamres"] < 1e-4)
    # Robust: smoothed, pseudo-Huber ≈ r²/2, median over time (the end rows drop out).
    # With unit scales: measured max 1.9e-8 (2dof), 2.9e-8 (3dof). Bound with >30x margin.
    ones = np.ones(gt.dof)
    unit = score(gt, arm, scale_q=ones, scale_p=ones)
    assert unit.settings["scales_from"] == "given"
    assert np.all(unit.values["hamres_robust"] < 1e-6)
    # Default scales: the arm's reference residual scales (as hamcheck eval uses), std of q̇
    # and ṗ (the planar 2dof's cyclic q1 has ∂H/∂q1 = 0 but ṗ1 = τ1: no floor). Measured max
    # 5.2e-8 (2dof), 3.5e-10 (3dof); σ_p = std(τ − ṗ) would put the 2dof's σ_p1 at its
    # floor (τ1 = ṗ1) and ground truth up to 9.3e-3. Bound with ~20x margin.
    assert res.settings["scales_from"].startswith("arm reference")
    assert res.settings["scales_definition"].startswith("sigma_q[j] = std of qdot[j]")
    assert np.all(v["hamres_robust"] < 1e-6)
    assert np.array_equal(v["hamres_oracle_robust"], v["hamres_robust"])  # H is the oracle here
    assert np.all(v["power_residual"] < 1e-2)  # measured ≤ 3.5e-4
    assert np.all(np.isnan(v["energy_drift"]))  # forced: NaN by design
    assert res.settings["reference"] == {"source": "mujoco-rollout", **rollout_settings()}


def test_hamres_grows_monotonically_with_noise(truth):
    gt = truth["2dof"]
    levels = [0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2]
    raw, robust = [], []
    for eps in levels:
        v = score(noisy(gt, eps), "2dof", reference=gt).values
        raw.append(v["hamres"])
        robust.append(v["hamres_robust"])
        assert np.array_equal(v["hamres_oracle_robust"], v["hamres_robust"])
    raw, robust = np.array(raw), np.array(robust)  # [levels, N]
    # every trajectory, each level strictly above the one before
    assert np.all(np.diff(raw, axis=0) > 0)
    assert np.all(np.diff(robust, axis=0) > 0)
    # and clearly so where noise dominates (raw is quadratic in eps: 100x per decade)
    assert np.all(raw[3:] / raw[2:-1] > 50)


def test_unforced_ground_truth_conserves_energy():
    gt = hamcheck.data.simulate("2dof-vertical", "zero", n=3, length=100, seed=2)
    v = score(gt, "2dof-vertical").values
    assert np.all(v["energy_drift"] < 1e-10) and np.all(v["power_residual"] < 1e-8)


def test_scored_against_itself_has_zero_error(truth):
    traj = noisy(truth["2dof"], 1e-3)
    v = score(traj, "2dof", reference=traj).values
    for m in ("rmse_q", "rmse_p", "nmse_q", "nmse_p"):
        assert np.all(v[m] == 0), m
    assert np.all(v["hamres"] > 1)  # the states themselves are still judged


def test_npz_with_qdot_scores_like_npz_with_p(truth, tmp_path):
    gt = truth["2dof"]
    rng = np.random.default_rng(3)
    q = gt.q + rng.normal(scale=1e-4, size=gt.q.shape)
    qdot = gt.qdot + rng.normal(scale=1e-3, size=gt.q.shape)
    p = PinocchioHamiltonian("2dof").momentum(q, qdot)
    np.savez(tmp_path / "p.npz", q=q, p=p, tau=gt.tau, dt=gt.dt)
    np.savez(tmp_path / "qdot.npz", q=q, qdot=qdot, tau=gt.tau, dt=np.float64(gt.dt))
    a = score_files(tmp_path / "p.npz", "2dof").values
    b = score_files(tmp_path / "qdot.npz", "2dof").values
    for m in METRICS:
        # the only difference: the rollout starts from q̇0 given vs M(q0)⁻¹p0 (~1e-13 apart)
        np.testing.assert_allclose(a[m], b[m], rtol=1e-9, atol=0, err_msg=m)
    assert np.all(a["nmse_q"] > 0)


def test_rollout_settings_follow_meta_then_options():
    meta = {"integrator": "implicit", "substeps": 2, "torque_hold": "zoh"}
    assert rollout_settings(meta) == {"integrator": "implicit", "substeps": 2, "hold": "zoh"}
    assert rollout_settings(meta, integrator="rk4", substeps=1)["integrator"] == "rk4"
    assert rollout_settings({}) == {"integrator": "rk4", "substeps": 1, "hold": "linear"}
    with pytest.raises(InputError, match="unknown integrator"):
        rollout_settings({"integrator": "verlet"})


def test_paper_settings_rollout_from_meta(truth):
    gt = hamcheck.data.simulate("2dof", "sinusoidal", n=2, length=60, seed=4, integrator="implicit", substeps=2)  # fmt: skip
    res = score(gt, "2dof")
    assert res.settings["reference"]["integrator"] == "implicit"
    assert np.all(res.values["rmse_q"] == 0)  # same settings as the data: the same rollout
    other = score(gt, "2dof", integrator="rk4")
    assert np.all(other.values["rmse_q"] > 0)


# -- the HNN hook (the HNN itself is on another branch) ------------------------------------


def test_hnn_hook_uses_the_loader_and_checkpoint_scales(monkeypatch, tmp_path):
    calls = {}

    class FakeAdapter:
        def __init__(self, model):
            self.h = PinocchioHamiltonian("2dof")

        def energy(self, q, p):
            return self.h.energy(q, p)

        def grad(self, q, p):
            return self.h.grad(q, p)

    def load_hnn(path, arm=None):
        calls["path"], calls["arm"] = path, arm.name
        scales = {"sigma_q": [0.5, 2.0], "sigma_p": [1.0, 3.0], "version": 2}
        config = {"residual_scales": scales}
        return object(), types.SimpleNamespace(config=config, path=path)

    fake = types.ModuleType("hamcheck.nn.hnn")
    fake.HNNHamiltonian, fake.load_hnn = FakeAdapter, load_hnn
    monkeypatch.setitem(sys.modules, "hamcheck.nn", types.ModuleType("hamcheck.nn"))
    monkeypatch.setitem(sys.modules, "hamcheck.nn.hnn", fake)
    (tmp_path / "hnn.pt").write_bytes(b"weights")
    choice = resolve_hamiltonian(str(tmp_path / "hnn.pt"), hamcheck.arms.load("2dof"))
    assert calls["arm"] == "2dof" and isinstance(choice.hamiltonian, FakeAdapter)
    assert choice.scale_q.tolist() == [0.5, 2.0] and choice.scale_p.tolist() == [1.0, 3.0]


def test_checkpoint_scales_absent_or_bad():
    assert checkpoint_residual_scales(types.SimpleNamespace(config={}), 2) == (None, None)
    bad = {"sigma_q": [1], "sigma_p": [1], "version": 2}
    bad = types.SimpleNamespace(config={"residual_scales": bad})
    with pytest.raises(InputError, match="not 2 scales"):
        checkpoint_residual_scales(bad, 2)


# -- the command ---------------------------------------------------------------------------


def test_cli_table_json_and_csv(cli, files, tmp_path):
    out = tmp_path / "metrics.csv"
    res = cli(
        "score", str(files / "gt.h5"), "--arm", "2dof", "--json", "--out", str(out), "--quiet"
    )
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["settings"]["reference"]["source"] == "mujoco-rollout"
    assert doc["summary"]["rmse_q"]["median"] == 0 and doc["summary"]["rmse_q"]["n"] == N
    assert doc["summary"]["energy_drift"]["n_nan"] == N  # forced: NaN, null in the JSON
    # Ground truth under the arm-reference scales: median 1.8e-8 measured (seeds 0-3 at most
    # 1.8e-8, the largest trajectory 2.1e-7); bound with >50x margin on the median.
    assert doc["summary"]["hamres_oracle_robust"]["median"] < 1e-6
    assert "hamres_oracle" not in doc["summary"]
    assert doc["settings"]["scales_from"].startswith("arm reference")
    lines = out.read_text().splitlines()
    assert lines[0].split(",") == ["sample", "arm", "length", *METRICS] and len(lines) == N + 1
    table = cli("score", str(files / "gt.h5"), "--arm", "2dof", "--reference", str(files / "gt.h5"))
    assert table.returncode == 0, table.stderr
    assert "hamres_oracle_robust" in table.stdout
    assert str(files / "gt.h5") in table.stdout.splitlines()[0]


def _bad_inputs(d, gt):
    """name -> (args, expected message fragment); every file is built here."""
    (d / "junk.h5").write_bytes(b"this is not HDF5 and not a zip archive")
    cases = {"missing file": ([str(d / "nope.h5"), "--arm", "2dof"], "no such file")}
    cases["malformed file"] = ([str(d / "junk.h5"), "--arm", "2dof"], "neither an HDF5")
    with open(d / "truncated.h5", "wb") as f:  # an HDF5 file cut short
        f.write((d / "gt.h5").read_bytes()[:4000])
    cases["truncated hdf5"] = ([str(d / "truncated.h5"), "--arm", "2dof"], "truncated")
    np.savez(d / "shape.npz", q=gt.q, p=gt.p[:, :-1], tau=gt.tau, dt=gt.dt)
    cases["wrong shapes"] = ([str(d / "shape.npz"), "--arm", "2dof"], "p has shape")
    q = gt.q.copy()
    q[1, 5, 0] = np.nan
    q[4, 0, 1] = np.inf
    np.savez(d / "nan.npz", q=q, p=gt.p, tau=gt.tau, dt=gt.dt)
    cases["non-finite"] = ([str(d / "nan.npz"), "--arm", "2dof"], "trajectories [1, 4]")
    cases["dof mismatch"] = ([str(d / "gt3.h5"), "--arm", "2dof"], "3 dof but arm '2dof' has 2")
    np.savez(d / "nodt.npz", q=gt.q, p=gt.p, tau=gt.tau)
    cases["missing dt"] = ([str(d / "nodt.npz"), "--arm", "2dof"], "missing dt")
    np.savez(d / "noq.npz", p=gt.p, tau=gt.tau, dt=gt.dt)
    cases["missing q"] = ([str(d / "noq.npz"), "--arm", "2dof"], "missing q")
    np.savez(d / "ref_n.npz", q=gt.q[:-1], p=gt.p[:-1], tau=gt.tau[:-1], dt=gt.dt)
    np.savez(d / "ref_t.npz", q=gt.q[:, :-1], p=gt.p[:, :-1], tau=gt.tau[:, :-1], dt=gt.dt)
    gt_h5 = str(d / "gt.h5")
    cases["reference N"] = ([gt_h5, "--arm", "2dof", "--reference", str(d / "ref_n.npz")], "N=5")
    cases["reference T"] = ([gt_h5, "--arm", "2dof", "--reference", str(d / "ref_t.npz")], "T=199")
    np.savez(d / "ref_tau.npz", q=gt.q, p=gt.p, tau=gt.tau * 2, dt=gt.dt)
    cases["reference torques"] = (
        [gt_h5, "--arm", "2dof", "--reference", str(d / "ref_tau.npz")],
        "torques differ",
    )
    np.savez(d / "plain.npz", q=gt.q, p=gt.p, tau=gt.tau, dt=gt.dt)
    cases["npz without --arm"] = ([str(d / "plain.npz")], "records no arm: pass --arm")
    cases["another arm of the same dof"] = (
        [gt_h5, "--arm", "2dof-vertical"],
        "was made on arm '2dof' (sha256",
    )
    (d / "hnn.pt").write_bytes(b"not loadable here")
    cases["corrupted hnn checkpoint"] = (
        [gt_h5, "--arm", "2dof", "--hamiltonian", str(d / "hnn.pt")],
        "is not a readable hamcheck checkpoint",
    )
    cases["unknown hamiltonian"] = (
        [gt_h5, "--arm", "2dof", "--hamiltonian", "nonsense"],
        "neither 'pinocchio' nor",
    )
    cases["out directory missing"] = ([gt_h5, "--arm", "2dof", "--out", str(d / "x" / "m.csv")], "does not exist")  # fmt: skip
    return cases


def test_cli_bad_inputs(cli, files, truth, tmp_path):
    gt = truth["2dof"]
    import shutil

    shutil.copy(files / "gt.h5", tmp_path / "gt.h5")
    shutil.copy(files / "gt3.h5", tmp_path / "gt3.h5")
    for name, (args, fragment) in _bad_inputs(tmp_path, gt).items():
        out = tmp_path / f"{name.replace(' ', '_')}.csv"
        extra = [] if "--out" in args else ["--out", str(out)]
        res = cli("score", *args, *extra, "--quiet")
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, (name, res.stderr)
        assert len(lines) == 1 and lines[0].startswith("hamcheck: error:"), (name, res.stderr)
        assert fragment in lines[0], (name, lines[0])
        assert "Traceback" not in res.stderr and res.stdout == "", name
        assert not out.exists(), name
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_cli_takes_the_arm_the_dataset_records(cli, files):
    """Without --arm an HDF5 dataset is scored on the arm it records: the same numbers as
    with that arm given."""
    args = ("score", str(files / "gt.h5"), "--json", "--quiet")
    bare, given = cli(*args), cli(*args, "--arm", "2dof")
    assert bare.returncode == 0 and given.returncode == 0, bare.stderr + given.stderr
    bare_doc, given_doc = json.loads(bare.stdout), json.loads(given.stdout)
    assert bare_doc["settings"]["arm"] == "2dof"
    assert bare_doc["summary"] == given_doc["summary"]
    res = cli("score", "--help")
    arm_help = " ".join(res.stdout.split("--arm TEXT")[1].split("--reference")[0].split())
    assert "[required]" not in arm_help and "default: that recorded arm" in arm_help
