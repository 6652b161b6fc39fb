"""A user arm through the CLI: initial angles inside joint ranges, the filter options, the
arm warning as one line, and the low-R² warning of ``train hnn``."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from conftest import run_hamcheck, run_main
from hamcheck.arms import load

LIMITED = """<mujoco>
  <compiler angle="radian"/>
  <worldbody><body name="a">
    <joint name="j1" type="hinge" axis="0 1 0" damping="0.2" limited="true" range="-3.0 -0.5"/>
    <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" mass="1" contype="0"
          conaffinity="0"/>
    <body pos="0 0 -0.5"><joint name="j2" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="0.5" contype="0"
            conaffinity="0"/></body>
  </body></worldbody>
</mujoco>"""


@pytest.fixture
def limited_arm(tmp_path):
    path = tmp_path / "limited.xml"
    path.write_text(LIMITED)
    return path


def test_initial_angles_inside_each_limited_joints_range(limited_arm):
    from hamcheck.data import simulate
    from hamcheck.data.simulation import initial_angle_ranges

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load(limited_arm)
        traj = simulate(arm, "zero", n=40, length=3, seed=0)
    centre, half = initial_angle_ranges(arm.model)
    np.testing.assert_allclose(centre, [-1.75, 0.0])
    np.testing.assert_allclose(half, [min(math.pi / 3, 1.25), math.pi / 3])
    q0 = traj.q[:, 0]
    assert (q0[:, 0] > -3.0).all() and (q0[:, 0] < -0.5).all()  # inside (-3, -0.5)
    assert (np.abs(q0[:, 1]) < math.pi / 3).all() and q0[:, 1].min() < -0.5  # unlimited: as before
    np.testing.assert_array_equal(traj.meta["init_q_centre"], centre)


def test_shipped_arm_draws_unchanged():
    from hamcheck.data import simulate

    traj = simulate("2dof", "zero", n=3, length=2, seed=5)
    rng = np.random.default_rng(np.random.SeedSequence(5).spawn(1)[0])
    np.testing.assert_array_equal(traj.q[:, 0], rng.uniform(-math.pi / 3, math.pi / 3, (16, 2))[:3])


def test_filter_options_reach_the_simulation_and_the_refusal_names_them(tmp_path, capsys):
    out = tmp_path / "d.h5"
    code, _, err = run_main(
        capsys, "simulate", "--arm", "3dof", "--n", "3", "--length", "50", "--max-qacc", "1e-3",
        "--max-draws", "20", "--out", out, "--quiet",
    )  # fmt: skip
    assert code == 2 and err.count("\n") == 1 and not out.exists()
    for option in ("--max-qvel", "--max-qacc", "--max-energy", "--max-energy-growth",
                   "--max-draws", "--init-range"):  # fmt: skip
        assert option in err, option
    code, _, err = run_main(
        capsys, "simulate", "--arm", "3dof", "--n", "2", "--length", "20", "--max-qvel", "50",
        "--max-energy", "inf", "--init-range", "0.5", "--out", out, "--quiet",
    )  # fmt: skip
    assert code == 0, err
    from hamcheck.data import load as load_data

    meta = load_data(out).meta
    assert meta["filters"]["max_qvel"] == 50 and meta["filters"]["max_energy"] == math.inf
    assert meta["init_range"] == 0.5
    code, _, err = run_main(capsys, "simulate", "--n", "2", "--max-qacc", "0", "--out", out)
    assert code == 2 and "Invalid value for '--max-qacc'" in err


def test_arm_warning_is_one_line_listing_only_what_is_on(limited_arm, tmp_path):
    res = run_hamcheck(
        "simulate", "--arm", str(limited_arm), "--policy", "zero", "--n", "2", "--length", "10",
        "--out", str(tmp_path / "d.h5"), "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: warning:"), lines
    assert "(joint damping, joint limits)" in lines[0] and "contacts" not in lines[0]


def test_train_hnn_warns_when_its_r2_is_low(limited_arm, tmp_path, capsys):
    pytest.importorskip("torch")
    from hamcheck.data import save, simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        save(simulate(load(limited_arm), "gp", n=3, length=30, seed=0), tmp_path / "d.h5")
    code, out, err = run_main(
        capsys, "train", "hnn", "--data", tmp_path / "d.h5", "--out", tmp_path / "h.pt",
        "--preset", "tiny", "--epochs", "1", "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    r2 = float(out.split("vector-field R² ")[1].split(",")[0].split()[0])
    warned = [line for line in err.splitlines() if "is below 0.5" in line]
    assert (len(warned) == 1) == (r2 < 0.5), (r2, err)
    assert r2 >= 0.5 or warned[0].startswith("hamcheck: warning: vector-field R²")


def test_eval_scales_of_a_user_arm_come_from_its_test_data_or_the_options(
    limited_arm, tmp_path, capsys
):
    import json

    base = ["eval", "--generator", "hold", "--guidance", "none", "--arm", limited_arm,
            "--policies", "gp", "--lengths", "30", "--n", "2", "--baselines", "none",
            "--quiet"]  # fmt: skip
    code, _, err = run_main(capsys, *base, "--out", tmp_path / "a")
    assert code == 0, err
    hamiltonians = json.loads((tmp_path / "a" / "results.json").read_text())["hamiltonians"]
    assert hamiltonians["robust_scales_from"].startswith("the run's test data (gp, seed")
    code, _, err = run_main(
        capsys, *base, "--scale-q", "0.5", "--scale-p", "2,3", "--out", tmp_path / "b"
    )
    assert code == 0, err
    hamiltonians = json.loads((tmp_path / "b" / "results.json").read_text())["hamiltonians"]
    assert hamiltonians["robust_scales_from"] == "given"
    assert hamiltonians["robust_scales"] == {"q": [0.5, 0.5], "p": [2.0, 3.0]}
    for bad, fragment in ((["--scale-q", "1"], "give both"),
                          (["--scale-q", "1,2,3", "--scale-p", "1"], "2 numbers"),
                          (["--scale-q", "-1", "--scale-p", "1"], "finite and >= 0")):  # fmt: skip
        code, _, err = run_main(capsys, *base, *bad, "--out", tmp_path / "c")
        errors = [line for line in err.splitlines() if not line.startswith("hamcheck: warning:")]
        assert code == 2 and len(errors) == 1 and fragment in errors[0], err
        assert not (tmp_path / "c").exists()
