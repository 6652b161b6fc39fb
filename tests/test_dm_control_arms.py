"""Real third-party arms end to end: dm_control's acrobot and Kinova JACO arm.

The models are read from the installed dm_control package (a test dependency, extra ``dev``);
nothing of theirs is copied here. Without dm_control every test skips, saying so.
"""

from __future__ import annotations

import warnings
from importlib import resources

import numpy as np
import pytest

dm_control = pytest.importorskip("dm_control", reason="dm_control is not installed (extra dev)")

ACROBOT = "suite/acrobot.xml"
JACO = "third_party/kinova/jaco_arm.xml"
#: (robust HamRes(oracle), power residual) that MuJoCo's own data must score at most.
FLOORS = {ACROBOT: (1e-7, 1e-3), JACO: (1e-4, 1e-2)}


def model_path(relative: str) -> str:
    path = resources.files("dm_control") / relative
    if not path.is_file():
        pytest.skip(f"this dm_control has no {relative}")
    return str(path)


def simulated(relative: str, n: int = 4, length: int = 120):
    from hamcheck.arms import load
    from hamcheck.data import simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load(model_path(relative))
        return arm, simulate(arm, "gp", n=n, length=length, seed=0)


@pytest.mark.parametrize("relative", [ACROBOT, JACO], ids=["acrobot", "jaco"])
def test_mujoco_data_score_at_the_floor(relative):
    from hamcheck.metrics import residual_scales
    from hamcheck.scoring import score

    arm, traj = simulated(relative)
    assert not arm.conservative and traj.f_arm is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scales = residual_scales(traj)
        result = score(traj, arm, scale_q=scales["q"], scale_p=scales["p"])
    robust_max, power_max = FLOORS[relative]
    assert np.median(result.values["hamres_oracle_robust"]) <= robust_max
    assert np.median(result.values["power_residual"]) <= power_max
    assert np.median(result.values["rmse_q"]) == 0.0  # the reference is the data itself


@pytest.mark.slow
@pytest.mark.parametrize("relative", [ACROBOT, JACO], ids=["acrobot", "jaco"])
def test_simulate_score_train_eval_end_to_end(relative, tmp_path, capsys):
    """The commands a new user runs on an arm of their own, from the MJCF path alone."""
    import json

    from conftest import run_main

    pytest.importorskip("torch")
    path = model_path(relative)
    data, hnn, run = tmp_path / "d.h5", tmp_path / "hnn.pt", tmp_path / "run"
    code, out, err = run_main(
        capsys, "simulate", "--arm", path, "--policy", "gp", "--n", "6", "--length", "150",
        "--out", data, "--quiet",
    )  # fmt: skip
    assert code == 0, err
    code, out, err = run_main(capsys, "score", data, "--arm", path, "--json", "--quiet")
    assert code == 0, err
    summary = json.loads(out)["summary"]
    robust_max, power_max = FLOORS[relative]
    assert summary["hamres_oracle_robust"]["median"] <= robust_max
    assert summary["power_residual"]["median"] <= power_max
    assert json.loads(out)["settings"]["scales_from"].startswith("the scored trajectories")
    code, out, err = run_main(
        capsys, "train", "hnn", "--data", data, "--out", hnn, "--preset", "tiny", "--no-progress",
    )  # fmt: skip
    assert code == 0, err  # no --arm: the dataset's recorded arm
    code, out, err = run_main(
        capsys, "eval", "--generator", "hnn-rollout", "--guidance", "none", "--arm", path,
        "--checkpoint", hnn, "--hnn", hnn, "--policies", "gp", "--lengths", "40", "--n", "2",
        "--baselines", "hold,constant-velocity", "--out", run, "--quiet",
    )  # fmt: skip
    assert code == 0, err
    rows = (run / "metrics.csv").read_text().splitlines()
    methods = {line.split(",")[0] for line in rows[1:]}
    assert {"hnn-rollout+none", "hold", "constant-velocity"} <= methods, methods
    # No --arm anywhere: score takes the dataset's recorded arm, eval the compiled arm its
    # checkpoint holds; the numbers are those of the runs given the MJCF path.
    code, out, err = run_main(capsys, "score", data, "--json", "--quiet")
    assert code == 0, err
    assert json.loads(out)["summary"] == summary
    again = tmp_path / "again"
    code, out, err = run_main(
        capsys, "eval", "--generator", "hnn-rollout", "--guidance", "none", "--checkpoint", hnn,
        "--hnn", hnn, "--policies", "gp", "--lengths", "40", "--n", "2",
        "--baselines", "hold,constant-velocity", "--out", again, "--quiet",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads((again / "results.json").read_text())["config"]["arm"] == str(hnn)
    assert _column(again, "hamres_oracle_robust") == _column(run, "hamres_oracle_robust")
    assert _column(again, "rmse_q") == _column(run, "rmse_q")


def _column(run, name):
    import csv

    with open(run / "metrics.csv", newline="") as f:
        return [row[name] for row in csv.DictReader(f)]


def test_oracle_mass_matrix_includes_the_jacos_armature():
    """M of the Pinocchio oracle against MuJoCo's mj_fullM (armature 2-4 on every joint)."""
    import mujoco

    from hamcheck.oracles import PinocchioHamiltonian

    arm, traj = simulated(JACO, n=2, length=10)
    assert (arm.model.dof_armature > 0).all()
    oracle = PinocchioHamiltonian(arm)
    data = mujoco.MjData(arm.model)
    for q in traj.q.reshape(-1, arm.dof)[::3]:
        data.qpos[:] = q
        mujoco.mj_forward(arm.model, data)
        full = np.zeros((arm.dof, arm.dof))
        mujoco.mj_fullM(arm.model, data, full)
        np.testing.assert_allclose(oracle.mass_matrix(q), full, rtol=0, atol=1e-10)
